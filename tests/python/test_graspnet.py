# SPDX-License-Identifier: Apache-2.0
"""GraspNet-1Billion reader on a tiny dataset the test writes itself in exactly the real layout
(depth/label PNGs, meta .mat, camK/camera_poses/cam0_wrt_table .npy, grasp_label and collision_label npz)."""

from __future__ import annotations

import pathlib

import numpy as np
import pytest
import scipy.io
from mofeas.data import graspnet, objects, scenes, sensing
from mofeas.io import shards
from PIL import Image

SCENE = 100  # a "seen" scene
OBJECTS = [5, 12]
ANNS = 3
V, A, D = 300, 12, 4


def _views(n):  # Fibonacci lattice, written out again here as the reference
    out = []
    for i in range(n):
        z = (2 * i + 1) / n - 1
        out.append(
            [
                np.sqrt(1 - z * z) * np.cos(2 * i * np.pi * 0.6180339887498949),
                np.sqrt(1 - z * z) * np.sin(2 * i * np.pi * 0.6180339887498949),
                z,
            ]
        )
    return np.array(out)


def write_fixture(root: pathlib.Path):
    """Renders 2 objects on a table from 3 realsense viewpoints and writes GraspNet's files."""
    rng = np.random.default_rng(0)
    placed = scenes.place_objects(OBJECTS, rng, scenes.SceneSettings())
    scene = scenes.SynthScene(SCENE, "seen", placed, 0.35, 0.45, 0.03, np.eye(4), np.zeros((1, 2)))
    renderer = sensing.SceneRenderer(scene)
    cam = sensing.realsense(320)
    K = cam.intrinsics()
    poses = sensing.camera_trajectory(scene, cam, sensing.SensingSettings(frames=ANNS), 0)
    # table frame chosen by GraspNet's calibration: cam0_wrt_table; camera_poses relative to camera 0
    cam0 = poses[0]
    cam_dir = root / "scenes" / f"scene_{SCENE:04d}" / "realsense"
    for sub in ("depth", "label", "meta", "annotations", "rgb"):
        (cam_dir / sub).mkdir(parents=True)
    np.save(cam_dir / "camK.npy", K)
    np.save(cam_dir / "cam0_wrt_table.npy", cam0)
    np.save(cam_dir / "camera_poses.npy", np.stack([np.linalg.inv(cam0) @ T for T in poses]))
    (root / "scenes" / f"scene_{SCENE:04d}" / "object_id_list.txt").write_text(
        "".join(f"{i}\n" for i in OBJECTS)
    )
    for ann, T in enumerate(poses):
        depth, ids, _ = renderer.render(cam, T)
        Image.fromarray(np.rint(depth * 1000).astype(np.uint16)).save(cam_dir / "depth" / f"{ann:04d}.png")
        Image.fromarray(np.where(ids >= 0, ids + 1, 0).astype(np.uint8)).save(
            cam_dir / "label" / f"{ann:04d}.png"
        )
        obj_in_cam = np.stack([(np.linalg.inv(T) @ o.pose)[:3] for o in placed], axis=2)  # [3, 4, n]
        scipy.io.savemat(
            cam_dir / "meta" / f"{ann:04d}.mat",
            {
                "poses": obj_in_cam,
                "cls_indexes": np.array([[i + 1 for i in OBJECTS]]),
                "intrinsic_matrix": K,
                "factor_depth": np.array([[1000.0]]),
            },
        )
    labels = {}
    (root / "grasp_label").mkdir()
    for oid in OBJECTS:
        mesh = objects.object_mesh(oid)
        pts = mesh.sample(4, seed=oid).astype(np.float32)  # grasp points in the object frame
        offsets = np.zeros((4, V, A, D, 3), np.float32)
        offsets[..., 0] = (np.arange(A) * np.pi / A)[None, None, :, None]
        offsets[..., 1] = (0.01 * (np.arange(D) + 1))[None, None, None, :]
        offsets[..., 2] = rng.uniform(0.02, 0.09, (4, V, A, D))
        fric = rng.choice([-1.0, 0.1, 0.2, 0.4, 0.5, 0.8], size=(4, V, A, D)).astype(np.float32)
        np.savez(root / "grasp_label" / f"{oid:03d}_labels.npz", points=pts, offsets=offsets, scores=fric)
        labels[oid] = (pts, offsets, fric)
    coll = {f"arr_{i}": rng.random((4, V, A, D)) < 0.3 for i in range(len(OBJECTS))}
    (root / "collision_label" / f"scene_{SCENE:04d}").mkdir(parents=True)
    np.savez(root / "collision_label" / f"scene_{SCENE:04d}" / "collision_labels.npz", **coll)
    return scene, poses, labels, coll


@pytest.fixture(scope="module")
def fixture(tmp_path_factory):
    root = tmp_path_factory.mktemp("graspnet")
    return root, *write_fixture(root)


