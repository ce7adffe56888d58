# SPDX-License-Identifier: Apache-2.0
"""Synthetic benchmark generator: determinism, physical layout, registration accuracy, grasp validity
(checked against trimesh and python-fcl, independent of the generator's own open3d-based tests), the ground
truth written with every cloud, bad input."""

from __future__ import annotations

import dataclasses
import pathlib
import xml.etree.ElementTree as ET

import fcl
import numpy as np
import pytest
import trimesh
from mofeas.data import grasps as grasp_mod
from mofeas.data import objects, scenes, synth, truth
from mofeas.io import shards

SMALL = synth.SynthSettings.preset("small")


@pytest.fixture(scope="module")
def small_scene():
    return synth.generate_scene("train", 0, 7, SMALL)


# ------------------------------------------------------------------------------------------------ determinism


def test_same_seed_same_bytes_and_resume(tmp_path):
    a = synth.generate_split("novel", [160], 3, tmp_path / "a", preset="small", workers=1, progress=False)
    b = synth.generate_split("novel", [160], 3, tmp_path / "b", preset="small", workers=1, progress=False)
    pa, pb = pathlib.Path(a[0]["path"]), pathlib.Path(b[0]["path"])
    assert pa.read_bytes() == pb.read_bytes()
    assert a[0]["grasps"] > 0
    again = synth.generate_split("novel", [160], 3, tmp_path / "a", preset="small", workers=1, progress=False)
    assert again[0]["skipped"]
    other = synth.write_scene("novel", 160, 4, tmp_path / "c", "small")
    assert pathlib.Path(other["path"]).read_bytes() != pa.read_bytes()


def test_layout_independent_of_order():
    s1 = scenes.build_scene("train", 5, 11)
    scenes.build_scene("train", 4, 11)
    s2 = scenes.build_scene("train", 5, 11)
    assert s1.object_ids == s2.object_ids
    for a, b in zip(s1.objects, s2.objects):
        np.testing.assert_array_equal(a.pose, b.pose)


# ------------------------------------------------------------------------------------------------ layout


def _bvh(mesh: trimesh.Trimesh) -> fcl.BVHModel:
    bvh = fcl.BVHModel()
    bvh.beginModel(len(mesh.vertices), len(mesh.faces))
    bvh.addSubModel(np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int32))
    bvh.endModel()
    return bvh


def _fcl_mesh(mesh: trimesh.Trimesh) -> fcl.CollisionObject:
    return fcl.CollisionObject(_bvh(mesh), fcl.Transform())


@pytest.mark.parametrize("split,scene_id", [("train", 3), ("similar", 131), ("novel", 161), ("unseen", 2000)])
def test_objects_rest_on_table_without_interpenetration(split, scene_id):
    scene = scenes.build_scene(split, scene_id, 0)
    allowed = set(objects.object_ids_for_split(split))
    assert all(o.object_id in allowed for o in scene.objects)
    for o in scene.objects:
        v = o.mesh.vertices
        assert abs(v[:, 2].min()) < 1e-6, "object must touch the table plane"
        # statically stable: the centre of mass projects inside the support polygon
        support = v[v[:, 2] < 1e-4][:, :2]
        com = o.mesh.center_mass[:2]
        if len(support) >= 3:
            from scipy.spatial import Delaunay

            assert Delaunay(support).find_simplex(com) >= 0, "centre of mass outside the support polygon"
        assert abs(v[:, 0]).max() <= scene.table_half_x_m and abs(v[:, 1]).max() <= scene.table_half_y_m
    fobjs = [_fcl_mesh(o.mesh) for o in scene.objects]
    for i in range(len(fobjs)):
        for j in range(i + 1, len(fobjs)):
            req = fcl.DistanceRequest()
            res = fcl.DistanceResult()
            d = fcl.distance(fobjs[i], fobjs[j], req, res)
            assert d > 0.002, f"objects {i} and {j} of scene {scene_id} are {d} m apart"


