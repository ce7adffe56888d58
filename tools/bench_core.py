#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Core benchmark: FK/s and IK/s side by side with pinocchio and frankik, then exact collision checks/s
side by side with pybullet (tools/bench_collision.py). Every ratio is against a baseline measured in
this run on the same queries. Run with `make bench`."""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

import mofeas
import numpy as np


def _rate(count: int, seconds: float) -> float:
    return count / seconds if seconds > 0 else float("inf")


def _best_of(fn, repeats: int = 3) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def bench_fk(panda, configurations) -> list[tuple[str, float]]:
    rows = []
    n = len(configurations)
    rows.append(("mofeas fk (batch, C++)", _rate(n, _best_of(lambda: panda.fk(configurations)))))
    loop = configurations[: n // 10]
    rows.append(
        (
            "mofeas tcp_pose (Python loop)",
            _rate(len(loop), _best_of(lambda: [panda.tcp_pose(q) for q in loop])),
        )
    )
    try:
        import pinocchio as pin

        model = pin.buildModelFromUrdf(str(mofeas.asset_dir() / "urdf" / "panda.urdf"))
        data = model.createData()
        frame = model.getFrameId("panda_hand_tcp")
        padded = np.zeros((len(loop), model.nq))
        padded[:, :7] = loop

        def run_pin():
            for q in padded:
                pin.forwardKinematics(model, data, q)
                pin.updateFramePlacement(model, data, frame)

        rows.append(("pinocchio fk + frame (Python loop)", _rate(len(loop), _best_of(run_pin))))
    except ImportError:
        rows.append(("pinocchio (not installed)", float("nan")))
    return rows


def bench_ik(panda, configurations) -> list[tuple[str, float, float]]:
    targets = panda.fk(configurations)
    rows = []
    start = time.perf_counter()
    result = panda.ik_batch(targets, seed=0)
    seconds = time.perf_counter() - start
    rows.append(
        ("mofeas ik_batch (LM, restarts)", _rate(len(targets), seconds), float(result.success.mean()))
    )
    try:
        import frankik

        flange_index = panda.link_names.index("panda_link8")
        flanges = [panda.link_poses(q)[flange_index] for q in configurations]
        solved = 0
        start = time.perf_counter()
        for flange, q in zip(flanges, configurations):
            # Analytical IK given the true q7 (frankik's best case), Panda limits.
            solutions = frankik.ik_full(flange, q, q[6], is_fr3=False)
            solved += bool(np.any(~np.isnan(np.asarray(solutions)).any(axis=1)))
        seconds = time.perf_counter() - start
        rows.append(
            ("frankik ik_full (analytical, q7 given)", _rate(len(flanges), seconds), solved / len(flanges))
        )
    except ImportError:
        rows.append(("frankik (not installed)", float("nan"), float("nan")))
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--fk", type=int, default=200_000, help="configurations for FK")
    parser.add_argument("--ik", type=int, default=2_000, help="targets for IK")
    parser.add_argument("--skip-collision", action="store_true")
    args = parser.parse_args()
    panda = mofeas.load_panda()
    rng = np.random.default_rng(0)
    lower, upper = np.asarray(panda.lower_limits), np.asarray(panda.upper_limits)
    configurations = lower + rng.random((args.fk, 7)) * (upper - lower)

    fk_rows = bench_fk(panda, configurations)
    base = next(rate for name, rate in fk_rows if name.startswith("pinocchio"))
    print("\nForward kinematics (TCP pose), one thread")
    print(f"{'method':42s} {'FK/s':>14s} {'x pinocchio':>12s}")
    for name, rate in fk_rows:
        print(f"{name:42s} {rate:14,.0f} {rate / base:12.2f}")

    ik_rows = bench_ik(panda, configurations[: args.ik])
    base = next((rate for name, rate, _ in ik_rows if name.startswith("frankik")), float("nan"))
    print("\nInverse kinematics on FK of random in-limit configurations, one thread")
    print(f"{'method':42s} {'IK/s':>14s} {'solved':>8s} {'x frankik':>10s}")
    for name, rate, solved in ik_rows:
        print(f"{name:42s} {rate:14,.0f} {solved:8.1%} {rate / base:10.3f}")

    if not args.skip_collision:
        sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
        try:
            import bench_collision
        except ImportError as error:
            print(f"\ncollision benchmark unavailable: {error}")
        else:
            bench_collision.main([])
    return 0


if __name__ == "__main__":
    sys.exit(main())
