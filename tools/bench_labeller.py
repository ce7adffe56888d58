# SPDX-License-Identifier: Apache-2.0
"""Labeller benchmark: labels/s per core, time per grasp (feasible vs infeasible) and the time of a
10k-iteration RRT-Connect exhaustion, on synthetic tabletop scenes.

* ``mofeas-label --threads 1`` on one shard of tabletop scenes (objects as dense surface point sets,
  random grasps around them, table half-space), with the default settings;
* the same run with the collision module's default distance-field margin (0.15 m) as a baseline
  measured in the same process run: the labels are identical, only the speed differs;
* label agreement with tests/python/oracles/reference_labeller.py (frankik IK + pybullet collision + pybullet-planning's
  ``rrt_connect``, the paper's oracle, with the same 10,000-iteration budget) on the first
  ``--reference-queries`` grasps, and its time per query;
* mplib 0.2.1 (OMPL RRTConnect on FCL + OctoMap, budgeted by time only) on the path stage of those queries,
  in its own venv ``.venv-mplib`` (mplib pins numpy<2; created on first use with pip) through
  tools/mplib_worker.py, exchanging .npz files;
* 10,000-iteration exhaustions (defaults, and the finer 0.02 rad edge checks as a baseline): RRT-Connect among the first scene's points with a joint-space wall
  (``blocked_joint``) that makes the query unsolvable, so every query spends the whole budget with real
  collision checks.

* narrow passages (issue 13): 10k-iteration exhaustions on tools/narrow_passages.py's box-with-a-hole, cubby
  and shelf queries, CPU time per failure before (FCL's octree traversal) and after (the leaf test), interleaved in
  one run, with iterations/s, collision queries/s, exact tests/s, the time shares (collision, nearest-neighbour
  search, the rest) and tree sizes; feasible queries in the same scenes; mplib with mofeas's median as its budget;
* labelling cost with fixtures (experiments/probe_fixture_paths.py's shelf, cubby, bin) before and after.

Targets: issue 3: >= 100 labels/s per core, <= 50 ms median per 10k-iteration exhaustion (joint-space wall);
issue 13: <= 0.3 s CPU median per 10k-iteration narrow-passage failure. This is a measurement, not a test. Usage: ``python tools/bench_labeller.py [--scenes 8] [--grasps-per-object 6]``.
"""

from __future__ import annotations

import argparse
import pathlib
import subprocess
import sys
import tempfile
import time

import h5py
import mofeas
import numpy as np
from mofeas import _core, io, labelling
from mofeas.grasp import approach_rotation


def surface_box(center, size, step=0.005) -> np.ndarray:
    """Points on the surface of an axis-aligned box (a scanned object's visible and hidden faces)."""
    lo, hi = np.asarray(center) - np.asarray(size) / 2, np.asarray(center) + np.asarray(size) / 2
    axes = [np.arange(lo[i], hi[i] + 1e-9, step) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    face = np.zeros(len(grid), dtype=bool)
    for i in range(3):
        face |= np.isclose(grid[:, i], lo[i]) | np.isclose(grid[:, i], hi[i])
    return grid[face]


def grasp_rows(rng, center, size, count: int, object_id: int, checker) -> np.ndarray:
    """Random grasps on an object whose gripper alone is collision-free at the grasp (as GraspNet's
    annotations are): approach within 70 degrees of straight down, random roll, width and depth."""
    rows = []
    for _ in range(400):
        if len(rows) == count:
            break
        tilt, azimuth, roll = rng.uniform(0, np.radians(70)), rng.uniform(0, 2 * np.pi), rng.uniform(0, np.pi)
        x = np.array([np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth), -np.cos(tilt)])
        rotation = approach_rotation(x, roll)
        row = np.zeros(17, dtype=np.float32)
        row[:4] = [rng.uniform(0.1, 1.1), rng.uniform(0.03, 0.08), 0.02, rng.uniform(0.01, 0.03)]
        row[4:13] = rotation.reshape(-1)
        row[13:16] = np.asarray(center) - 0.5 * np.min(size) * x
        row[16] = object_id
        if not checker.gripper_in_collision(labelling.grasp_tcp_pose(row), float(row[1])):
            rows.append(row)
    return np.stack(rows) if rows else np.zeros((0, 17), dtype=np.float32)


