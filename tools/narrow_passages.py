# SPDX-License-Identifier: Apache-2.0
"""Narrow-passage planning queries for tools/bench_labeller.py (issue 13): start at home, a goal that is
collision-free but reachable only through a gap the arm cannot find (or cannot pass) within the
10,000-iteration budget, so RRT-Connect spends its whole budget with both trees growing freely.

Families (robot base frame, table top at z = 0, every solid sampled on its surface every 5 mm and the table as
a half-space, as in the labeller):

* ``box_hole``: the hand inside a closed box whose lid has a round hole (20 cm: the Panda's link 7 with its flange is 18 cm across, so a 9 cm one fits no goal), link 7 through the hole, among
  three other boxes on the table;
* ``cubby``: the hand deep inside a cubby whose door is partly closed, behind the door's edge;
* ``shelf``: the hand, pointing forward, inside the lower level of a shelf with a front lip, between two objects.

``queries()`` returns dicts with ``name``, ``points`` (N, 3), ``goal`` (7,), ``opening_m`` and the table plane.
Every goal is found by IK and checked collision-free here; the caller checks that the budget runs out.
"""

from __future__ import annotations

import mofeas
import numpy as np
from mofeas import _core

TABLE_PLANE = np.array([0.0, 0.0, 1.0, 0.002])
STEP_M = 0.005


def box_surface(lo, hi, step=STEP_M) -> np.ndarray:
    """Points on the six faces of the axis-aligned box [lo, hi]."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    axes = [np.linspace(lo[i], hi[i], max(2, int(round((hi[i] - lo[i]) / step)) + 1)) for i in range(3)]
    faces = []
    for i in range(3):
        j, k = [a for a in range(3) if a != i]
        u, v = np.meshgrid(axes[j], axes[k], indexing="ij")
        for value in (lo[i], hi[i]):
            face = np.zeros((u.size, 3))
            face[:, i], face[:, j], face[:, k] = value, u.ravel(), v.ravel()
            faces.append(face)
    return np.unique(np.round(np.concatenate(faces), 6), axis=0)


def plate(lo, hi, step=STEP_M) -> np.ndarray:
    """A board: the surface of a thin box."""
    return box_surface(lo, hi, step)


def clutter(rng, count: int, keep_out: list[tuple[np.ndarray, np.ndarray]]) -> list[np.ndarray]:
    """`count` small boxes on the table, away from the keep-out boxes and the robot's base."""
    out = []
    while len(out) < count:
        size = rng.uniform([0.04, 0.04, 0.05], [0.08, 0.08, 0.16])
        centre = np.array([rng.uniform(0.3, 0.75), rng.uniform(-0.45, 0.45), size[2] / 2])
        lo, hi = centre - size / 2, centre + size / 2
        if any((lo < k_hi + 0.03).all() and (hi > k_lo - 0.03).all() for k_lo, k_hi in keep_out):
            continue
        keep_out.append((lo, hi))
        out.append(box_surface(lo, hi))
    return out


def rotation(approach, closing) -> np.ndarray:
    """TCP rotation with z along `approach` and y along `closing` (made orthogonal)."""
    z = np.asarray(approach, float) / np.linalg.norm(approach)
    y = np.asarray(closing, float) - np.dot(closing, z) * z
    y /= np.linalg.norm(y)
    return np.stack([np.cross(y, z), y, z], axis=1)


def solve_goal(robot, checker, position, rot, opening_m, seeds=64):
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = rot, position
    for seed in range(seeds):
        result = robot.ik(pose, seed=seed)
        if result.success and checker.is_valid(result.q, opening_m):
            return np.asarray(result.q)
    return None


def box_hole(rng):
    centre, half, height, hole_r = (
        np.array([0.55, 0.0]),
        0.17,
        0.30,
        0.10,
    )  # a 20 cm hole: link 7 is 18 cm across
    lo, hi = np.array([*(centre - half), 0.0]), np.array([*(centre + half), height])
    walls = box_surface(lo, hi)
    radial = np.linalg.norm(walls[:, :2] - centre, axis=1)
    walls = walls[~((walls[:, 2] > height - 1e-6) & (radial < hole_r))]
    parts = [walls] + clutter(rng, 3, [(lo, hi)])
    return parts, np.array([*centre, 0.17]), rotation([0, 0, -1], [0, 1, 0])


