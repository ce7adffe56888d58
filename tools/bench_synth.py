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


def accuracy(args, overrides) -> dict:
    """RMS distance of every fused cloud to the true surfaces, and frame alignment errors before/after
    registration (mean displacement of each frame's object points)."""
    import numpy as np
    import open3d as o3d
    from mofeas.data import synth

    settings = synth.SynthSettings.preset(args.preset, **overrides)
    sid = synth.scene_ids_for(args.split, 1, args.preset)[0]
    res = synth.generate_scene(args.split, sid, args.seed, settings)
    rs = o3d.t.geometry.RaycastingScene()
    for m in [res.scene.table_mesh()] + [o.mesh for o in res.scene.objects]:
        rs.add_triangles(
            o3d.core.Tensor(m.vertices.astype(np.float32)), o3d.core.Tensor(m.faces.astype(np.uint32))
        )
    rms = [
        float(np.sqrt(np.mean(rs.compute_distance(o3d.core.Tensor(c.points)).numpy() ** 2)))
        for c in res.clouds
    ]
    obj_rms = [
        float(
            np.sqrt(np.mean(rs.compute_distance(o3d.core.Tensor(c.points[c.object_ids >= 0])).numpy() ** 2))
        )
        for c in res.clouds
    ]
    before, after = [], []
    for frames in res.frames.values():
        for f in frames[1:]:
            p = f.points[f.object_ids >= 0]
            for T, out in ((f.initial_pose, before), (f.aligned_pose, after)):
                E = T @ np.linalg.inv(f.true_pose)
                out.append(float(np.linalg.norm(p @ E[:3, :3].T + E[:3, 3] - p, axis=1).mean()))
    acc = {
        "cloud_rms_m_mean": float(np.mean(rms)),
        "cloud_rms_m_max": float(np.max(rms)),
        "object_points_rms_m_mean": float(np.mean(obj_rms)),
        "frame_error_before_m_mean": float(np.mean(before)) if before else 0.0,
        "frame_error_after_m_mean": float(np.mean(after)) if after else 0.0,
        "frame_error_after_m_max": float(np.max(after)) if after else 0.0,
    }
    print(
        "accuracy (scene %d): cloud RMS to true surfaces %.2f mm mean / %.2f mm max (object points %.2f mm); "  # noqa: UP031
        "frame misalignment %.1f mm before -> %.2f mm after registration (max %.2f mm)"
        % (
            sid,
            1e3 * acc["cloud_rms_m_mean"],
            1e3 * acc["cloud_rms_m_max"],
            1e3 * acc["object_points_rms_m_mean"],
            1e3 * acc["frame_error_before_m_mean"],
            1e3 * acc["frame_error_after_m_mean"],
            1e3 * acc["frame_error_after_m_max"],
        )
    )
    return acc


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--preset", default="full", choices=["full", "small"])
    parser.add_argument("--split", default="train")
    parser.add_argument("--scenes", type=int, default=4)
    parser.add_argument("--frames", type=int, default=None, help="frames per camera (default: the preset's)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", default=None, help="also write the numbers here")
    parser.add_argument(
        "--accuracy",
        action="store_true",
        help="also measure cloud RMS to the true surfaces and the registered pose errors (1 scene)",
    )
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
        "preset": args.preset,
        "frames": args.frames or synth.SynthSettings.preset(args.preset).sensing.frames,
        "scenes": len(results),
        "workers": args.workers,
        "wall_s": wall,
        "scenes_per_min": 60 * len(results) / wall,
        "grasps_per_min": 60 * grasps / wall,
        "grasps_per_scene": grasps / len(results),
        "grasps_per_cloud": grasps / max(1, clouds),
        "points_per_cloud": sum(r["points"] for r in results) / max(1, clouds),
        "megabytes": size / 1e6,
        "stage_seconds": stages,
    }
    print(
        f"{len(results)} scenes ({args.preset}, K={report['frames']}) on {args.workers} workers in {wall:.1f} s: "
        f"{report['scenes_per_min']:.2f} scenes/min, {report['grasps_per_min']:.0f} grasps/min, "
        f"{report['grasps_per_scene']:.0f} grasps/scene, {report['grasps_per_cloud']:.1f} grasps/cloud, "
        f"{report['points_per_cloud']:.0f} points/cloud, {report['megabytes']:.1f} MB"
    )
    print("where the time goes (summed over workers):")
    for k, v in sorted(stages.items(), key=lambda kv: -kv[1]):
        print(f"  {k:16s} {v:8.1f} s  {100 * v / max(total_stage, 1e-9):5.1f} %")
    if args.accuracy:
        report["accuracy"] = accuracy(args, overrides)
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