def test_frame_cloud_in_table_frame(fixture):
    root, scene, poses, _, _ = fixture
    ds = graspnet.GraspNetDataset(root)
    assert ds.object_id_list(SCENE) == OBJECTS
    np.testing.assert_allclose(ds.table_from_camera(SCENE, "realsense", 2), poses[2], atol=1e-9)
    f = ds.frame(SCENE, "realsense", 1)
    table = f.object_ids < 0
    assert np.abs(f.points[table, 2]).max() < 0.002  # depth in mm: table at z = 0 within quantisation
    for o in scene.objects:
        mine = f.points[f.object_ids == o.object_id]
        assert len(mine) > 50
        np.testing.assert_allclose(f.object_poses[o.object_id], o.pose, atol=1e-6)
        import open3d as o3d

        rs = o3d.t.geometry.RaycastingScene()
        rs.add_triangles(
            o3d.core.Tensor(o.mesh.vertices.astype(np.float32)),
            o3d.core.Tensor(o.mesh.faces.astype(np.uint32)),
        )
        assert rs.compute_distance(o3d.core.Tensor(mine.astype(np.float32))).numpy().max() < 0.003


def test_grasps_follow_loadgrasp(fixture):
    root, scene, _, labels, coll = fixture
    ds = graspnet.GraspNetDataset(root)
    grasps = ds.object_grasps(SCENE, "realsense", 0)
    views = _views(V)
    for i, oid in enumerate(OBJECTS):
        pts, offsets, fric = labels[oid]
        keep = (fric > 0) & (fric <= 0.4) & ~coll[f"arr_{i}"]
        keep &= offsets[..., 2] <= 0.08  # wider than the Panda opens: dropped
        arr = grasps[oid]
        assert len(arr) == keep.sum() > 0
        g = shards.unpack_grasps(arr)
        np.testing.assert_allclose(g.score, 1.1 - fric[keep], atol=1e-6)
        assert (g.object_id == oid).all() and np.allclose(g.height, 0.02)
        T = scene.objects[i].pose
        ip, iv, ia, idp = np.nonzero(keep)
        np.testing.assert_allclose(g.translation, pts[ip] @ T[:3, :3].T + T[:3, 3], atol=1e-5)
        np.testing.assert_allclose(g.depth, 0.01 * (idp + 1), atol=1e-6)
        np.testing.assert_allclose(g.width, offsets[ip, iv, ia, idp, 2], atol=1e-6)
        # approach = -view (object frame); angle 0 puts the jaw axis horizontal in the object frame
        x_obj = g.rotation[:, :, 0] @ T[:3, :3]
        np.testing.assert_allclose(
            x_obj, -views[iv] / np.linalg.norm(views[iv], axis=1, keepdims=True), atol=1e-5
        )
        y_obj = g.rotation[:, :, 1] @ T[:3, :3]
        y0 = np.stack([views[iv, 1], -views[iv, 0], np.zeros(len(iv))], 1)
        y0 /= np.linalg.norm(y0, axis=1, keepdims=True)
        z0 = np.cross(x_obj, y0)
        ang = ia * np.pi / A
        np.testing.assert_allclose(y_obj, np.cos(ang)[:, None] * y0 + np.sin(ang)[:, None] * z0, atol=1e-5)


def test_build_shard_round_trip(fixture, tmp_path):
    root, *_ = fixture
    settings = graspnet.GraspNetShardSettings(frames=ANNS, frames_per_cloud=2)
    path = graspnet.write_scene_shard(root, SCENE, "realsense", tmp_path, "seen", settings)
    shard = shards.read_shard(path)
    assert shard.source == "graspnet" and shard.split == "seen" and len(shard.scenes) == ANNS
    ds = graspnet.GraspNetDataset(root)
    for s in shard.scenes.values():
        assert set(np.unique(s.object_ids)) <= {-1, *OBJECTS}
        ids, counts = np.unique(s.grasp_object_ids, return_counts=True)
        assert len(ids) == 2 and (counts <= 20).all()
        full = ds.object_grasps(SCENE, "realsense", s.frame)
        for row in s.grasps[:10]:
            assert np.isclose(full[int(row[16])], row, atol=1e-6).all(axis=1).any()


def test_errors_name_the_path(fixture, tmp_path):
    root, *_ = fixture
    with pytest.raises(ValueError, match="unknown GraspNet split"):
        graspnet.split_scene_ids("bogus")
    assert graspnet.split_scene_ids("novel")[0] == 160 and len(graspnet.split_scene_ids("train")) == 100
    ds = graspnet.GraspNetDataset(root)
    with pytest.raises(graspnet.GraspNetError, match=r"depth/0007\.png: missing file"):
        ds.depth(SCENE, "realsense", 7)
    with pytest.raises(graspnet.GraspNetError, match="scene_0101"):
        ds.object_id_list(101)
    bad = tmp_path / "bad"
    (bad / "grasp_label").mkdir(parents=True)
    np.savez(bad / "grasp_label" / "005_labels.npz", points=np.zeros((2, 3)))
    with pytest.raises(graspnet.GraspNetError, match=r"005_labels\.npz.*offsets"):
        graspnet.GraspNetDataset(bad).grasp_labels(5)
    (bad / "grasp_label" / "006_labels.npz").write_bytes(b"garbage")
    with pytest.raises(graspnet.GraspNetError, match=r"006_labels\.npz: unreadable"):
        graspnet.GraspNetDataset(bad).grasp_labels(6)
    meta_dir = bad / "scenes" / "scene_0100" / "realsense" / "meta"
    meta_dir.mkdir(parents=True)
    scipy.io.savemat(meta_dir / "0000.mat", {"poses": np.zeros((3, 4, 1))})
    with pytest.raises(graspnet.GraspNetError, match=r"0000\.mat: field 'cls_indexes' missing"):
        graspnet.GraspNetDataset(bad).meta(SCENE, "realsense", 0)
    with pytest.raises(graspnet.GraspNetError, match="root folder not found"):
        graspnet.GraspNetDataset(tmp_path / "nowhere")