@pytest.mark.slow
def test_crowded_layouts_are_redrawn_not_fatal():
    # Nine large Novel objects with 3 tries each: one layout attempt fails, many attempts find a layout.
    import dataclasses

    ids = scenes.choose_objects("novel", np.random.default_rng(0), 9)
    tight = dataclasses.replace(scenes.SceneSettings(), max_placement_tries=3, max_layout_attempts=1)
    with pytest.raises(ValueError, match="could not place objects"):
        scenes.place_objects(ids, np.random.default_rng(1), tight)
    retry = dataclasses.replace(tight, max_layout_attempts=300)
    placed = scenes.place_objects(ids, np.random.default_rng(1), retry)
    again = scenes.place_objects(ids, np.random.default_rng(1), retry)
    assert [o.object_id for o in placed] == ids
    assert all(np.array_equal(a.pose, b.pose) for a, b in zip(placed, again))
    fobjs = [_fcl_mesh(o.mesh) for o in placed]
    for i in range(len(fobjs)):
        for j in range(i + 1, len(fobjs)):
            d = fcl.distance(fobjs[i], fobjs[j], fcl.DistanceRequest(), fcl.DistanceResult())
            assert d >= retry.min_clearance_m - 1e-6, (i, j, d)


def test_ood_sets():
    clutter = scenes.build_scene("cluttered", 1000, 0)
    ids = clutter.object_ids
    n = len(ids) // 3
    assert len(ids) == 3 * n and 24 <= len(ids) <= 30
    assert ids[:n] == ids[n : 2 * n] == ids[2 * n :]
    assert np.ptp([o.pose[1, 3] for o in clutter.objects]) > 0.6  # spread along the workspace
    unseen = scenes.build_scene("unseen", 2000, 0)
    assert 19 <= len(unseen.objects) <= 20
    assert len(set(unseen.object_ids)) == len(unseen.object_ids)
    assert all(i in objects.SPLIT_RANGES["novel"] for i in unseen.object_ids)


def test_library_splits():
    assert len(objects.LIBRARY) == 88
    assert [s.split for s in objects.LIBRARY].count("seen") == 40
    novel = {s.family for s in objects.LIBRARY if s.split == "novel"}
    seen = {s.family for s in objects.LIBRARY if s.split == "seen"}
    assert not novel & seen
    for s in objects.LIBRARY:
        if s.split == "similar":
            base = next(b for b in objects.LIBRARY if b.name == s.name.removesuffix("_var"))
            assert base.split == "seen" and s.scale != (1.0, 1.0, 1.0)


# ------------------------------------------------------------------------------------------------ sensing


def _closest(mesh: trimesh.Trimesh, points: np.ndarray):
    """Closest surface points and face ids (a fresh open3d scene of the true mesh; trimesh's needs rtree)."""
    import open3d as o3d

    rs = o3d.t.geometry.RaycastingScene()
    rs.add_triangles(
        o3d.core.Tensor(mesh.vertices.astype(np.float32)), o3d.core.Tensor(mesh.faces.astype(np.uint32))
    )
    ans = rs.compute_closest_points(o3d.core.Tensor(np.asarray(points, np.float32)))
    closest = ans["points"].numpy().astype(np.float64)
    return closest, np.linalg.norm(closest - points, axis=1), ans["primitive_ids"].numpy().astype(np.int64)


def _surface_distance(scene, points):
    """Distance to the true surfaces: the table top plane and the object meshes."""
    d = np.abs(points[:, 2]).astype(np.float64)
    for o in scene.objects:
        _, dist, _ = _closest(o.mesh, points)
        d = np.minimum(d, dist)
    return d


def test_aligned_cloud_within_5mm_rms(small_scene):
    res = small_scene
    for cloud in res.clouds:
        pts = cloud.points.astype(np.float64)
        idx = np.random.default_rng(0).choice(len(pts), min(3000, len(pts)), replace=False)
        rms = np.sqrt(np.mean(_surface_distance(res.scene, pts[idx]) ** 2))
        assert rms < 0.005, f"{cloud.camera} frame {cloud.frame}: RMS {rms:.4f} m"
        # segmentation agrees with geometry: object points are near their own object
        obj = cloud.object_ids >= 0
        assert obj.any() and (cloud.segmentation == obj).all()
    # registration corrected the perturbed poses
    for frames in res.frames.values():
        for f in frames[1:]:

            def displacement(T, f=f):  # mean motion of the frame's object points caused by a pose error
                E = T @ np.linalg.inv(f.true_pose)
                p = f.points[f.object_ids >= 0]
                return np.linalg.norm(p @ E[:3, :3].T + E[:3, 3] - p, axis=1).mean()

            err_init, err_aligned = displacement(f.initial_pose), displacement(f.aligned_pose)
            assert err_aligned < 0.004 and err_aligned < 0.5 * err_init, (err_aligned, err_init)


