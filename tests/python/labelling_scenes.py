# SPDX-License-Identifier: Apache-2.0
"""Hand-built labelling scenes and an h5py shard writer (docs/shard-format.md, schema v1), for tests."""

from __future__ import annotations

import pathlib

import h5py
import numpy as np
from mofeas.grasp import approach_rotation


def top_grasp(t, width: float = 0.04, depth: float = 0.02, object_id: int = 3) -> np.ndarray:
    """A 17-float top-down grasp at t: approach -z (grasp x), fingers closing along y."""
    x = np.array([0.0, 0.0, -1.0])
    y = np.array([0.0, 1.0, 0.0])
    rotation = np.stack([x, y, np.cross(x, y)], axis=1)
    row = np.zeros(17, dtype=np.float32)
    row[:4] = [1.0, width, 0.02, depth]
    row[4:13] = rotation.reshape(-1)
    row[13:16] = t
    row[16] = object_id
    return row


def box_shell(lo, hi, step: float) -> np.ndarray:
    """Points on the faces of an axis-aligned box."""
    axes = [np.arange(lo[i], hi[i] + 1e-9, step) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    on_face = np.zeros(len(grid), dtype=bool)
    for i in range(3):
        on_face |= np.isclose(grid[:, i], lo[i]) | np.isclose(grid[:, i], hi[i])
    return grid[on_face]


def plate(x_range, y_range, z: float, step: float = 0.01) -> np.ndarray:
    xs = np.arange(x_range[0], x_range[1] + 1e-9, step)
    ys = np.arange(y_range[0], y_range[1] + 1e-9, step)
    xx, yy = np.meshgrid(xs, ys, indexing="ij")
    return np.stack([xx.ravel(), yy.ravel(), np.full(xx.size, z)], axis=1)


def blob(center, radius: float, step: float = 0.01) -> np.ndarray:
    """A solid ball of points (an 'object')."""
    r = np.arange(-radius, radius + 1e-9, step)
    grid = np.stack(np.meshgrid(r, r, r, indexing="ij"), axis=-1).reshape(-1, 3)
    return np.asarray(center) + grid[np.linalg.norm(grid, axis=1) <= radius]


def write_shard(path, scenes: list[dict], split: str = "train") -> pathlib.Path:
    """Writes scenes ({points, object_ids, grasps, base_pose, table_plane}) as a schema-v1 shard."""
    path = pathlib.Path(path)
    with h5py.File(path, "w", track_order=False) as f:
        f.attrs["format"] = "mofeas-shard"
        f.attrs["schema_version"] = 1
        f.attrs["split"] = split
        f.attrs["source"] = "synthetic"
        f.attrs["generator"] = "tests/python/labelling_scenes.py"
        for index, scene in enumerate(scenes):
            g = f.create_group(f"scenes/{index:06d}")
            g.attrs["scene_id"] = index
            g.attrs["camera"] = "synthetic"
            g.attrs["frame"] = 0
            points = np.asarray(scene.get("points", np.zeros((0, 3))), dtype=np.float32).reshape(-1, 3)
            ids = np.asarray(scene.get("object_ids", np.full(len(points), 3)), dtype=np.int32)
            grasps = np.asarray(scene["grasps"], dtype=np.float32).reshape(-1, 17)
            g.create_dataset("points", data=points)
            g.create_dataset("object_ids", data=ids)
            g.create_dataset("segmentation", data=(ids >= 0).astype(np.uint8))
            g.create_dataset(
                "robot_base_pose", data=np.asarray(scene.get("base_pose", np.eye(4)), dtype=np.float64)
            )
            g.create_dataset(
                "table_plane",
                data=np.asarray(scene.get("table_plane", (0.0, 0.0, 1.0, 0.0)), dtype=np.float64),
            )
            g.create_dataset("grasps", data=grasps)
            g.create_dataset("grasp_object_ids", data=np.round(grasps[:, 16]).astype(np.int32))
    return path


def tabletop_scene(rng: np.random.Generator, n_objects: int = 3, grasps_per_object: int = 4) -> dict:
    """A random tabletop: blobs on the table in front of the robot, random grasps around them."""
    points, ids, grasps = [], [], []
    for obj in range(n_objects):
        center = np.array([rng.uniform(0.35, 0.65), rng.uniform(-0.3, 0.3), rng.uniform(0.03, 0.06)])
        pts = blob(center, 0.03, 0.015)
        points.append(pts)
        ids.append(np.full(len(pts), obj))
        for _ in range(grasps_per_object):
            # Random approach within 60 degrees of straight down, random roll.
            tilt, azimuth, roll = rng.uniform(0, np.pi / 3), rng.uniform(0, 2 * np.pi), rng.uniform(0, np.pi)
            x = np.array([np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth), -np.cos(tilt)])
            rotation = approach_rotation(x, roll)
            row = np.zeros(17, dtype=np.float32)
            row[:4] = [rng.uniform(0.1, 1.1), rng.uniform(0.02, 0.08), 0.02, rng.uniform(0.01, 0.03)]
            row[4:13] = rotation.reshape(-1)
            row[13:16] = center - 0.03 * x
            row[16] = obj
            grasps.append(row)
    table = plate((0.25, 0.75), (-0.4, 0.4), 0.0, 0.05)
    points.append(table)
    ids.append(np.full(len(table), -1))
    return {
        "points": np.concatenate(points),
        "object_ids": np.concatenate(ids),
        "grasps": np.stack(grasps),
        "base_pose": np.eye(4),
        "table_plane": (0.0, 0.0, 1.0, 0.0),
    }


def reachable_toy_scene():
    """``toy_scene`` seed 21: two random boxes with 5 random grasps each, plus three feasible top-down grasps
    on a cube in easy reach. Returns (points, object_ids, base_pose, grasps), table frame."""
    from toys.data import toy_scene

    points, ids, base, grasps, _ = toy_scene(np.random.default_rng(21), 200, 80, 2, 5, reachable_grasps=3)
    return points, ids, base, grasps


def small_label_settings():
    """A labeller budget small enough for tests (300 RRT-Connect iterations, 3 IK restarts)."""
    import mofeas

    settings = mofeas.LabelSettings()
    settings.planner.max_iterations = 300
    settings.ik.max_restarts = 3
    return settings


def enclosed_goal_scene() -> dict:
    """A grasp whose pre-grasp lies inside tools/narrow_passages.py's closed box (link 7 through a hole in the
    lid): grasp and pre-grasp IK succeed, and RRT-Connect from home never reaches it (its 10,000-iteration
    budget runs out in about half a second; with a larger budget it runs as long as it is allowed to)."""
    import importlib.util

    import mofeas

    spec = importlib.util.spec_from_file_location(
        "narrow_passages", pathlib.Path(__file__).resolve().parents[2] / "tools" / "narrow_passages.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    query = next(q for q in module.queries(1) if q["family"] == "box_hole")
    pregrasp = mofeas.load_panda().tcp_pose(query["goal"])  # base frame = table frame here
    from mofeas import grasp

    rotation = pregrasp[:3, :3] @ grasp.R_GRASP_TO_TCP.T
    approach, depth, standoff = rotation[:, 0], 0.02, 0.10
    row = np.zeros(17)
    row[:4] = 1.0, query["opening_m"], 0.02, depth
    row[4:13] = rotation.reshape(-1)
    row[13:16] = pregrasp[:3, 3] + (standoff - depth + grasp.TCP_TO_PAD_END_M) * approach
    points = query["points"]
    return {
        "points": points,
        "object_ids": np.ones(len(points), np.int32),
        "grasps": row[None],
        "table_plane": query["table_plane"],
    }
