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
import mofeas.collision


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

    cloud, table_plane = mofeas.collision.tabletop_cloud(num_points=20000, seed=0)
    start = time.perf_counter()
    scene = mofeas.Scene.from_points(cloud, resolution_m=0.01, table_plane=table_plane)
    print(f"scene: tabletop cloud, {len(cloud)} points -> octree at 1 cm in {(time.perf_counter() - start) * 1e3:.1f} ms")
    checker = mofeas.CollisionChecker(panda, scene)
    print(f"collision  home valid: {checker.is_valid(mofeas.HOME)}; IK solution valid: {checker.is_valid(ik.q)}")
    low = mofeas.HOME.copy()
    low[1], low[3] = 1.3, -1.2  # shoulder forward, elbow open: the hand goes below the table top
    print(f"collision  arm lowered into the table valid: {checker.is_valid(low)}; contacts: {checker.contacts(low)[:4]}")
    rng_q = np.random.default_rng(1)
    lower, upper = np.asarray(panda.lower_limits), np.asarray(panda.upper_limits)
    batch = lower + rng_q.random((20000, 7)) * (upper - lower)
    start = time.perf_counter()
    valid = checker.is_valid_batch(batch)
    seconds = time.perf_counter() - start
    print(f"collision  {len(batch)} random configurations: {valid.mean():.1%} valid, {len(batch) / seconds:,.0f} checks/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