def tabletop(rng, n_objects: int, grasps_per_object: int) -> dict:
    points, ids, grasps, boxes = [], [], [], []
    for obj in range(n_objects):
        size = rng.uniform([0.03, 0.03, 0.04], [0.07, 0.07, 0.15])
        center = np.array([rng.uniform(0.3, 0.7), rng.uniform(-0.35, 0.35), size[2] / 2])
        pts = surface_box(center, size)
        points.append(pts)
        ids.append(np.full(len(pts), obj, dtype=np.int32))
        boxes.append((center, size))
    robot = mofeas.load_panda()
    scene = mofeas.Scene.from_points(np.concatenate(points), table_plane=(0.0, 0.0, 1.0, 0.0))
    checker = mofeas.CollisionChecker(robot, scene)
    for obj, (center, size) in enumerate(boxes):
        grasps.append(grasp_rows(rng, center, size, grasps_per_object, obj, checker))
    xs, ys = np.meshgrid(np.arange(0.2, 0.85, 0.01), np.arange(-0.5, 0.5, 0.01), indexing="ij")
    table = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1)
    points.append(table)
    ids.append(np.full(len(table), -1, dtype=np.int32))
    return {
        "points": np.concatenate(points),
        "object_ids": np.concatenate(ids),
        "grasps": np.concatenate(grasps),
    }


def write_shard(path: pathlib.Path, scenes: list[dict]) -> None:
    with h5py.File(path, "w") as f:
        f.attrs.update(
            format="mofeas-shard",
            schema_version=1,
            split="bench",
            source="synthetic",
            generator="tools/bench_labeller.py",
        )
        for i, s in enumerate(scenes):
            g = f.create_group(f"scenes/{i:06d}")
            g.attrs.update(scene_id=i, camera="synthetic", frame=0)
            g["points"] = s["points"].astype(np.float32)
            g["object_ids"] = s["object_ids"]
            g["segmentation"] = (s["object_ids"] >= 0).astype(np.uint8)
            g["robot_base_pose"] = np.eye(4)
            g["table_plane"] = np.array([0.0, 0.0, 1.0, 0.0])
            g["grasps"] = s["grasps"]
            g["grasp_object_ids"] = s["grasps"][:, 16].astype(np.int32)


