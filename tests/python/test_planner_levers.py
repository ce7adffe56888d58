# SPDX-License-Identifier: Apache-2.0
"""The planner's speed levers (issue 13) keep every verdict exact.

* The leaf test (CheckerSettings.leaf_test: FCL's own leaf test on the octree leaves near the link's cover,
  instead of FCL's traversal from the root) and the early-out agree with the plain FCL checker on 100,000
  configurations near obstacles of the narrow-passage scenes (tools/narrow_passages.py), half of them in
  contact.
* The edge certificate (CollisionChecker.free_extent): every configuration it certifies free along its
  direction is free by the plain FCL checker.
* RRT-Connect gives the same status, iteration count and path with each lever on or off, and the labeller
  the same labels.
"""

from __future__ import annotations

import importlib.util
import pathlib

import mofeas
import numpy as np
import pytest
from mofeas import _core, labelling

REPO = pathlib.Path(__file__).resolve().parents[2]
OPENING = 0.04


def _narrow():
    spec = importlib.util.spec_from_file_location("narrow_passages", REPO / "tools" / "narrow_passages.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def robot():
    return mofeas.load_panda()


@pytest.fixture(scope="module")
def queries():
    return _narrow().queries(1)


def near_contact(exact, rng, lo, hi, count, bisections=10, per_boundary=20, scale=0.003):
    """`count` configurations within a few millimetres of the contact boundary: bisect a random segment
    between a free and a colliding configuration (exact checker), then jitter around the boundary."""
    out = []
    while len(out) < count:
        a, b = rng.uniform(lo, hi), rng.uniform(lo, hi)
        va = exact.is_valid(a, OPENING)
        if va == exact.is_valid(b, OPENING):
            continue
        for _ in range(bisections):
            m = 0.5 * (a + b)
            if exact.is_valid(m, OPENING) == va:
                a = m
            else:
                b = m
        out.extend(np.clip(a + rng.normal(scale=scale, size=(per_boundary, 7)), lo, hi))
    return np.asarray(out[:count])


@pytest.mark.slow
def test_leaf_test_and_early_out_agree_with_fcl_near_obstacles(robot, queries):
    lo, hi = robot.lower_limits, robot.upper_limits
    total = collisions = 0
    for index, q in enumerate(queries):
        scene = _core.Scene.from_points(q["points"], resolution_m=0.01, table_plane=q["table_plane"])
        exact = _core.CollisionChecker(robot, scene, early_out=False)
        leaf = _core.CollisionChecker(robot, scene)
        traversal = _core.CollisionChecker(robot, scene, leaf_test=False)
        configs = near_contact(exact, np.random.default_rng(100 + index), lo, hi, 34000)
        truth = np.array([exact.is_valid(c, OPENING) for c in configs])
        got_leaf = np.array([leaf.is_valid(c, OPENING) for c in configs])
        got_traversal = np.array([traversal.is_valid(c, OPENING) for c in configs])
        assert np.array_equal(got_leaf, truth), (
            f"{q['name']}: {np.sum(got_leaf != truth)} disagreements (leaf test)"
        )
        assert np.array_equal(got_traversal, truth), (
            f"{q['name']}: {np.sum(got_traversal != truth)} (traversal)"
        )
        total += len(configs)
        collisions += int((~truth).sum())
    assert total >= 100000
    assert 0.3 < collisions / total < 0.7  # near the boundary: both verdicts well represented


def test_edge_certificate_is_sound(robot, queries):
    lo, hi = robot.lower_limits, robot.upper_limits
    certified = checked = 0
    for index, q in enumerate(queries):
        scene = _core.Scene.from_points(q["points"], resolution_m=0.01, table_plane=q["table_plane"])
        exact = _core.CollisionChecker(robot, scene, early_out=False)
        fast = _core.CollisionChecker(robot, scene)
        rng = np.random.default_rng(7 + index)
        for _ in range(1500):
            x = rng.uniform(lo, hi)
            d = rng.normal(size=7)
            d *= rng.uniform(0.05, 2.6) / np.linalg.norm(d)
            tau = fast.free_extent(x, d, OPENING)
            assert (tau >= 0) == exact.is_valid(x, OPENING)
            if tau <= 0:
                continue
            certified += 1
            for t in np.concatenate([[-tau, tau], rng.uniform(-tau, tau, 4)]):
                y = x + t * d
                if np.all(y >= lo) and np.all(y <= hi):
                    checked += 1
                    assert exact.is_valid(y, OPENING), (q["name"], tau, t)
    assert certified > 500 and checked > 2000


def test_free_extent_rejects_bad_input(robot, queries):
    scene = _core.Scene.from_points(queries[0]["points"], table_plane=queries[0]["table_plane"])
    checker = _core.CollisionChecker(robot, scene)
    with pytest.raises(ValueError, match="direction"):
        checker.free_extent(np.asarray(mofeas.HOME), [np.nan] * 7, OPENING)
    with pytest.raises(mofeas.InvalidInputError, match="opening_m"):
        checker.free_extent(np.asarray(mofeas.HOME), np.ones(7), -1.0)


def test_planner_results_do_not_depend_on_the_levers(robot, queries):
    settings = []
    for leaf_test in (False, True):
        for certified in (False, True):
            s = mofeas.ScenePlanSettings()
            s.planner.max_iterations = 1500
            s.planner.certified_edges = certified
            s.checker.leaf_test = leaf_test
            settings.append(s)
    no_memo = mofeas.ScenePlanSettings()  # every validity query made (the memo of valid states off)
    no_memo.planner.max_iterations = 1500
    no_memo.planner.remember_valid_states = False
    settings.append(no_memo)
    for s in settings:
        s.opening_m = OPENING
    for q in queries:
        for s in settings:
            s.scene.table_plane = q["table_plane"]
        scene = _core.Scene.from_points(q["points"], resolution_m=0.01, table_plane=q["table_plane"])
        checker = _core.CollisionChecker(robot, scene, early_out=False)
        rng = np.random.default_rng(3)
        goals = [q["goal"]]
        while len(goals) < 3:  # plus two free goals, which RRT-Connect usually solves
            g = rng.uniform(robot.lower_limits, robot.upper_limits)
            if checker.is_valid(g, OPENING):
                goals.append(g)
        for goal in goals:
            outs = [mofeas.plan(robot, q["points"], mofeas.HOME, goal, 11, s) for s in settings]
            for out in outs[1:]:
                assert out.status == outs[0].status
                assert out.iterations == outs[0].iterations
                assert np.array_equal(out.path, outs[0].path)
            assert outs[0].validity_queries > 0 and outs[3].certificate_queries > 0
            # the memo answers only repeats: with it off those become queries, one for one
            assert outs[4].memo_hits == 0
            assert outs[2].validity_queries + outs[2].memo_hits == outs[4].validity_queries
            if outs[0].status == "budget_exhausted" and goal is q["goal"]:
                assert outs[2].memo_hits > 0  # a failure re-checks its goal tree's states


@pytest.fixture(scope="module")
def synthetic_scene(tmp_path_factory):
    """One cloud of a small synthetic Novel scene, with its grasps."""
    from mofeas import io
    from mofeas.data import synth

    root = tmp_path_factory.mktemp("levers")
    scene_id = synth.scene_ids_for("novel", 1, "small")[0]
    synth.write_scene("novel", scene_id, 4242, root, preset="small")
    shard = io.read_shard(sorted(root.rglob("*.h5"))[0])
    return next(iter(shard.scenes.values()))


@pytest.mark.parametrize("rule", ["jaw", "ball"])
def test_labels_do_not_depend_on_the_levers(rule, synthetic_scene):
    scene = synthetic_scene
    results = []
    for leaf_test, certified, memo in (
        (False, False, True),
        (True, False, True),
        (True, True, True),
        (True, False, False),
    ):
        settings = labelling.default_settings()
        settings.target_exclusion = rule
        settings.leaf_test = leaf_test
        planner = settings.planner
        planner.certified_edges = certified
        planner.remember_valid_states = memo
        planner.max_iterations = 2000
        settings.planner = planner
        results.append(
            labelling.label(
                scene.points,
                scene.object_ids,
                scene.grasps,
                scene.robot_base_pose,
                table_plane=scene.table_plane,
                settings=settings,
                seed=3,
            )
        )
    assert len(results[0].feasible) == len(scene.grasps) >= 20
    assert 0 < np.mean(results[0].feasible) < 1  # both verdicts present
    for other in results[1:]:
        for key in ("feasible", "failure_stage", "iterations", "cause_class", "cause_step", "trajectory"):
            assert np.array_equal(np.asarray(getattr(other, key)), np.asarray(getattr(results[0], key))), key


def test_mofeas_label_exact_test_and_certified_edges_flags_keep_the_labels(tmp_path):
    from mofeas import io
    from mofeas.data import synth

    scene_id = synth.scene_ids_for("novel", 1, "small")[0]
    synth.write_scene("novel", scene_id, 77, tmp_path / "shards", preset="small")
    shards = sorted((tmp_path / "shards").rglob("*.h5"))
    runs = {}
    for name, extra in (
        ("default", []),
        ("traversal", ["--exact-test", "traversal"]),
        ("certified", ["--certified-edges"]),
    ):
        assert (
            labelling.run_label_binary(shards, tmp_path / name, threads=2, extra_args=["--quiet", *extra])
            == 0
        )
        runs[name] = io.read_labels(io.label_file_path(shards[0], tmp_path / name))
    for name in ("traversal", "certified"):
        for key in ("feasible", "failure_stage", "iterations", "seed", "cause_class"):
            assert np.array_equal(runs[name].concatenated(key), runs["default"].concatenated(key)), (
                name,
                key,
            )
    bad = labelling.run_label_binary(shards, tmp_path / "bad", threads=1, extra_args=["--exact-test", "nope"])
    assert bad != 0


@pytest.mark.parametrize(
    "flag, value, field",
    [
        ("--path-check-resolution-rad", "5e-10", "path_check_resolution_rad"),
        ("--motion-check-resolution-rad", "1e-12", "motion_check_resolution_rad"),
        ("--range-rad", "1e-12", "range_rad"),
        ("--scene-resolution-m", "inf", "scene_resolution_m"),
        ("--scene-resolution-m", "100", "scene_resolution_m"),
        ("--epsilon-m", "1e9", "epsilon_m"),
        ("--ik-candidates", "1000000000", "ik_candidates"),
    ],
)
def test_mofeas_label_refuses_settings_outside_their_ranges_before_any_work(tmp_path, flag, value, field):
    import subprocess

    from mofeas.data import synth

    scene_id = synth.scene_ids_for("novel", 1, "small")[0]
    synth.write_scene("novel", scene_id, 77, tmp_path / "shards", preset="small")
    shards = sorted((tmp_path / "shards").rglob("*.h5"))
    result = subprocess.run(
        labelling.label_command(shards, tmp_path / "out", threads=1, extra_args=[flag, value]),
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == labelling.EXIT_USAGE, result.stderr
    assert flag in result.stderr and field in result.stderr and "must be" in result.stderr, result.stderr
    assert not list((tmp_path / "out").glob("*.labels.h5")) if (tmp_path / "out").exists() else True


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--seed", "-1"], "--seed -1"),
        (["--seed", str(2**64)], f"--seed {2**64}"),
        (["--seed", "1" * 30], "--seed " + "1" * 30),
        (["--threads", "100000"], "--threads 100000"),
        (["--threads", "0"], "--threads 0"),
    ],
)
def test_mofeas_label_refuses_seeds_and_thread_counts_it_would_wrap(tmp_path, args, needle):
    import subprocess

    result = subprocess.run(
        [str(labelling.label_binary()), str(tmp_path / "none.h5"), "--out", str(tmp_path / "o"), *args],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == labelling.EXIT_USAGE, result.stderr
    assert needle in result.stderr and "must be" in result.stderr


def test_one_mofeas_label_run_per_output_directory(tmp_path):
    import fcntl
    import subprocess

    from mofeas.data import synth

    scene_id = synth.scene_ids_for("novel", 1, "small")[0]
    synth.write_scene("novel", scene_id, 77, tmp_path / "shards", preset="small")
    shards = sorted((tmp_path / "shards").rglob("*.h5"))
    out = tmp_path / "out"
    out.mkdir()
    with open(out / ".mofeas-label.lock", "w") as held:  # another run holds the directory
        fcntl.flock(held, fcntl.LOCK_EX)
        busy = subprocess.run(
            labelling.label_command(shards, out, threads=1, extra_args=["--quiet"]),
            capture_output=True,
            text=True,
            check=False,
        )
        assert busy.returncode == labelling.EXIT_ERROR and "another run is writing to" in busy.stderr, (
            busy.stderr
        )
        assert "--wait" in busy.stderr
        # --wait: the run blocks on the lock (nothing written) until the holder lets go, then labels
        waiting = subprocess.Popen(
            labelling.label_command(shards, out, threads=1, extra_args=["--quiet", "--wait"]),
            stderr=subprocess.PIPE,
            text=True,
        )
        import time

        time.sleep(1.5)
        assert waiting.poll() is None and not list(out.glob("*.labels.h5"))
    _, waited = waiting.communicate(timeout=300)
    assert waiting.returncode == 0 and "waiting for it (--wait)" in waited, waited
    assert list(out.glob("*.labels.h5"))
    for f in out.glob("*.labels.h5"):
        f.unlink()
    done = subprocess.run(
        labelling.label_command(shards, out, threads=1, extra_args=["--quiet"]),
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr  # released: the next run proceeds
    assert list(out.glob("*.labels.h5"))


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--bogus"], "--bogus"),
        (["--max-iterations", "0"], "[1, 100000000]"),
        (["--probe-timeout", "1e-9"], "--probe-timeout"),
        (["--target-exclusion", "nope"], "--target-exclusion"),
    ],
)
def test_mofeas_label_command_line_errors_exit_2(tmp_path, args, needle):
    import subprocess

    result = subprocess.run(
        [str(labelling.label_binary()), str(tmp_path / "none.h5"), "--out", str(tmp_path / "o"), *args],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == labelling.EXIT_USAGE, (result.returncode, result.stderr)
    assert needle in result.stderr, result.stderr
    assert "309" not in result.stderr and "1797693" not in result.stderr  # no DBL_MAX in a range
