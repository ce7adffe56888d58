#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""`make demo`: the main job end to end on a small embedded synthetic benchmark.

Stages that have landed run; each prints what it did. Today: the robot model (FK, IK) and collision
queries against a tabletop scene cloud."""

from __future__ import annotations

import sys
import time

import numpy as np

import mofeas


def tabletop_cloud(rng: np.random.Generator) -> np.ndarray:
    """A 0.8 x 1.0 m table top 0.05 m below the base, 0.25-1.05 m in front, with three box-shaped objects."""
    table = np.column_stack([rng.uniform(0.25, 1.05, 12000), rng.uniform(-0.5, 0.5, 12000), np.full(12000, -0.05)])
    objects = []
    for (x, y), size in [((0.55, -0.15), (0.06, 0.06, 0.10)), ((0.6, 0.2), (0.08, 0.05, 0.16)), ((0.8, 0.0), (0.05, 0.05, 0.05))]:
        # Box-shaped object standing on the table: uniform points in its volume.
        low = np.array([x - size[0] / 2, y - size[1] / 2, -0.05])
        objects.append(low + rng.random((2500, 3)) * np.array(size))
    return np.vstack([table, *objects])


def main() -> int:
    rng = np.random.default_rng(0)
    panda = mofeas.load_panda()
    print(f"robot: {panda.name}, {panda.dof} joints, TCP link {panda.tip_link}, max opening {panda.max_opening:.3f} m")
    home_tcp = panda.tcp_pose(mofeas.HOME)
    print(f"FK  home TCP position {np.round(home_tcp[:3, 3], 4)}, approach axis {np.round(home_tcp[:3, 2], 3)}")

    target = home_tcp.copy()
    target[:3, 3] += [0.2, 0.1, -0.25]
    start = time.perf_counter()
    ik = panda.ik(target, seed=0)
    print(f"IK  target {np.round(target[:3, 3], 3)}: {ik.status} in {ik.iterations} iterations, "
          f"{ik.attempts} attempt(s), error {ik.position_error_m * 1e3:.3f} mm / {ik.orientation_error_rad:.4f} rad, "
          f"{(time.perf_counter() - start) * 1e3:.2f} ms")

    cloud = tabletop_cloud(rng)
    print(f"scene: tabletop cloud with {len(cloud)} points")
    if hasattr(mofeas, "Scene"):
        scene = mofeas.Scene.from_points(cloud, resolution_m=0.01)
        checker = mofeas.CollisionChecker(panda, scene)
        print(f"collision  home valid: {checker.is_valid(mofeas.HOME)}; at IK solution valid: {checker.is_valid(ik.q)}")
        low = mofeas.HOME.copy()
        low[1], low[3] = 0.9, -1.0  # reach down into the table
        print(f"collision  arm lowered into the table valid: {checker.is_valid(low)}; contacts: {checker.contacts(low)[:4]}")
    else:
        print("collision module not built yet")
    return 0


if __name__ == "__main__":
    sys.exit(main())