def _copy(fixture, tmp_path) -> pathlib.Path:
    import shutil

    root = fixture[0]
    return pathlib.Path(shutil.copytree(root, tmp_path / "graspnet"))


def test_cli_selects_exactly_the_given_scenes_and_annotations(fixture, tmp_path, capsys):
    """Issue 16, item 9: --scene-ids and --ann-ids select exactly those; a scene the root lacks is named."""
    from mofeas import cli

    root = fixture[0]
    out = tmp_path / "out"
    assert (
        cli.main(
            [
                "graspnet",
                "--root",
                str(root),
                "--split",
                "seen",
                "--scene-ids",
                str(SCENE),
                "--ann-ids",
                "0,2",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    shard = shards.read_shard(out / "seen" / f"graspnet_scene_{SCENE:04d}_realsense.h5")
    assert sorted(s.frame for s in shard.scenes.values()) == [0, 2]
    assert "anns=0,2" in shard.generator
    assert (
        cli.main(["graspnet", "--root", str(root), "--split", "seen", "--scene-ids", "7", "--out", str(out)])
        == 3
    )
    err = capsys.readouterr().err
    assert "scene_0007: no scene 7 in this GraspNet root" in err
    assert (
        cli.main(
            [
                "graspnet",
                "--root",
                str(root),
                "--split",
                "seen",
                "--scene-ids",
                str(SCENE),
                "--ann-ids",
                "0,9",
                "--out",
                str(tmp_path / "o2"),
            ]
        )
        == 3
    )
    assert "annotation ids [9] outside [0, 3)" in capsys.readouterr().err


def test_an_8_bit_depth_png_is_refused(fixture, tmp_path):
    root = _copy(fixture, tmp_path)
    path = root / "scenes" / f"scene_{SCENE:04d}" / "realsense" / "depth" / "0000.png"
    Image.fromarray(np.zeros((8, 8), np.uint8)).save(path)
    with pytest.raises(
        graspnet.GraspNetError, match=r"0000\.png: expected a single-channel 16-bit depth PNG, got uint8"
    ):
        graspnet.GraspNetDataset(root).depth(SCENE, "realsense", 0)


def test_collision_arrays_follow_the_annotations_object_order(fixture, tmp_path):
    """graspnetAPI's loadGrasp pairs collision arr_i with the annotation's i-th object: with the meta file's
    objects listed in the other order, arr_0 now masks OBJECTS[1]'s grasps."""
    _, _, _, labels, coll = fixture
    root = _copy(fixture, tmp_path)
    meta = root / "scenes" / f"scene_{SCENE:04d}" / "realsense" / "meta" / "0000.mat"
    m = scipy.io.loadmat(meta)
    scipy.io.savemat(
        meta,
        {
            "poses": m["poses"][:, :, ::-1],
            "cls_indexes": m["cls_indexes"][:, ::-1],
            "intrinsic_matrix": m["intrinsic_matrix"],
            "factor_depth": m["factor_depth"],
        },
    )
    grasps = graspnet.GraspNetDataset(root).object_grasps(SCENE, "realsense", 0)
    for i, oid in enumerate(OBJECTS[::-1]):  # the annotation's order
        pts, offsets, fric = labels[oid]
        keep = (fric > 0) & (fric <= 0.4) & ~coll[f"arr_{i}"] & (offsets[..., 2] <= 0.08)
        assert len(grasps[oid]) == keep.sum() > 0


def test_a_numpy_friction_threshold_keeps_mu_at_the_threshold(fixture):
    ds = graspnet.GraspNetDataset(fixture[0])
    as_float = ds.object_grasps(SCENE, "realsense", 0, friction_max=0.4)
    as_numpy = graspnet.GraspNetDataset(fixture[0]).object_grasps(
        SCENE, "realsense", 0, friction_max=np.float64(0.4)
    )
    below = graspnet.GraspNetDataset(fixture[0]).object_grasps(SCENE, "realsense", 0, friction_max=0.39)
    for oid in OBJECTS:
        np.testing.assert_array_equal(as_numpy[oid], as_float[oid])
        assert len(as_float[oid]) > len(below[oid])  # the fixture has mu == 0.4 grasps, kept