# ------------------------------------------------------------------------------------------------ grasps


def _urdf_boxes():
    """Finger boxes straight from the URDF, in the TCP frame at opening 0 (independent of grasps.py)."""
    from mofeas.robot import asset_dir

    root = ET.parse(asset_dir() / "urdf" / "panda.urdf").getroot()
    joints = {j.get("name"): j for j in root.iter("joint")}
    tcp_z = float(joints["panda_hand_tcp_joint"].find("origin").get("xyz").split()[2])
    finger_z = float(joints["panda_finger_joint1"].find("origin").get("xyz").split()[2])
    out = []
    for link in root.iter("link"):
        side = {"panda_leftfinger": 1, "panda_rightfinger": -1}.get(link.get("name"))
        if side is None:
            continue
        for col in link.findall("collision"):
            xyz = np.array([float(v) for v in col.find("origin").get("xyz").split()])
            roll = float(col.find("origin").get("rpy").split()[0])
            size = [float(v) for v in col.find("geometry/box").get("size").split()]
            xyz[2] += finger_z - tcp_z
            out.append((side, xyz, roll, size))
    return out, tcp_z


def _gripper_fcl(tcp: np.ndarray, width: float, boxes, tcp_z, hand_mesh):
    objs = []
    for side, xyz, roll, size in boxes:
        c, s = np.cos(roll), np.sin(roll)
        R_local = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
        p = xyz + np.array([0, side * width / 2, 0])
        T = tcp @ np.block([[R_local, p[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]])
        objs.append(fcl.CollisionObject(fcl.Box(*size), fcl.Transform(T[:3, :3], T[:3, 3])))
    hand_T = tcp.copy()
    hand_T[:3, 3] -= tcp_z * tcp[:3, 2]
    bvh = _bvh(hand_mesh)
    objs.append(fcl.CollisionObject(bvh, fcl.Transform(hand_T[:3, :3], hand_T[:3, 3])))
    return objs


def test_grasps_antipodal_in_friction_cone_and_collision_free(small_scene):
    from mofeas.robot import asset_dir

    res = small_scene
    boxes, tcp_z = _urdf_boxes()
    hand_mesh = trimesh.load(asset_dir() / "meshes" / "collision" / "hand.stl", force="mesh")
    obstacles = [_fcl_mesh(o.mesh) for o in res.scene.objects]
    table = res.scene.table_mesh()
    obstacles.append(fcl.CollisionObject(fcl.Box(*table.extents), fcl.Transform(table.bounds.mean(axis=0))))
    checked = 0
    all_grasps = np.concatenate([c.grasps for c in res.clouds])
    assert len(all_grasps) > 10
    for k, obj in enumerate(res.scene.objects):
        cands = res.candidates[k]
        if len(cands) == 0:
            continue
        arr = cands.to_array()
        # every shard grasp of this object is one of its checked candidates
        mine = all_grasps[all_grasps[:, 16] == obj.object_id]
        for g in mine[:5]:
            assert np.isclose(arr, g, atol=1e-6).all(axis=1).any()
        for i in np.linspace(0, len(cands) - 1, min(8, len(cands))).astype(int):
            p = cands.contacts[i]
            _, dist, face = _closest(obj.mesh, p)
            assert dist.max() < 1e-4, "contacts lie on the surface"
            n = obj.mesh.face_normals[face]
            axis = (p[1] - p[0]) / np.linalg.norm(p[1] - p[0])
            half_angle = max(
                np.arccos(np.clip(axis @ -n[0], -1, 1)), np.arccos(np.clip(-axis @ -n[1], -1, 1))
            )
            mu = np.tan(half_angle)
            assert mu <= 0.4 + 1e-6 and np.isclose(cands.score[i], 1.1 - cands.mu_min[i])
            assert abs(mu - cands.mu_min[i]) < 0.05  # independent normals (trimesh) agree with the sampler
            # closing axis = grasp y; contacts between the finger pads
            R, w = cands.rotation[i], cands.width[i]
            assert abs(abs(axis @ R[:, 1]) - 1) < 1e-6
            assert np.linalg.norm(p[1] - p[0]) <= w <= 0.08 + 1e-9
            tcp = shards.grasp_to_tcp(arr[i : i + 1])[0]
            local = (p - tcp[:3, 3]) @ tcp[:3, :3]
            assert (np.abs(local[:, 0]) <= 0.00875 + 1e-6).all()  # within the pad's 17.5 mm
            assert (local[:, 2] <= 0.0095 + 1e-6).all() and (local[:, 2] >= 0.0095 - 0.0185 - 1e-6).all()
            # python-fcl: the real hand mesh and the URDF finger boxes touch nothing
            for part in _gripper_fcl(tcp, w, boxes, tcp_z, hand_mesh):
                for obs in obstacles:
                    assert not fcl.collide(part, obs, fcl.CollisionRequest(), fcl.CollisionResult())
            checked += 1
    assert checked >= 5


def test_every_cloud_carries_the_scene_truth(small_scene):
    scene = small_scene.scene
    for cloud in small_scene.clouds:
        t = cloud.truth
        assert t is not None and t.object_ids.tolist() == scene.object_ids
        for k, o in enumerate(scene.objects):
            v = objects.object_mesh(int(t.mesh_ids[k])).vertices * t.scales[k]
            assert np.abs(trimesh.transform_points(v, t.poses[k]) - o.mesh.vertices).max() <= 1e-9
        np.testing.assert_allclose(truth.fixture_meshes(cloud)[0][1].bounds, scene.table_mesh().bounds)


def test_per_object_limit_and_diversity(small_scene):
    for cloud in small_scene.clouds:
        ids, counts = np.unique(cloud.grasp_object_ids, return_counts=True)
        assert (counts <= 20).all()
        assert set(ids) <= set(np.unique(cloud.object_ids[cloud.object_ids >= 0]))
    # selection spreads grasps out: mean pairwise distance beats a pure top-score pick
    cands = max(small_scene.candidates.values(), key=len)
    if len(cands) > 40:
        st = grasp_mod.GraspSettings()
        sel = grasp_mod.select_diverse(cands, st)
        top = np.argsort(-cands.score, kind="stable")[: len(sel)]

        def spread(idx):
            t = cands.translation[idx]
            return np.mean(np.linalg.norm(t[:, None] - t[None], axis=2))

        assert len(sel) == 20 and spread(sel) > spread(top)
        assert cands.score[sel[0]] == cands.score.max()


# ------------------------------------------------------------------------------------------------ bad input


def test_bad_inputs(tmp_path):
    garbage = tmp_path / "broken.obj"
    garbage.write_bytes(b"\x00\x01 this is not a mesh \xff")
    with pytest.raises(objects.MeshError, match="broken.obj"):
        objects.load_mesh_file(garbage)
    with pytest.raises(objects.MeshError, match="not found"):
        objects.load_mesh_file(tmp_path / "missing.obj")
    with pytest.raises(objects.MeshError, match=r"168\.obj.*not finite"):
        objects.load_mesh_file(objects.random_urdf_path(168), objects.RANDOM_URDF_SCALE)
    with pytest.raises(ValueError, match="empty scene"):
        scenes.build_scene("train", 0, 0, scenes.SceneSettings(objects_per_scene=0))
    with pytest.raises(ValueError, match="unknown split 'bogus'"):
        scenes.build_scene("bogus", 0, 0)
    with pytest.raises(ValueError, match="unknown split"):
        synth.scene_ids_for("test_seen")
    with pytest.raises(ValueError, match="unknown preset"):
        synth.SynthSettings.preset("huge")


def test_cli_synth_and_stats(tmp_path, capsys):
    from mofeas import cli

    rc = cli.main(
        [
            "synth",
            "--split",
            "seen",
            "--scenes",
            "1",
            "--seed",
            "1",
            "--preset",
            "small",
            "--workers",
            "1",
            "--out",
            str(tmp_path),
            "--no-progress",
        ]
    )
    assert rc == 0
    shard = tmp_path / "seen" / "scene_0100.h5"
    s = shards.read_shard(shard)
    assert s.split == "seen" and len(s.scenes) == 4
    # every cloud carries the truth of every placed object: the same layout, rebuilt here from the seed
    assert s.schema_version == 2
    layout = scenes.build_scene("seen", 100, 1, SMALL.scene)
    for key, cloud in s.scenes.items():
        assert cloud.truth is not None, key
        assert cloud.truth.object_ids.tolist() == layout.object_ids, key
        np.testing.assert_array_equal(cloud.truth.poses, np.stack([o.pose for o in layout.objects]))
        assert cloud.truth.fixture_kinds == ["table"]
        assert set(cloud.grasp_object_ids.tolist()) <= set(layout.object_ids)
    meshes = truth.object_meshes(cloud)
    assert sorted(meshes) == sorted(layout.object_ids)
    for o in layout.objects:
        assert np.abs(meshes[o.object_id].vertices - o.mesh.vertices).max() <= 1e-9
    assert cli.main(["synth", "--split", "nope", "--out", str(tmp_path)]) == 2
    assert "unknown split" in capsys.readouterr().err
    assert cli.main(["stats", str(tmp_path / "seen")]) == 0
    assert "seen" in capsys.readouterr().out
    png = tmp_path / "scene.png"
    assert cli.main(["show", str(shard), "--scene", "0", "--out", str(png)]) == 0
    assert png.stat().st_size > 10_000


@pytest.mark.slow
def test_same_bytes_whatever_the_worker_count(tmp_path):
    one = synth.generate_split(
        "similar", [130, 131], 5, tmp_path / "one", preset="small", workers=1, progress=False
    )
    two = synth.generate_split(
        "similar", [130, 131], 5, tmp_path / "two", preset="small", workers=2, progress=False
    )
    for a, b in zip(one, two):
        assert pathlib.Path(a["path"]).read_bytes() == pathlib.Path(b["path"]).read_bytes()


def test_data_modules_do_not_import_torch():
    import subprocess
    import sys

    code = (
        "import sys, mofeas.io, mofeas.data.synth, mofeas.data.graspnet, mofeas.data.subsets, "
        "mofeas.data.scene_figure, mofeas.data.stats, mofeas.cli.show, mofeas.cli.stats; "
        "assert 'torch' not in sys.modules, 'torch imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True, env={**__import__("os").environ})


def _object_point_errors_mm(clouds):
    """Per cloud: the 99th percentile distance (mm) of object points to their object's true mesh (open3d)."""
    import open3d as o3d
    from mofeas.data import truth

    out = []
    for cloud in clouds:
        d = []
        for oid, mesh in truth.object_meshes(cloud).items():
            pts = cloud.points[cloud.object_ids == oid].astype(np.float32)
            if not len(pts):
                continue
            rs = o3d.t.geometry.RaycastingScene()
            rs.add_triangles(
                o3d.t.geometry.TriangleMesh.from_legacy(
                    o3d.geometry.TriangleMesh(
                        o3d.utility.Vector3dVector(mesh.vertices), o3d.utility.Vector3iVector(mesh.faces)
                    )
                )
            )
            d.append(rs.compute_distance(o3d.core.Tensor(pts)).numpy())
        out.append(1e3 * np.percentile(np.concatenate(d), 99))
    return np.array(out)


def _surface_distances_m(mesh, pts):
    import open3d as o3d

    rs = o3d.t.geometry.RaycastingScene()
    rs.add_triangles(
        o3d.t.geometry.TriangleMesh.from_legacy(
            o3d.geometry.TriangleMesh(
                o3d.utility.Vector3dVector(mesh.vertices), o3d.utility.Vector3iVector(mesh.faces)
            )
        )
    )
    return rs.compute_distance(o3d.core.Tensor(np.asarray(pts, np.float32))).numpy()


def test_cluttered_tiles_one_ordinary_capture():
    # The paper tiles one captured scene three times. Captured whole, the 1.3 m-wide tiling put the cameras 2.6x
    # further away than on any other split, with 4x the depth noise (90th percentile of object points 4-5 mm off
    # their surface, against 1.3-1.5 mm; issue 12's 3.4% spurious target blocks). Now the copy at offset 0 is
    # captured like an ordinary scene and its cloud is tiled.
    settings = synth.SynthSettings.preset("small", objects_per_scene=3)
    res = synth.generate_scene("cluttered", 1000, 4, settings)
    placed = res.scene.objects
    assert res.scene.tile_offsets_y == (-0.45, 0.0, 0.45)
    assert len(scenes.observed_tile(res.scene).objects) * 3 == len(placed) == 9
    for name, frames in res.frames.items():  # the ordinary range, not 2.6x it
        cam = synth.camera_model(name, settings.sensing.image_width)
        for f in frames:
            assert np.linalg.norm(f.true_pose[:3, 3] - (0.0, 0.0, 0.04)) == pytest.approx(cam.distance_m)
    n = len(placed) // 3
    for cloud in res.clouds:
        near, off = [], []
        for o in placed:
            d = _surface_distances_m(o.mesh, cloud.points[cloud.object_ids == o.object_id])
            near.append(int((d < 0.005).sum()))
            off.append(d[d < 0.02])
        # every copy is seen exactly as the captured one (an exact translation of its points)
        assert near[:n] == near[n : 2 * n] == near[2 * n :] and min(near) > 50, near
        off = np.concatenate(off)
        assert len(off) == int((cloud.object_ids >= 0).sum())  # every object point is on its own copy
        assert np.percentile(off, 90) < 0.0025
    # the table is one plane across the three stretches, at the table voxel size
    table = res.clouds[0].points[res.clouds[0].object_ids == -1]
    assert np.ptp(table[:, 1]) > 1.2
    assert len(np.unique(np.floor(table / settings.sensing.table_voxel_m).astype(int), axis=0)) == len(table)


def test_failed_registrations_are_left_out_of_the_clouds():
    # Seen scene 105 with seed 2 (experiments/run_table1.py's Seen split): two of its four frames register 5-20 cm
    # off. Without the gate their ghost is in the clouds; with it (the default) every cloud stays on its meshes.
    from mofeas.data import synth

    settings = synth.SynthSettings.preset("small", objects_per_scene=7)
    gated = synth.generate_scene("seen", 105, 2, settings)
    rejected = [f for frames in gated.frames.values() for f in frames if not f.registered]
    assert rejected and all(f.registration_error_m > 0.005 for f in rejected)
    assert all(
        f.registration_error_m <= 0.005 for frames in gated.frames.values() for f in frames if f.registered
    )
    assert _object_point_errors_mm(gated.clouds).max() < 8.0
    off = dataclasses.replace(
        settings, sensing=dataclasses.replace(settings.sensing, max_registration_error_m=0.0)
    )
    ungated = synth.generate_scene("seen", 105, 2, off)
    assert _object_point_errors_mm(ungated.clouds).max() > 20.0


def test_show_figure_has_units_legends_and_equal_aspect(tmp_path):
    # issue 16, item 7: a picture a user reads without help
    from mofeas import io
    from mofeas.data import scene_figure
    from mofeas.io import FAILURE_STAGES
    from toys.data import write_toy_shard

    scene = io.read_scene(write_toy_shard(tmp_path / "toy.h5", scenes=1, seed=3, grasps_per_object=4), 0)
    stages = np.arange(len(scene.grasps)) % 5
    fig, shown = scene_figure.figure(scene, stages=stages)
    ax1, ax2, ax3, ax4 = fig.axes[:4]
    for ax in (ax1, ax2, ax3):
        assert (ax.get_xlabel(), ax.get_ylabel(), ax.get_zlabel()) == ("x (m)", "y (m)", "z (m)")
        spans = [np.ptp(lim) for lim in (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())]
        assert np.allclose(spans, spans[0]) and np.allclose(ax.get_box_aspect(), ax.get_box_aspect()[0])
        assert all(len(axis.get_major_ticks()) <= 6 for axis in (ax.xaxis, ax.yaxis, ax.zaxis))
    assert (ax4.get_xlabel(), ax4.get_ylabel()) == ("x (m)", "y (m)")
    cloud_legend = [t.get_text() for t in ax1.get_legend().get_texts()]
    assert {"table", "grasp target", "robot base"} <= set(cloud_legend)
    stage_legend = [t.get_text() for t in ax4.get_legend().get_texts()]
    assert stage_legend == [FAILURE_STAGES[k] for k in sorted(set(stages.tolist()))]
    assert FAILURE_STAGES[int(stages[shown])] in ax3.get_title()
    import matplotlib.pyplot as plt

    plt.close(fig)
