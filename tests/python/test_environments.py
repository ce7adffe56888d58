# SPDX-License-Identifier: Apache-2.0
"""The structured environment families of ``mofeas synth --env`` (issue 14): layouts, fixtures in the
clouds and the truth group, determinism, bad input, and that the shelf family makes the planner decide."""

from __future__ import annotations

import pathlib
import subprocess
import sys

import numpy as np
import pytest
import trimesh
from mofeas import io
from mofeas.data import environments, scenes, synth, truth

FIXTURE_FAMILIES = ("shelf", "cabinet", "bin", "overhang")


def _scene(env: str, split: str = "seen", scene_id: int = 100, seed: int = 0) -> scenes.SynthScene:
    return scenes.build_scene(split, scene_id, seed, scenes.SceneSettings(env=env))


def _synth(out, env: str, split: str = "seen", ids=(100,), seed: int = 0, workers: int = 1) -> list[dict]:
    """``mofeas synth --env ENV --preset small`` through the API, without a progress bar."""
    return synth.generate_split(
        split, list(ids), seed, out, preset="small", workers=workers, progress=False, overrides={"env": env}
    )


@pytest.mark.parametrize("env", FIXTURE_FAMILIES)
def test_fixtures_are_watertight_solid_boxes(env):
    scene = _scene(env)
    assert scene.fixtures, f"{env}: no fixture"
    for f in scene.fixtures:
        mesh = f.mesh()
        assert mesh.is_watertight and mesh.is_winding_consistent
        assert mesh.volume == pytest.approx(float(np.prod(f.extents)), rel=1e-9)
        assert np.allclose(f.pose[:3, :3] @ f.pose[:3, :3].T, np.eye(3), atol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("env", FIXTURE_FAMILIES + ("dense",))
@pytest.mark.parametrize("split,scene_id", [("train", 3), ("novel", 161)])
def test_no_object_intersects_a_fixture_or_another_object(env, split, scene_id):
    """FCL (through trimesh) on the solids: objects are pairwise disjoint and disjoint from every fixture;
    all of it lies on the table top (z >= 0) inside its edges."""
    scene = _scene(env, split, scene_id)
    objs = trimesh.collision.CollisionManager()
    for k, o in enumerate(scene.objects):
        objs.add_object(f"o{k}", o.mesh)
    assert not objs.in_collision_internal(), f"{env}: two objects intersect"
    if scene.fixtures:
        fixtures = trimesh.collision.CollisionManager()
        for j, f in enumerate(scene.fixtures):
            fixtures.add_object(f"f{j}", f.mesh())
        hit, names = objs.in_collision_other(fixtures, return_names=True)
        assert not hit, f"{env}: object/fixture intersections {sorted(names)}"
    for mesh in [o.mesh for o in scene.objects] + [f.mesh() for f in scene.fixtures]:
        lo, hi = mesh.bounds
        assert lo[2] >= -1e-9
        assert (np.abs(lo[:2]) <= [scene.table_half_x_m, scene.table_half_y_m]).all()
        assert (np.abs(hi[:2]) <= [scene.table_half_x_m, scene.table_half_y_m]).all()


@pytest.mark.slow
def test_family_contents():
    """What each family promises: shelf levels with objects on every level (the inner ones included), cabinet
    doors partly closed, bin walls that matter with objects inside, an overhang with objects behind it and under
    it, and a dense table of 20 or more objects."""
    for scene_id in (100, 101, 102):
        shelf = _scene("shelf", scene_id=scene_id)
        boards = sorted({round(f.pose[2, 3], 6) for f in shelf.fixtures if f.kind == "shelf_board"})
        assert 3 <= len(boards) <= 5  # 2-4 levels and the top board
        tops = sorted({round(b + environments.BOARD_M / 2, 6) for b in boards[:-1]})
        rests = {round(min(tops, key=lambda z: abs(z - o.mesh.bounds[0, 2])), 6) for o in shelf.objects}
        assert rests == set(tops), "a shelf level without objects"
        assert {"shelf_back", "shelf_side"} <= {f.kind for f in shelf.fixtures}

        bin_scene = _scene("bin", scene_id=scene_id)
        walls = [f for f in bin_scene.fixtures if f.kind == "bin_wall"]
        assert min(f.extents[2] for f in walls) >= 0.22  # walls of 24-32 cm, less the 1.5 cm floor
        inside = [f for f in bin_scene.fixtures if f.kind == "bin_floor"]
        for o in bin_scene.objects:
            c = o.mesh.bounds.mean(axis=0)
            local = [np.linalg.inv(f.pose) @ np.r_[c, 1.0] for f in inside]
            assert any((np.abs(p[:2]) < f.extents[:2] / 2).all() for p, f in zip(local, inside))

        dense = _scene("dense", scene_id=scene_id)
        assert len(dense.objects) >= 20 and not dense.fixtures

        over = _scene("overhang", scene_id=scene_id)
        plate = next(f for f in over.fixtures if f.kind == "overhang_plate")
        # x of each object's centre in the plate's frame (x away from the robot)
        along = [(np.linalg.inv(plate.pose) @ np.r_[o.mesh.bounds.mean(0), 1])[0] for o in over.objects]
        under = [
            o
            for o, x in zip(over.objects, along)
            if o.mesh.bounds[1, 2] < plate.pose[2, 3] - plate.extents[2] / 2 and abs(x) < plate.extents[0] / 2
        ]
        behind = [x for x in along if x > plate.extents[0] / 2]
        assert len(under) >= 1 and len(behind) >= len(over.objects) // 2
        assert len(under) + len(behind) == len(over.objects)
        assert plate.pose[0, 3] < 0.0  # the plate stands between the robot (x < -0.35 m) and those objects
    doors = [
        f
        for sid in range(100, 106)
        for f in _scene("cabinet", scene_id=sid).fixtures
        if f.kind == "cabinet_door"
    ]
    assert doors
    # a door's yaw is its opening angle (15-45 degrees) plus its cabinet's yaw (|yaw| <= YAW_RANGE_RAD)
    angles = [np.degrees(np.arctan2(f.pose[1, 0], f.pose[0, 0])) for f in doors]
    slack = np.degrees(environments.YAW_RANGE_RAD) + 1e-6
    assert all(15 - slack <= a <= 45 + slack for a in angles), angles


@pytest.mark.parametrize("env", environments.FAMILIES[1:])
def test_base_pose_is_drawn_in_range_and_home_is_clear(env):
    rng_range = environments.BaseRange()
    poses = [_scene(env, scene_id=s).robot_base_pose for s in range(100, 104)]
    xs = [p[0, 3] for p in poses]
    assert len({round(x, 9) for x in xs}) == len(xs), "the base pose does not vary per scene"
    for p in poses:
        yaw = np.arctan2(p[1, 0], p[0, 0])
        assert rng_range.x_m[0] <= p[0, 3] <= rng_range.x_m[1]
        assert rng_range.y_m[0] <= p[1, 3] <= rng_range.y_m[1]
        assert rng_range.yaw_rad[0] <= yaw <= rng_range.yaw_rad[1]
        assert p[2, 3] == 0.0


def test_a_layout_that_cannot_be_placed_is_named_not_a_traceback(tmp_path):
    res = _synth_cli(
        "--env", "bin", "--split", "seen", "--objects-per-scene", "24", "--out", str(tmp_path / "out"),
        "--preset", "small", "--scenes", "1", "--no-progress", cwd=tmp_path,
    )  # fmt: skip
    assert res.returncode == 2, res.stderr
    assert "without a free spot" in res.stderr and "Traceback" not in res.stderr, res.stderr


def test_tabletop_base_varies_only_when_asked_and_keeps_the_layout():
    fixed = [scenes.build_scene("novel", s, 0, scenes.SceneSettings()) for s in (160, 161, 162)]
    varied_settings = scenes.SceneSettings(tabletop_base_varies=True)
    varied = [scenes.build_scene("novel", s, 0, varied_settings) for s in (160, 161, 162)]
    for f in fixed:  # the paper's base: 0.5 m behind the table centre, facing +x
        want = np.eye(4)
        want[0, 3] = -scenes.SceneSettings().base_offset_x_m
        np.testing.assert_array_equal(f.robot_base_pose, want)
    r = environments.BaseRange()
    xs = [v.robot_base_pose[0, 3] for v in varied]
    assert len({round(x, 9) for x in xs}) == len(xs), "the base pose does not vary per scene"
    for f, v in zip(fixed, varied):
        p = v.robot_base_pose
        yaw = np.arctan2(p[1, 0], p[0, 0])
        assert r.x_m[0] <= p[0, 3] <= r.x_m[1] and r.y_m[0] <= p[1, 3] <= r.y_m[1]
        assert r.yaw_rad[0] <= yaw <= r.yaw_rad[1] and p[2, 3] == 0.0
        # the base has its own RNG stream: the same objects at the same poses
        assert [o.object_id for o in f.objects] == [o.object_id for o in v.objects]
        for a, b in zip(f.objects, v.objects):
            np.testing.assert_array_equal(a.pose, b.pose)


def test_tabletop_varied_base_is_recorded_and_not_mixed_on_resume(tmp_path):
    out = tmp_path / "out"
    common = ["--split", "novel", "--preset", "small", "--scenes", "1", "--no-progress", "--out", str(out)]
    res = _synth_cli("--vary-base", *common, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    (path,) = sorted(out.rglob("*.h5"))
    shard = io.read_shard(path)
    assert shard.generator.endswith("base=varied")
    assert any(abs(s.robot_base_pose[0, 3] + 0.5) > 1e-6 for s in shard.scenes.values())
    res = _synth_cli(*common, cwd=tmp_path)  # the fixed-base run may not skip the varied-base shard
    assert res.returncode == 2 and "base 'varied' (asked: 'fixed')" in res.stderr, res.stderr


@pytest.mark.slow
def test_clouds_and_truth_carry_the_fixtures(tmp_path):
    (r,) = _synth(tmp_path, "shelf", seed=2)
    shard = io.read_shard(r["path"])  # the reader validates ids and segmentation against the truth
    assert f"env=shelf layout={environments.LAYOUT_REVISION['shelf']}" in shard.generator
    for scene in shard.scenes.values():
        t = scene.truth
        assert t.fixture_kinds[0] == truth.TABLE and len(t.fixture_kinds) > 1
        fid = scene.object_ids[scene.object_ids >= io.FIXTURE_ID_BEGIN]
        assert len(fid) > 0
        assert set(np.unique(fid)) <= set(
            range(io.FIXTURE_ID_BEGIN + 1, io.FIXTURE_ID_BEGIN + len(t.fixture_kinds))
        )
        np.testing.assert_array_equal(scene.segmentation, io.segmentation_of(scene.object_ids))
        assert (scene.segmentation == 2).sum() == len(fid)
        # every fixture point lies on (within 1.5 cm of the surface of) the box its id names
        pts = scene.points[scene.object_ids >= io.FIXTURE_ID_BEGIN].astype(np.float64)
        ids = fid - io.FIXTURE_ID_BEGIN
        for j in np.unique(ids):
            inv = np.linalg.inv(t.fixture_poses[j])
            local = np.abs(pts[ids == j] @ inv[:3, :3].T + inv[:3, 3])
            half = t.fixture_extents[j] / 2
            outside = np.linalg.norm(np.maximum(local - half, 0.0), axis=1)
            inside = np.where((local <= half).all(axis=1), (half - local).min(axis=1), 0.0)
            assert (outside + inside).max() < 0.015, t.fixture_kinds[j]
        assert not np.allclose(scene.robot_base_pose, scenes.robot_base_pose(scenes.SceneSettings()))


def test_approach_standoffs_run_from_the_pregrasp_to_the_familys_corridor():
    np.testing.assert_allclose(environments.approach_standoffs("shelf", 0.10), [0.10, 0.125, 0.15])
    np.testing.assert_allclose(environments.approach_standoffs("cabinet", 0.10), [0.10, 0.12])
    np.testing.assert_allclose(environments.approach_standoffs("bin", 0.10), [0.10])
    # a family without an entry: the pre-grasp alone
    np.testing.assert_allclose(environments.approach_standoffs("dense", 0.10), [0.10])
    assert set(environments.LAYOUT_REVISION) == set(environments.FAMILIES) - {"tabletop"}


@pytest.mark.slow
@pytest.mark.parametrize("env", ["shelf", "cabinet"])
def test_structured_grasps_clear_the_fixtures_along_their_approach(tmp_path, env):
    """Every stored grasp's hand, moved back along its approach to each of the family's corridor standoffs,
    misses the fixtures (the proposer's hand model against the scene's own fixture meshes). Fails if the
    proposer stops filtering the corridor; at least one grasp must exist for the check to mean anything."""
    from mofeas import grasp as grasp_rule
    from mofeas.data import grasps as grasp_mod

    (r,) = _synth(tmp_path, env, seed=1)
    shard = io.read_shard(r["path"])
    t = next(iter(shard.scenes.values())).truth  # fixture 0 is the table top, which the proposer tests by z
    fixtures = grasp_mod.SceneCollider(
        [truth.box_fixture(t.fixture_extents[j], t.fixture_poses[j]) for j in range(1, len(t.fixture_kinds))]
    )
    settings = synth.SynthSettings.preset("small", env=env).grasps
    rows = np.concatenate([sc.grasps for sc in shard.scenes.values()])
    assert len(rows) > 0
    standoffs = environments.approach_standoffs(env, grasp_rule.PREGRASP_STANDOFF_M)
    assert standoffs[-1] > grasp_rule.PREGRASP_STANDOFF_M
    for standoff in standoffs:
        tcp = grasp_rule.grasp_to_tcp(rows.astype(np.float64), float(standoff))
        hits = fixtures.in_collision(tcp, rows[:, 1].astype(np.float64), settings)
        assert not hits.any(), f"{env}: {hits.sum()} hands inside a fixture at {standoff} m"


def test_a_shard_of_another_layout_revision_is_not_resumed(tmp_path):
    import h5py

    out = tmp_path / "out"
    common = ["--env", "bin", "--split", "seen", "--preset", "small", "--scenes", "1", "--no-progress"]
    res = _synth_cli(*common, "--out", str(out), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    (path,) = sorted(out.rglob("*.h5"))
    old = io.read_shard_header(path).generator
    assert " layout=2" in old
    with h5py.File(path, "r+") as f:  # as a shard written before layout revisions were recorded
        f.attrs["generator"] = old.replace(" layout=2", "")
    res = _synth_cli(*common, "--out", str(out), cwd=tmp_path)
    assert res.returncode == 2 and "layout '1' (asked: '2')" in res.stderr, res.stderr


def test_validator_refuses_fixture_ids_the_truth_lacks(tmp_path):
    (r,) = _synth(tmp_path, "bin", seed=2)
    scene = next(iter(io.read_shard(r["path"]).scenes.values()))
    io.validate_scene(scene)
    bad = io.ShardScene(**{**vars(scene), "object_ids": scene.object_ids.copy()})
    bad.object_ids[np.argmax(bad.object_ids >= io.FIXTURE_ID_BEGIN)] = io.FIXTURE_ID_BEGIN + 50
    with pytest.raises(ValueError, match="object_ids: value 1050"):
        io.validate_scene(bad)
    wrong_seg = io.ShardScene(**{**vars(scene), "segmentation": (scene.object_ids >= 0).astype(np.uint8)})
    with pytest.raises(ValueError, match="segmentation: point"):
        io.validate_scene(wrong_seg)


@pytest.mark.slow
def test_structured_family_same_bytes_whatever_the_worker_count(tmp_path):
    one = _synth(tmp_path / "one", "cabinet", "novel", (160, 161), seed=4, workers=1)
    two = _synth(tmp_path / "two", "cabinet", "novel", (160, 161), seed=4, workers=2)
    for a, b in zip(one, two):
        assert pathlib.Path(a["path"]).read_bytes() == pathlib.Path(b["path"]).read_bytes()
    # another family into the same folder is refused, not silently skipped
    with pytest.raises(ValueError, match="env 'cabinet'"):
        _synth(tmp_path / "one", "shelf", "novel", (160,), seed=4)


def _synth_cli(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "mofeas.cli", "synth", *args],
        cwd=cwd,
        capture_output=True,
        check=False,
        text=True,
    )


@pytest.mark.parametrize(
    "args,message",
    [
        (["--env", "garage"], "unknown environment family 'garage'"),
        (["--env", "shelf", "--base-x", "-0.4", "-0.3"], "footprint inside the table"),
        (["--env", "shelf", "--base-x", "-0.5", "-0.6"], "min <= max"),
        (["--env", "shelf", "--split", "cluttered"], "tabletop construction"),
        (["--env", "dense", "--objects-per-scene", "40"], "must be in [1, 24]"),
        (["--base-yaw", "0", "0.1"], "apply to the structured families"),
        (["--env", "shelf", "--vary-base"], "--vary-base is for tabletop"),
        (["--vary-base", "--base-x", "-0.2", "-0.1"], "footprint inside the table"),
    ],
)
def test_bad_family_input_is_named_before_anything_is_written(tmp_path, args, message):
    out = tmp_path / "out"
    res = _synth_cli(
        *args, "--out", str(out), "--preset", "small", "--scenes", "1", "--no-progress", cwd=tmp_path
    )
    assert res.returncode == 2, res.stderr
    assert message in res.stderr
    assert not out.exists()


@pytest.mark.slow
def test_a_small_shelf_split_makes_the_planner_decide(tmp_path):
    """Three shelf scenes at the documented 10,000-iteration budget: at least one grasp passes both IK stages
    and then exhausts RRT-Connect's budget (failure stage ``path``, cause ``budget``), which no tabletop split
    ever shows. Fails if the family's geometry stops producing planner-decided labels. (Path failures are
    about 0.5% of shelf labels, 0-2 per scene: one scene alone is too few, and scene 100 made none with the
    December 2026 dependency versions.)"""
    from mofeas import labelling

    results = _synth(tmp_path / "data", "shelf", ids=(100, 101, 102))
    assert labelling.run_label_binary([r["path"] for r in results], tmp_path / "labels", threads=2) == 0
    files = [io.read_labels(io.label_file_path(r["path"], tmp_path / "labels")) for r in results]
    lf = files[0]
    scenes = [sc for f in files for sc in f.scenes.values()]
    stages = np.concatenate([sc.failure_stage for sc in scenes])
    causes = np.concatenate([sc.cause_class for sc in scenes])
    iterations = np.concatenate([sc.iterations for sc in scenes])
    path = stages == io.FAILURE_STAGES.index("path")
    assert path.sum() >= 1, np.bincount(stages, minlength=len(io.FAILURE_STAGES))
    assert (causes[path] == io.Cause.BUDGET).all()
    assert (iterations[path] >= lf.max_iterations).all()
    assert (stages == 0).any()  # and the family is not all failures

    # the picture of that failure: the grasp re-planned with its file's seed and the trees kept reproduces
    # the stored label (planner_trees refuses otherwise); the start tree is rooted at home, the goal tree at
    # the pre-grasp, and mofeas show draws them
    import mofeas
    from mofeas.audit import planner_trees

    r, lf, key, scene_labels = next(
        (r, f, k, sl)
        for r, f in zip(results, files)
        for k, sl in f.scenes.items()
        if (sl.failure_stage == io.FAILURE_STAGES.index("path")).any()
    )
    g = int(np.flatnonzero(scene_labels.failure_stage == io.FAILURE_STAGES.index("path"))[0])
    scene = io.read_scene(r["path"], key)
    tcp, parent, tag = planner_trees(r["path"], key, scene, lf, g)
    assert set(np.unique(tag)) == {1, 2} and (parent[tag == 1] >= 0).sum() > 0
    base = scene.robot_base_pose
    home_tcp = base @ mofeas.load_panda().tcp_pose(mofeas.HOME)
    roots = np.flatnonzero(parent < 0)
    assert len(roots) == 2
    pre = labelling.grasp_tcp_pose(scene.grasps[g], standoff_m=0.10)[:3, 3]  # the labeller's standoff
    goal_root = tcp[roots[tag[roots] == 2][0]]
    assert np.linalg.norm(goal_root - pre) < 1e-3  # the goal tree grows from the pre-grasp
    assert np.linalg.norm(tcp[roots[tag[roots] == 1][0]] - home_tcp[:3, 3]) < 1e-6
    out = tmp_path / "trees.png"
    args = [
        "show",
        r["path"],
        "--scene",
        key,
        "--labels",
        str(io.label_file_path(r["path"], tmp_path / "labels")),
        "--trees",
        "--out",
        str(out),
    ]
    res = subprocess.run(
        [sys.executable, "-m", "mofeas.cli", *args], capture_output=True, text=True, check=False
    )
    assert res.returncode == 0, res.stderr
    assert out.stat().st_size > 10_000