def cubby(rng):
    """A cubby open at the front but for a door closed over 20 of its 40 cm; the hand deep inside, 3 cm
    behind the door's edge."""
    x0, depth, half_w, z0, z1, opening = 0.40, 0.30, 0.20, 0.12, 0.40, 0.20
    boards = [
        plate([x0, -half_w, z0 - 0.02], [x0 + depth, half_w, z0]),  # floor
        plate([x0, -half_w, z1], [x0 + depth, half_w, z1 + 0.02]),  # top
        plate([x0 + depth, -half_w, z0], [x0 + depth + 0.02, half_w, z1]),  # back
        plate([x0, -half_w - 0.02, z0], [x0 + depth, -half_w, z1]),  # sides
        plate([x0, half_w, z0], [x0 + depth, half_w + 0.02, z1]),
        plate([x0 - 0.02, -half_w, z0], [x0, half_w - opening, z1]),
    ]  # the door
    keep = [
        (np.array([x0 - 0.05, -half_w - 0.05, 0.0]), np.array([x0 + depth + 0.05, half_w + 0.05, z1 + 0.05]))
    ]
    parts = boards + clutter(rng, 2, keep)
    return (
        parts,
        np.array([x0 + depth - 0.14, half_w - opening / 2 - 0.03, (z0 + z1) / 2]),
        rotation([1, 0, 0], [0, 1, 0]),
    )


def shelf(rng):
    """A shelf on a 15 cm plinth with 17 cm levels, back and side walls and a 6 cm lip along the front of each
    level; on the lower level two objects leave a 27 cm gap, and the hand, pointing forward, sits in it."""
    x0, depth, half_w, gap, lip, posts, yc = 0.45, 0.34, 0.30, 0.17, 0.06, 0.27, 0.05
    levels = [0.15, 0.15 + gap + 0.02, 0.15 + 2 * (gap + 0.02)]
    boards = [plate([x0, -half_w, z - 0.02], [x0 + depth, half_w, z]) for z in levels]
    boards += [
        plate([x0 + depth, -half_w, 0.0], [x0 + depth + 0.02, half_w, levels[-1]]),
        plate([x0, -half_w - 0.02, 0.0], [x0 + depth, -half_w, levels[-1]]),
        plate([x0, half_w, 0.0], [x0 + depth, half_w + 0.02, levels[-1]]),
    ]
    boards += [plate([x0, -half_w, z], [x0 + 0.02, half_w, z + lip]) for z in levels[:-1]]
    boards += [
        box_surface([x0 + 0.03, yc + posts / 2, 0.15], [x0 + 0.09, yc + posts / 2 + 0.06, 0.15 + gap - 0.01]),
        box_surface([x0 + 0.03, yc - posts / 2 - 0.06, 0.15], [x0 + 0.09, yc - posts / 2, 0.15 + gap - 0.01]),
    ]
    keep = [(np.array([x0 - 0.05, -half_w - 0.05, 0.0]), np.array([x0 + depth + 0.05, half_w + 0.05, 0.65]))]
    parts = boards + clutter(rng, 2, keep)
    return parts, np.array([x0 + 0.15, yc, 0.15 + lip / 2 + gap / 2]), rotation([1, 0, 0], [0, 1, 0])


FAMILIES = {"box_hole": box_hole, "cubby": cubby, "shelf": shelf}


def queries(per_family: int = 2, seed: int = 0, families=None) -> list[dict]:
    """Narrow-passage queries with collision-free goals (IK over seeds). Deterministic in `seed`."""
    robot = mofeas.load_panda()
    out = []
    for name in families or FAMILIES:
        rng = np.random.default_rng([seed, list(FAMILIES).index(name)])
        made, tries = 0, 0
        while made < per_family and tries < 20 * per_family:
            tries += 1
            parts, position, rot = FAMILIES[name](rng)
            points = np.concatenate(parts)
            scene = _core.Scene.from_points(points, table_plane=TABLE_PLANE)
            checker = _core.CollisionChecker(robot, scene)
            opening = 0.04
            goal = solve_goal(robot, checker, position, rot, opening)
            if goal is None or not checker.is_valid(np.asarray(mofeas.HOME), opening):
                continue
            out.append(
                {
                    "name": f"{name}_{made}",
                    "family": name,
                    "points": points,
                    "goal": goal,
                    "opening_m": opening,
                    "table_plane": TABLE_PLANE,
                }
            )
            made += 1
    return out


