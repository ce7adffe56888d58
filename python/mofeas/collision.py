# SPDX-License-Identifier: Apache-2.0
"""Collision checking of the robot against a point-cloud scene (FCL + OctoMap, in the C++ core).

``Scene.from_points(points, settings=SceneSettings())`` builds an OctoMap octree with one occupied voxel per
point (no ray casting) and an optional table half-space ``(nx, ny, nz, d)``, solid where ``n.x + d <= 0``
(``SceneSettings.table_plane``); the keywords ``resolution_m`` and ``table_plane`` replace those fields.
``CollisionChecker(robot_model, scene, settings=CheckerSettings())`` answers ``is_valid``, ``is_valid_batch``
(GIL released), ``contacts`` (a list of ``(link, other)`` with other a link name, ``"scene"``, ``"table"`` or
``"points"``), ``gripper_in_collision``, ``gripper_in_collision_batch`` and ``gripper_contacts``; the keywords
``early_out`` and ``leaf_test`` replace those fields. ``robot_model`` may also be a ``RobotGeometry``: one is
built per model and settings and shared anyway. ``Scene.without_ball(center, radius_m)`` returns a new scene
without the points in the ball. Every settings struct is a plain class with read-write fields (keyword
constructors, ``validate()``), the same knobs as the C++ ``mofeas::collision`` structs.

Every verdict is the one FCL gives with the early-out off; the early-out only skips tests that
conservative sphere covers prove cannot touch (tests compare both on thousands of configurations), so it
changes speed, never answers.

Link meshes are solid: each STL becomes the convex hull of its vertices (``fcl.Convex``; the shipped Panda
meshes are convex to within 1 mm), so an obstacle voxel lying wholly inside a link is a contact. Boxes (the
fingers) are solid too. ``RobotGeometry(model, GeometrySettings(solid_links=False))`` builds the old
triangle-surface meshes, which miss such voxels, for comparison only.
"""

from __future__ import annotations

from mofeas._core import (
    CheckerSettings,
    CollisionChecker,
    GeometrySettings,
    RobotGeometry,
    Scene,
    SceneSettings,
)

__all__ = [
    "CheckerSettings",
    "CollisionChecker",
    "GeometrySettings",
    "RobotGeometry",
    "Scene",
    "SceneSettings",
    "tabletop_cloud",
]


def tabletop_cloud(num_points: int = 20000, seed: int = 0, num_objects: int = 6):
    """A random tabletop point cloud in the robot base frame, for demos, tests and benchmarks.

    Half of the points lie on a table top at z = 0 in front of the robot (x in [0.25, 0.95] m,
    y in [-0.55, 0.55] m); the rest lie on the surfaces of ``num_objects`` random boxes and cylinders
    standing on it (4-25 cm tall).

    Args:
        num_points: Total number of points.
        seed: Seed of the generator; the same seed gives the same cloud.
        num_objects: Number of objects on the table.

    Returns:
        (points, table_plane): points (num_points, 3) float64 and the plane (0, 0, 1, 0.01) whose solid
        side z <= -0.01 stands for the table body just below its sampled top surface.
    """
    import numpy as np

    rng = np.random.default_rng(seed)
    n_table = num_points // 2
    table = np.column_stack(
        [rng.uniform(0.25, 0.95, n_table), rng.uniform(-0.55, 0.55, n_table), np.zeros(n_table)]
    )
    counts = np.full(num_objects, (num_points - n_table) // num_objects)
    counts[: (num_points - n_table) - counts.sum()] += 1
    parts = [table]
    for count in counts:
        centre = np.array([rng.uniform(0.35, 0.85), rng.uniform(-0.45, 0.45)])
        height = rng.uniform(0.04, 0.25)
        if rng.random() < 0.5:  # box: four sides and the top
            half = rng.uniform(0.02, 0.07, 2)
            u = rng.uniform(-1.0, 1.0, (count, 2)) * half
            z = rng.uniform(0.0, height, count)
            face = rng.integers(0, 5, count)
            u[face == 0, 0] = -half[0]
            u[face == 1, 0] = half[0]
            u[face == 2, 1] = -half[1]
            u[face == 3, 1] = half[1]
            z[face == 4] = height
            parts.append(np.column_stack([centre + u, z]))
        else:  # cylinder: side and top
            radius = rng.uniform(0.02, 0.06)
            angle = rng.uniform(0.0, 2 * np.pi, count)
            r = np.where(rng.random(count) < 0.8, radius, radius * np.sqrt(rng.random(count)))
            z = np.where(r < radius, height, rng.uniform(0.0, height, count))
            parts.append(np.column_stack([centre[0] + r * np.cos(angle), centre[1] + r * np.sin(angle), z]))
    return np.concatenate(parts), np.array([0.0, 0.0, 1.0, 0.01])
