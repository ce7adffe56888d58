#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Benchmark of the synthetic benchmark generator (not a test): scenes/min and grasps/min with N worker
processes, and where the time goes (layout, rendering, registration, grasp sampling, merging, writing).

    python tools/bench_synth.py --preset full --frames 40 --scenes 4 --workers 2
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import tempfile
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "python"))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="full", choices=["full", "small"])
    parser.add_argument("--split", default="train")
    parser.add_argument("--scenes", type=int, default=4)
    parser.add_argument("--frames", type=int, default=None, help="frames per camera (default: the preset's)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", default=None, help="also write the numbers here")
    args = parser.parse_args()

    from mofeas.data import synth

    overrides = {"frames": args.frames} if args.frames else {}
    ids = synth.scene_ids_for(args.split, args.scenes, args.preset)
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        results = synth.generate_split(args.split, ids, args.seed, out, args.preset, args.workers, overrides)
        wall = time.perf_counter() - t0
        size = sum(p.stat().st_size for p in pathlib.Path(out).rglob("*.h5"))
    stages = {}
    for r in results:
        for k, v in r["timings"].items():
            stages[k] = stages.get(k, 0.0) + v
    total_stage = sum(stages.values())
    grasps = sum(r["grasps"] for r in results)
    clouds = sum(r["clouds"] for r in results)
    report = {
        "preset": args.preset, "frames": args.frames or synth.SynthSettings.preset(args.preset).sensing.frames,
        "scenes": len(results), "workers": args.workers, "wall_s": wall,
        "scenes_per_min": 60 * len(results) / wall, "grasps_per_min": 60 * grasps / wall,
        "grasps_per_scene": grasps / len(results), "grasps_per_cloud": grasps / max(1, clouds),
        "points_per_cloud": sum(r["points"] for r in results) / max(1, clouds), "megabytes": size / 1e6,
        "stage_seconds": stages,
    }
    print(f"{len(results)} scenes ({args.preset}, K={report['frames']}) on {args.workers} workers in {wall:.1f} s: "
          f"{report['scenes_per_min']:.2f} scenes/min, {report['grasps_per_min']:.0f} grasps/min, "
          f"{report['grasps_per_scene']:.0f} grasps/scene, {report['grasps_per_cloud']:.1f} grasps/cloud, "
          f"{report['points_per_cloud']:.0f} points/cloud, {report['megabytes']:.1f} MB")
    print("where the time goes (summed over workers):")
    for k, v in sorted(stages.items(), key=lambda kv: -kv[1]):
        print(f"  {k:16s} {v:8.1f} s  {100 * v / max(total_stage, 1e-9):5.1f} %")
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