#: Scenes of experiments/run_families.py's documented run (seed 0, preset small; docs/benchmark.md) whose labels have
#: path-stage failures: (family, split, scene id). A trapped pre-grasp in a shelf level and in a cabinet's cubby.
STRUCTURED_SCENES = (
    ("shelf", "train", 0),
    ("shelf", "seen", 100),
    ("shelf", "seen", 101),
    ("shelf", "seen", 102),
    ("shelf", "train", 1),
    ("cabinet", "novel", 164),
    ("cabinet", "novel", 179),
    ("cabinet", "novel", 161),
    ("cabinet", "novel", 178),
)


def structured_queries(work_dir, per_family: int = 2, seeds: int = 3) -> list[dict]:
    """Queries taken from the structured families (``mofeas synth --env``): each listed scene is generated as
    the documented run made it, its clouds are labelled with the defaults (``mofeas.label``), and each
    path-stage failure becomes a query: start at home, the labelled pre-grasp configuration (``cause_q``) as the
    goal, the cloud without the grasp's target (every other object and the fixtures as 1 cm voxels, the table as
    the labeller's half-space) in the robot base frame. Removing the target only frees space, so the goal stays
    valid; a query is kept only if it still spends the whole budget with each of ``seeds`` planner seeds.
    One query per scene (its clouds see the same scene), ``per_family`` per family at most, in the listed order."""
    import pathlib

    from mofeas import io
    from mofeas.data import synth

    work_dir = pathlib.Path(work_dir)
    robot = mofeas.load_panda()
    clearance = _core.LabelSettings().table_clearance_m
    out, made = [], {}
    for family, split, scene_id in STRUCTURED_SCENES:
        if made.get(family, 0) >= per_family:
            continue
        root = work_dir / family
        synth.generate_split(
            split, [scene_id], 0, root, "small", workers=1, overrides={"env": family}, progress=False
        )
        shard = root / split / f"scene_{scene_id:04d}.h5"
        found = False
        for key in io.shard_keys(shard):
            if found:
                break
            s = io.read_scene(shard, key)
            labels = mofeas.label(
                s.points,
                s.object_ids,
                s.grasps,
                s.robot_base_pose,
                table_plane=s.table_plane,
                seed=0,
                shard_name=shard.name,
                scene_key=key,
            )
            R, t = s.robot_base_pose[:3, :3], s.robot_base_pose[:3, 3]
            n, d = np.asarray(s.table_plane[:3], float), float(s.table_plane[3])
            n_base = R.T @ n
            plane = np.array([*(n_base / np.linalg.norm(n)), (n @ t + d) / np.linalg.norm(n) + clearance])
            for i in np.flatnonzero(labels.failure_stage == io.FAILURE_STAGES.index("path")):
                if found:
                    break
                target = round(float(s.grasps[i, 16]))
                keep = (s.object_ids != target) & (s.object_ids != -1)
                points = (np.asarray(s.points[keep], float) - t) @ R
                q = {
                    "name": f"{family}_scene{scene_id}",
                    "family": f"{family} (synth)",
                    "points": points,
                    "goal": np.asarray(labels.cause_q[i], float),
                    "opening_m": float(s.grasps[i, 1]),
                    "table_plane": plane,
                    "source": f"{family} {split} scene {scene_id} cloud {key} grasp {i}",
                }
                scene = _core.Scene.from_points(points, table_plane=plane)
                checker = _core.CollisionChecker(robot, scene)
                if not (
                    checker.is_valid(q["goal"], q["opening_m"])
                    and checker.is_valid(np.asarray(mofeas.HOME), q["opening_m"])
                ):
                    continue
                settings = mofeas.ScenePlanSettings()
                settings.opening_m = q["opening_m"]
                settings.scene.table_plane = plane
                if all(
                    mofeas.plan(robot, points, mofeas.HOME, q["goal"], seed, settings).status
                    == "budget_exhausted"
                    for seed in range(seeds)
                ):
                    out.append(q)
                    made[family] = made.get(family, 0) + 1
                    found = True
    return out