def run_labeller(shard: pathlib.Path, out: pathlib.Path, extra: list[str]) -> dict:
    command = labelling.label_command(
        [shard], out, threads=1, seed=0, max_iterations=10000, extra_args=["--quiet", *extra]
    )
    start = time.perf_counter()
    result = subprocess.run(command, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - start
    if result.returncode != 0:
        raise RuntimeError(result.stderr)
    labels = io.read_labels(io.label_file_path(shard, out))
    feasible = labels.concatenated("feasible").astype(bool)
    seconds = np.concatenate([labels.scenes[k].stage_seconds.sum(axis=1) for k in sorted(labels.scenes)])
    stages = labels.concatenated("failure_stage")
    return {
        "n": labels.num_labels,
        "wall_s": wall,
        "feasible": feasible,
        "seconds": seconds,
        "stages": stages,
        "iterations": labels.concatenated("iterations"),
    }


def describe(name: str, r: dict) -> None:
    n, f = r["n"], r["feasible"]
    print(
        f"{name}: {n} labels in {r['wall_s']:.2f} s wall (process start, shard read, writes included) "
        f"= {n / r['wall_s']:.1f} labels/s/core; {100 * f.mean():.1f}% feasible"
    )
    for label, mask in (("feasible", f), ("infeasible", ~f)):
        if mask.any():
            t = 1e3 * r["seconds"][mask]
            print(
                f"    {label:10s} median {np.median(t):6.1f} ms  p95 {np.percentile(t, 95):6.1f} ms  "
                f"mean {t.mean():6.1f} ms  (n={mask.sum()})"
            )
    counts = {io.FAILURE_STAGES[s]: int((r["stages"] == s).sum()) for s in np.unique(r["stages"])}
    print(f"    stages: {counts}")


#: the scripts this benchmark reuses that live outside tools/: the test oracle and an experiment's scenes
_ROOT = pathlib.Path(__file__).resolve().parents[1]
_ELSEWHERE = {
    "reference_labeller": _ROOT / "tests" / "python" / "oracles",
    "probe_fixture_paths": _ROOT / "experiments",
}


def _load_tool(name: str):
    import importlib.util

    folder = _ELSEWHERE.get(name, pathlib.Path(__file__).resolve().parent)
    spec = importlib.util.spec_from_file_location(name, folder / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def agreement(scenes: list[dict], ours: dict, queries: int, cap_s: float) -> list[dict]:
    """Verdict and stage agreement with the independent reference labeller (pybullet-planning's
    RRT-Connect, the same 10k-iteration budget; ``cap_s`` is a wall-clock safety cap per query)."""
    reference = _load_tool("reference_labeller")
    same_verdict = same_stage = 0
    pairs: dict[tuple[str, str], int] = {}
    done: list[dict] = []
    offset = 0
    for scene in scenes:
        ref = reference.ReferenceLabeller(scene["points"], scene["object_ids"])
        for g, grasp in enumerate(scene["grasps"]):
            if len(done) == queries:
                break
            start = time.perf_counter()
            theirs = ref.label(grasp, max_iterations=10000, seed=g, max_time_s=cap_s)
            theirs["seconds"] = time.perf_counter() - start
            theirs["ours"] = io.FAILURE_STAGES[int(ours["stages"][offset + g])]
            theirs["scene"], theirs["grasp"] = scene, grasp
            same_verdict += (theirs["stage"] == "none") == (theirs["ours"] == "none")
            same_stage += theirs["stage"] == theirs["ours"]
            if theirs["stage"] != theirs["ours"]:
                pairs[(theirs["ours"], theirs["stage"])] = pairs.get((theirs["ours"], theirs["stage"]), 0) + 1
            done.append(theirs)
        offset += len(scene["grasps"])
        if len(done) == queries:
            break
    n = len(done)
    seconds = np.array([d["seconds"] for d in done])
    capped = sum(d["stage"] == "path" and 0 < d["iterations"] < 10000 for d in done)
    print(
        f"reference (frankik IK + pybullet collision + pybullet-planning rrt_connect, 10k budget) on {n} grasps: "
        f"verdicts agree {100 * same_verdict / n:.1f}%, stages agree {100 * same_stage / n:.1f}%; reference median "
        f"{1e3 * np.median(seconds):.0f} ms, p95 {1e3 * np.percentile(seconds, 95):.0f} ms per grasp "
        f"({n / seconds.sum():.2f} labels/s); {capped} path queries stopped by the {cap_s:.0f} s safety cap"
    )
    feasible = np.array([d["stage"] == "none" for d in done])
    for label, mask in (("feasible", feasible), ("infeasible", ~feasible)):
        if mask.any():
            t = 1e3 * seconds[mask]
            print(
                f"    reference {label:10s} median {np.median(t):6.1f} ms  p95 {np.percentile(t, 95):6.1f} ms  "
                f"(n={mask.sum()})"
            )
    for (mine, theirs), count in sorted(pairs.items()):
        print(f"    mofeas {mine:18s} reference {theirs:18s} x{count}")
    return done


MPLIB_VENV = pathlib.Path(__file__).resolve().parents[1] / ".venv-mplib"


def mplib_python() -> pathlib.Path | None:
    """The mplib venv's python, created on first use (mplib 0.2.1 pins numpy<2); None if it cannot be made."""
    python = MPLIB_VENV / "bin" / "python"
    if not python.exists():
        try:
            subprocess.run(["python3", "-m", "venv", str(MPLIB_VENV)], check=True)
            subprocess.run(
                [str(MPLIB_VENV / "bin" / "pip"), "install", "-q", "mplib==0.2.1", "numpy<2"], check=True
            )
        except (subprocess.CalledProcessError, OSError) as error:
            print(f"mplib: no venv ({error}); skipped")
            return None
    return python


def mplib_agreement(done: list[dict], time_s: float, tmp: pathlib.Path) -> None:
    """mplib's RRTConnect (FCL + OctoMap + OMPL, time budget only) on the path stage of the reference's
    queries that reached it (start home, goal the reference's pre-grasp configuration, the same kept points
    plus the table points 5 mm below z = 0, 1 cm octree)."""
    python = mplib_python()
    if python is None:
        return
    rows = [d for d in done if d.get("q_pre") is not None]
    if not rows:
        print("mplib: no query reached the path stage")
        return
    clouds = []
    for d in rows:
        points, ids, grasp = d["scene"]["points"], d["scene"]["object_ids"], d["grasp"]
        objects = points[ids >= 0]
        kept = objects[
            np.linalg.norm(objects - grasp[13:16], axis=1) > labelling.default_settings().epsilon_m
        ]
        table = points[ids < 0] - np.array([0.0, 0.0, 0.005])
        clouds.append(np.concatenate([kept, table]))
    import shutil

    # mplib writes a processed URDF (``*_mplib.urdf``) beside the one it loads: give it a copy.
    assets = shutil.copytree(mofeas.asset_dir(), tmp / "panda_description")
    np.savez(
        tmp / "mplib_in.npz",
        urdf=str(assets / "urdf" / "panda.urdf"),
        srdf=str(assets / "srdf" / "panda.srdf"),
        home=np.asarray(mofeas.HOME),
        goals=np.stack([d["q_pre"] for d in rows]),
        widths=np.array([float(d["grasp"][1]) for d in rows]),
        points=np.concatenate(clouds),
        offsets=np.concatenate([[0], np.cumsum([len(c) for c in clouds])]),
        time_s=time_s,
        resolution_m=0.01,
        range_rad=0.2
        * float(
            np.linalg.norm(np.subtract(mofeas.load_panda().upper_limits, mofeas.load_panda().lower_limits))
        ),
    )
    result = subprocess.run(
        [
            str(python),
            str(pathlib.Path(__file__).with_name("mplib_worker.py")),
            str(tmp / "mplib_in.npz"),
            str(tmp / "mplib_out.npz"),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    if result.returncode != 0:
        print(f"mplib worker failed: {result.stderr.strip().splitlines()[-1:]}")
        return
    out = np.load(tmp / "mplib_out.npz")
    solved, seconds = out["solved"], out["seconds"]
    reference_solved = np.array([d["stage"] not in ("path",) for d in rows])
    ours_reached = np.array([d["ours"] not in ("ik", "pregrasp_ik") for d in rows])
    ours_solved = np.array([d["ours"] != "path" for d in rows])
    print(
        f"mplib 0.2.1 RRTConnect ({time_s:.1f} s time budget, no iteration cap) on the {len(rows)} path queries "
        f"of the reference: path verdict agrees with pybullet-planning on {100 * np.mean(solved == reference_solved):.1f}%, "
        f"with mofeas on {100 * np.mean((solved == ours_solved)[ours_reached]):.1f}% of the {ours_reached.sum()} "
        f"mofeas also planned; {100 * solved.mean():.1f}% solved; median {1e3 * np.median(seconds):.1f} ms, "
        f"p95 {1e3 * np.percentile(seconds, 95):.1f} ms per query (octree update excluded)"
    )
    for d, s, status in zip(rows, solved, out["status"]):
        if s != (d["stage"] != "path"):
            print(f"    mplib {status!s:16s} pybullet-planning {d['stage']:18s} mofeas {d['ours']}")


def exhaustion(scene: dict, queries: int, motion_resolution_rad: float | None = None) -> np.ndarray:
    """Times of 10k-iteration RRT-Connect failures among the scene's object points (table as a plane)."""
    settings = mofeas.ScenePlanSettings()
    if motion_resolution_rad is not None:
        settings.planner.motion_check_resolution_rad = motion_resolution_rad
    settings.opening_m = 0.04
    settings.scene.table_plane = (0.0, 0.0, 1.0, 0.002)
    settings.blocked_joint = mofeas.JointWall(0, 0.4, 0.6)
    robot = mofeas.load_panda()
    points = scene["points"][scene["object_ids"] >= 0]
    goal = np.array(mofeas.HOME)
    goal[0] += 1.0  # beyond the wall at q0 in (0.4, 0.6)
    times = []
    for seed in range(queries):
        out = mofeas.plan(robot, points, mofeas.HOME, goal, seed, settings)
        assert out.status == "budget_exhausted" and out.iterations == 10000, out.status
        times.append(out.time_s)
    return np.array(times)


NARROW_CONFIGS = (  # (name, leaf_test, certified_edges, remember_valid_states); the first is every ratio's baseline
    ("before: FCL's octree traversal", False, False, False),
    ("leaf test, no memo", True, False, False),
    ("after: leaf test + memo (default)", True, False, True),
    ("after + certified edges", True, True, True),
)
DEFAULT_CONFIG = 2  # the index of the defaults in NARROW_CONFIGS


def _plan(robot, q, seed, leaf_test, certified, memo=True, goal=None, profile=False):
    settings = mofeas.ScenePlanSettings()
    settings.planner.certified_edges = certified
    settings.planner.remember_valid_states = memo
    settings.planner.profile = profile
    settings.checker.leaf_test = leaf_test
    settings.opening_m = q["opening_m"]
    settings.scene.table_plane = q["table_plane"]
    return mofeas.plan(robot, q["points"], mofeas.HOME, q["goal"] if goal is None else goal, seed, settings)


def narrow_passages(per_family: int, seeds: int, mplib_time_s: float | None) -> None:
    """10k-iteration exhaustions on the narrow-passage queries of tools/narrow_passages.py (issue 13): CPU time
    per failure of each configuration, interleaved query by query in this run, with where the time goes and the
    trees' sizes; feasible queries in the same scenes; mplib on the same queries with mofeas's median as its
    time budget."""
    narrow = _load_tool("narrow_passages")
    robot = mofeas.load_panda()
    with tempfile.TemporaryDirectory() as tmp:  # the structured families' scenes, generated and labelled here
        structured = narrow.structured_queries(tmp, per_family, seeds)
    queries = narrow.queries(per_family) + structured
    print(
        "narrow-passage queries from the structured families (path-stage failures of experiments/run_families.py's "
        "scenes, target removed): " + ", ".join(f"{q['name']}: {q['source']}" for q in structured)
    )
    cpu = {name: {} for name, *_ in NARROW_CONFIGS}
    profiled = {}
    for q in queries:
        for seed in range(seeds):
            for name, leaf, certified, memo in NARROW_CONFIGS:
                out = _plan(robot, q, seed, leaf, certified, memo)
                if out.status != "budget_exhausted":
                    raise RuntimeError(f"{q['name']} seed {seed}: {out.status}, not an exhaustion")
                cpu[name].setdefault(q["family"], []).append(out.cpu_time_s)
        profiled[q["name"]] = _plan(robot, q, 0, True, False, profile=True)
    print(
        f"10k-iteration exhaustions on narrow passages: {len(queries)} queries (up to {per_family} per family, "
        f"tools/narrow_passages.py) x {seeds} seeds, one thread, CPU time of plan() (thread clock), "
        f"configurations interleaved per query"
    )
    base_name = NARROW_CONFIGS[0][0]
    for name, *_ in NARROW_CONFIGS:
        every = np.concatenate(list(cpu[name].values()))
        base = np.concatenate(list(cpu[base_name].values()))
        per_family = "  ".join(f"{f} {1e3 * np.median(v):.0f}" for f, v in cpu[name].items())
        print(
            f"    {name:32s} median {1e3 * np.median(every):6.0f} ms  p95 {1e3 * np.percentile(every, 95):6.0f} ms"
            f"  ({np.median(base) / np.median(every):.2f}x)   per family (median ms): {per_family}"
        )
    print("    where the time goes (defaults: leaf test + memo, seed 0, profiled run):")
    for name, out in profiled.items():
        t = out.time_s
        checks = out.validity_queries + out.certificate_queries
        print(
            f"      {name:11s} {out.iterations / t:8.0f} iterations/s  {checks / t:8.0f} collision queries/s  "
            f"{out.exact_tests / t:7.0f} exact tests/s  {out.memo_hits / out.iterations:4.2f} memo hits/iteration  collision {100 * out.collision_time_s / t:4.1f}%  "
            f"nearest-neighbour {100 * out.nn_time_s / t:4.1f}%  rest "
            f"{100 * (1 - (out.collision_time_s + out.nn_time_s) / t):4.1f}%  trees {out.start_tree} + "
            f"{out.goal_tree}"
        )
    # Feasible queries in the same scenes: random collision-free goals, each configuration on the same goals.
    feasible = {name: [] for name, *_ in NARROW_CONFIGS}
    for index, q in enumerate(queries):
        scene = _core.Scene.from_points(q["points"], table_plane=q["table_plane"])
        checker = _core.CollisionChecker(robot, scene)
        rng = np.random.default_rng(index)
        goals = []
        while len(goals) < 4:
            g = rng.uniform(robot.lower_limits, robot.upper_limits)
            if checker.is_valid(g, q["opening_m"]):
                goals.append(g)
        for g in goals:
            for name, leaf, certified, memo in NARROW_CONFIGS:
                out = _plan(robot, q, 5, leaf, certified, memo, goal=g)
                if out.success:
                    feasible[name].append(out.cpu_time_s)
    base = np.median(feasible[base_name])
    print(
        f"    feasible queries in the same scenes ({len(feasible[base_name])} solved of {4 * len(queries)} random "
        f"free goals): "
        + "  ".join(
            f"{name.split(':')[0]} {'(' + name.split(':')[1].strip() + ')' if ':' in name else ''}"
            f" median {1e3 * np.median(v):.1f} ms ({base / np.median(v):.2f}x)"
            for name, v in feasible.items()
        )
    )
    if mplib_time_s is None:
        mplib_time_s = float(np.median(np.concatenate(list(cpu[NARROW_CONFIGS[DEFAULT_CONFIG][0]].values()))))
    if mplib_time_s > 0:
        mplib_narrow(queries, mplib_time_s)


def mplib_narrow(queries: list[dict], time_s: float) -> None:
    """mplib 0.2.1's RRTConnect on the same narrow-passage queries (the same cloud plus the table as points
    15 mm below z = 0, 1 cm octree), with `time_s` as its time budget."""
    python = mplib_python()
    if python is None:
        return
    xs, ys = np.meshgrid(np.arange(-0.2, 1.0, 0.01), np.arange(-0.7, 0.7, 0.01), indexing="ij")
    # 15 mm down: mplib's 1 cm voxel of a point at -5 mm reaches z = 0 and touches link 0's base plate.
    table = np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, -0.015)], axis=1)
    clouds = [np.concatenate([q["points"], table]) for q in queries]
    import shutil

    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        assets = shutil.copytree(mofeas.asset_dir(), tmp / "panda_description")
        robot = mofeas.load_panda()
        np.savez(
            tmp / "in.npz",
            urdf=str(assets / "urdf" / "panda.urdf"),
            srdf=str(assets / "srdf" / "panda.srdf"),
            home=np.asarray(mofeas.HOME),
            goals=np.stack([q["goal"] for q in queries]),
            widths=np.array([q["opening_m"] for q in queries]),
            points=np.concatenate(clouds),
            offsets=np.concatenate([[0], np.cumsum([len(c) for c in clouds])]),
            time_s=time_s,
            resolution_m=0.01,
            range_rad=0.2 * float(np.linalg.norm(np.subtract(robot.upper_limits, robot.lower_limits))),
        )
        result = subprocess.run(
            [
                str(python),
                str(pathlib.Path(__file__).with_name("mplib_worker.py")),
                str(tmp / "in.npz"),
                str(tmp / "out.npz"),
            ],
            capture_output=True,
            text=True,
            check=False,
        )
        if result.returncode != 0:
            print(f"    mplib worker failed: {result.stderr.strip().splitlines()[-1:]}")
            return
        out = np.load(tmp / "out.npz")
    planned = np.array([str(s) != "invalid goal" and str(s) != "invalid start" for s in out["status"]])
    print(
        f"    mplib 0.2.1 RRTConnect, time budget {1e3 * time_s:.0f} ms (mofeas's median): "
        f"{int(out['solved'].sum())} of {len(queries)} solved; "
        + ", ".join(
            f"{q['name']} {out['status'][i]} {1e3 * out['seconds'][i]:.0f} ms" for i, q in enumerate(queries)
        )
    )
    if planned.any():
        print(
            f"      median {1e3 * np.median(out['seconds'][planned]):.0f} ms over the {planned.sum()} queries it planned "
            f"(the others: mplib finds the goal in collision under its own model of the robot and cloud)"
        )


def fixture_labelling(seeds: int) -> None:
    """Labelling cost with fixtures (experiments/probe_fixture_paths.py's shelf, cubby and bin; the structured families
    of issue 14 do not exist yet), before and after, in labels/s/core and hours per 1M labels on 2 cores."""
    probe = _load_tool("probe_fixture_paths")
    kinds = {"shelf": {}, "cubby": {"floor": 0.12, "height": 0.4}, "bin": {"height": 0.2}}
    print(
        f"labelling with fixtures (experiments/probe_fixture_paths.py, {seeds} scenes per kind, one thread):"
    )
    for kind, extra in kinds.items():
        c = dict(probe.DEFAULTS, kind=kind, **extra)
        rates = {}
        for name, leaf, _certified, memo in (NARROW_CONFIGS[0], NARROW_CONFIGS[DEFAULT_CONFIG]):
            settings = labelling.default_settings()
            settings.leaf_test = leaf
            planner = settings.planner
            planner.remember_valid_states = memo
            settings.planner = planner
            start = time.process_time()
            stages, seconds, iterations, _ = probe.label_config(c, range(seeds), settings)
            spent = time.process_time() - start
            path = stages == io.FAILURE_STAGES.index("path")
            rates[name] = len(stages) / spent
            print(
                f"    {kind:6s} {name:32s} {len(stages)} labels, {rates[name]:6.1f} labels/s/core, "
                f"{1e6 / (2 * rates[name]) / 3600:6.1f} h per 1M labels on 2 cores; path failures "
                f"{100 * path.mean():.1f}% of labels, {100 * seconds[path].sum() / max(seconds.sum(), 1e-12):.0f}% "
                f"of the planner's time"
            )
        print(
            f"    {kind:6s} after / before labels/s: {rates[NARROW_CONFIGS[DEFAULT_CONFIG][0]] / rates[NARROW_CONFIGS[0][0]]:.2f}"
        )


def synth_throughput(preset: str, scenes: int) -> None:
    """Labels/s/core of both target-exclusion rules on `scenes` synthetic Novel scenes of a preset, one run."""
    from mofeas.data import synth

    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        for scene_id in synth.scene_ids_for("novel", scenes, preset):
            synth.write_scene("novel", scene_id, 9191, tmp / "shards", preset=preset)
        shards = sorted((tmp / "shards").rglob("*.h5"))
        rates = {}
        for rule in ("ball", "jaw"):
            command = labelling.label_command(
                shards, tmp / rule, threads=1, extra_args=["--quiet", "--target-exclusion", rule]
            )
            start = time.perf_counter()
            subprocess.run(command, capture_output=True, check=True)
            wall = time.perf_counter() - start
            files = [io.read_labels(io.label_file_path(s, tmp / rule)) for s in shards]
            n = sum(f.num_labels for f in files)
            feasible = np.concatenate([f.concatenated("feasible") for f in files]).mean()
            rates[rule] = n / wall
            print(
                f"synthetic {preset} preset, {scenes} Novel scenes, {rule} rule: {n} labels in {wall:.2f} s "
                f"= {rates[rule]:.1f} labels/s/core, {100 * feasible:.1f}% feasible"
            )
        print(f"    jaw / ball labels/s ({preset}): {rates['jaw'] / rates['ball']:.2f}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=8)
    parser.add_argument("--objects", type=int, default=5)
    parser.add_argument("--grasps-per-object", type=int, default=8)
    parser.add_argument("--exhaustions", type=int, default=10)
    parser.add_argument("--reference-queries", type=int, default=300)
    parser.add_argument(
        "--reference-cap-s",
        type=float,
        default=60.0,
        help="wall-clock safety cap per pybullet-planning query (its 10k budget can take minutes)",
    )
    parser.add_argument("--mplib-time-s", type=float, default=1.0, help="mplib's time budget; 0 skips mplib")
    parser.add_argument(
        "--synth-presets",
        type=lambda v: [p for p in v.split(",") if p],
        default=["small", "full"],
        help="synthetic presets whose Novel scenes are labelled with both rules ('' skips)",
    )
    parser.add_argument("--synth-scenes", type=int, default=2)
    parser.add_argument(
        "--narrow-per-family", type=int, default=2, help="narrow-passage queries per family (0 skips)"
    )
    parser.add_argument("--narrow-seeds", type=int, default=3, help="planner seeds per narrow-passage query")
    parser.add_argument(
        "--fixture-seeds", type=int, default=2, help="fixture scenes per kind to label (0 skips)"
    )
    parser.add_argument(
        "--only-narrow", action="store_true", help="run only the narrow-passage and fixture parts"
    )
    args = parser.parse_args(argv)
    if args.narrow_per_family > 0:
        narrow_passages(args.narrow_per_family, args.narrow_seeds, None if args.mplib_time_s > 0 else 0.0)
    if args.fixture_seeds > 0:
        fixture_labelling(args.fixture_seeds)
    if args.only_narrow:
        return 0
    rng = np.random.default_rng(0)
    scenes = [tabletop(rng, args.objects, args.grasps_per_object) for _ in range(args.scenes)]
    print(f"mofeas-label: {labelling.label_binary()}")
    print(
        f"{args.scenes} tabletop scenes, {sum(len(s['grasps']) for s in scenes)} grasps, "
        f"{np.mean([len(s['points']) for s in scenes]):.0f} points per scene (table points replaced by the plane)"
    )
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        shard = tmp / "bench.h5"
        write_shard(shard, scenes)
        jaw = run_labeller(shard, tmp / "ours", [])
        ours = run_labeller(shard, tmp / "ball", ["--target-exclusion", "ball"])
        base = run_labeller(
            shard, tmp / "baseline", ["--target-exclusion", "ball", "--scene-distance-field-margin-m", "0.15"]
        )
    describe("mofeas-label (defaults: jaw rule)", jaw)
    describe("mofeas-label --target-exclusion ball (the paper rule; the reference's rule)", ours)
    print(f"    jaw / ball labels/s: {(jaw['n'] / jaw['wall_s']) / (ours['n'] / ours['wall_s']):.2f}")
    describe("baseline: ball rule, distance-field margin 0.15 m", base)
    same = all(np.array_equal(ours[k], base[k]) for k in ("feasible", "stages", "iterations"))
    print(f"    labels identical to the ball rule's: {same}")
    for preset in args.synth_presets:
        synth_throughput(preset, args.synth_scenes)
    if args.reference_queries > 0:
        done = agreement(scenes, ours, args.reference_queries, args.reference_cap_s)
        if args.mplib_time_s > 0:
            with tempfile.TemporaryDirectory() as tmp:
                mplib_agreement(done, args.mplib_time_s, pathlib.Path(tmp))
    for name, resolution in (
        ("defaults (edges every 0.05 rad)", None),
        ("baseline: edges every 0.02 rad", 0.02),
    ):
        times = 1e3 * exhaustion(scenes[0], args.exhaustions, resolution)
        print(
            f"10k-iteration exhaustion, {name} ({args.exhaustions} queries, all iterations used): "
            f"median {np.median(times):.1f} ms, p95 {np.percentile(times, 95):.1f} ms"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
