# SPDX-License-Identifier: Apache-2.0
"""Tiny schema-v1 shards and label files for tests and tools/bench_models.py (no planner involved).

Scenes are a table patch with a few box-shaped objects; each object gets random grasps around its centre.
The toy label is a geometric rule, so models have something learnable: a grasp is "feasible" when its
approach points downwards (approach z < -0.2) and its object is within 0.75 m of the robot base.
"""

from __future__ import annotations

import pathlib

import numpy as np


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


# A 3 cm cube in easy reach (table frame, beside the random objects' area) for toy scenes that must hold
# feasible grasps: top-down, fingers wider than the cube, tips 1 cm above the table.
REACHABLE_CUBE_CENTRE = (0.0, 0.28, 0.015)
REACHABLE_CUBE_HALF = 0.015


def reachable_cube(grasps: int, object_id: int) -> tuple[np.ndarray, np.ndarray]:
    """Surface points of the reachable cube ``[P, 3]`` and ``grasps`` top-down grasps on it ``[G, 17]``
    (rolls spread over 90 degrees; the labeller finds them feasible from a base 45 cm behind the table
    centre: tests/python/test_cascade*.py assert it)."""
    h = REACHABLE_CUBE_HALF
    s = np.linspace(-h, h, 5)
    u, v = (a.ravel() for a in np.meshgrid(s, s, indexing="ij"))
    faces = []
    for axis in range(3):
        for side in (-h, h):
            f = np.zeros((u.size, 3))
            f[:, axis] = side
            f[:, (axis + 1) % 3] = u
            f[:, (axis + 2) % 3] = v
            faces.append(f)
    points = np.unique(np.round(np.concatenate(faces), 9), axis=0) + np.asarray(REACHABLE_CUBE_CENTRE)
    rows = np.zeros((grasps, 17), np.float32)
    for i in range(grasps):
        roll = 0.5 * np.pi * i / max(1, grasps)
        x = np.array([0.0, 0.0, -1.0])
        y = np.array([np.cos(roll), np.sin(roll), 0.0])
        rows[i, :4] = [1.0, 0.06, 0.02, 0.01]
        rows[i, 4:13] = np.stack([x, y, np.cross(x, y)], axis=1).reshape(-1)
        rows[i, 13:16] = np.asarray(REACHABLE_CUBE_CENTRE) + [0.0, 0.0, h]
        rows[i, 16] = object_id
    return points.astype(np.float32), rows


def toy_scene(
    rng: np.random.Generator,
    table_points: int,
    object_points: int,
    objects: int,
    grasps_per_object: int,
    reachable_grasps: int = 0,
):
    base = np.eye(4)
    base[:3, 3] = [-0.45, 0.0, 0.0]  # T_table_base: robot base 45 cm behind the table centre
    table = np.c_[rng.uniform(-0.3, 0.3, (table_points, 2)), np.zeros(table_points)]
    pts = [table]
    ids = [np.full(table_points, -1)]
    grasps = []
    gids = []
    obj_ids = rng.choice(88, size=objects, replace=False)
    for oid in obj_ids:
        c = np.r_[rng.uniform(-0.2, 0.2, 2), 0.0]
        half = rng.uniform(0.015, 0.04, 3)
        c[2] = half[2]
        pts.append(c + rng.uniform(-1, 1, (object_points, 3)) * half)
        ids.append(np.full(object_points, oid))
        for _ in range(grasps_per_object):
            r = random_rotation(rng)
            g = np.zeros(17)
            g[0] = rng.uniform(0.1, 1.1)
            g[1] = rng.uniform(0.02, 0.08)
            g[2] = 0.02
            g[3] = rng.uniform(0.01, 0.04)
            g[4:13] = r.reshape(-1)
            g[13:16] = c + rng.uniform(-1, 1, 3) * half
            g[16] = oid
            grasps.append(g)
            gids.append(oid)
    if reachable_grasps:  # deterministic: draws nothing from rng, so the rest of the scene is unchanged
        cube_id = min(set(range(88)) - {int(o) for o in obj_ids})  # a GraspNet object id not in the scene
        cube, cube_grasps = reachable_cube(reachable_grasps, cube_id)
        pts.append(cube)
        ids.append(np.full(len(cube), cube_id))
        grasps.extend(cube_grasps)
        gids.extend([cube_id] * reachable_grasps)
    points = np.concatenate(pts).astype(np.float32)
    object_ids = np.concatenate(ids).astype(np.int32)
    grasps = np.asarray(grasps, np.float32).reshape(-1, 17)
    return points, object_ids, base, grasps, np.asarray(gids, np.int32)


def toy_label(grasps: np.ndarray, base: np.ndarray) -> np.ndarray:
    approach_z = grasps[:, 4 + 6]  # R20: z component of the approach (first column)
    dist = np.linalg.norm(grasps[:, 13:15] - base[:2, 3], axis=1)
    return ((approach_z < -0.2) & (dist < 0.75)).astype(np.uint8)


def write_toy_shard(
    path: str | pathlib.Path,
    scenes: int = 4,
    seed: int = 0,
    split: str = "train",
    table_points: int = 300,
    object_points: int = 120,
    objects: int = 2,
    grasps_per_object: int = 8,
    reachable_grasps: int = 0,
) -> pathlib.Path:
    """Write ``path`` (a shard) and ``<stem>.labels.h5`` next to it; returns the shard path."""
    from mofeas import io

    rng = np.random.default_rng(seed)
    shard_scenes, labels = [], {}
    for i in range(scenes):
        points, ids, base, grasps, gids = toy_scene(
            rng, table_points, object_points, objects, grasps_per_object, reachable_grasps
        )
        shard_scenes.append(
            io.ShardScene(
                i,
                "toy",
                0,
                points,
                ids,
                (ids >= 0).astype(np.uint8),
                base,
                [0.0, 0.0, 1.0, 0.0],
                grasps,
                gids,
            )
        )
        feasible = toy_label(grasps, base)
        labels[io.scene_key(i)] = io.SceneLabels(
            feasible, np.where(feasible == 1, 0, 3), np.zeros(len(feasible)), np.arange(len(feasible))
        )
    path = io.write_shard(path, shard_scenes, split, "synthetic", f"toys.data (tests/python) seed={seed}")
    io.write_labels(io.label_file_path(path), path, labels, seed=seed, max_iterations=0)
    return path
