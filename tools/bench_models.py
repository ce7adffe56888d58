# SPDX-License-Identifier: Apache-2.0
"""Benchmark the GraspFC families (paper-size configurations): training throughput and inference latency.

Reports, per family:
  * training throughput (samples/s): data loading + preprocessing + forward/backward/AdamW step, batch
    ``--train-batch``, with one scene encoding per sample (baseline) and with grouped batches (one per
    (scene, target) group, what ``mofeas train`` does; ``--per-group`` samples per group, 5K-Bal has ~2.6),
    in the same run; and the model step alone on pre-collated grouped batches;
  * inference latency of the exported TorchScript module (preprocessing inside: FPS, crops, grids) at batch 1
    and 64 grasps on one scene, plus the classifier alone on preprocessed inputs;
  * candidates/s at batch 64.
Speed is measured here only, never asserted in tests. Usage:
    .venv/bin/python tools/bench_models.py [--threads 1] [--families nnet] [--json F]
"""

from __future__ import annotations

import argparse
import json
import pathlib
import statistics
import sys
import tempfile
import time

import torch
from mofeas.models import build_model, build_preprocessor, make_config
from mofeas.models.common import count_parameters
from mofeas.models.dataset import (
    GraspDataset,
    collate_samples,
    grasp_segmentation,
    grouped_batches,
    load_samples,
    load_scene,
)
from mofeas.models.export import ExportedGraspFC, quiet_jit

# The toy shard writer is test-only code (tests/python/toys), not part of the shipped package.
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests" / "python"))
from toys.data import write_toy_shard


def timeit(fn, repeats: int, warmup: int = 1) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--families", nargs="+", default=["nnet", "conv3d", "ptx"])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--device", default="cpu")
    ap.add_argument(
        "--scene-points", type=int, default=12000, help="points per scene cloud (table + objects)"
    )
    ap.add_argument("--train-batch", type=int, default=16)
    ap.add_argument("--train-steps", type=int, default=3)
    ap.add_argument("--per-group", type=int, default=3, help="training samples per (scene, target) group")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    dev = torch.device(args.device)
    tmp = pathlib.Path(tempfile.mkdtemp())
    objects = 6
    obj_pts = args.scene_points // (2 * objects)
    shard = write_toy_shard(
        tmp / "bench.h5",
        scenes=4,
        seed=0,
        table_points=args.scene_points // 2,
        object_points=obj_pts,
        objects=objects,
        grasps_per_object=16,
    )
    samples = load_samples([shard])
    seen: dict = {}
    scenes = {key: load_scene(str(shard), key) for key in sorted({smp.scene for smp in samples})}
    train_samples = []
    for smp in samples:  # --per-group samples of each (scene, target) group, as in a 5K-Bal subset
        key = (smp.scene, int(scenes[smp.scene].grasps[smp.grasp, 16]))
        if seen.get(key, 0) < args.per_group:
            seen[key] = seen.get(key, 0) + 1
            train_samples.append(smp)
    sc = load_scene(str(shard), "000000")
    obj = int(sc.grasps[0, 16])
    seg = grasp_segmentation(sc.object_ids, obj)
    grasps = sc.grasps[sc.grasps[:, 16] == obj]
    grasps64 = grasps[torch.arange(64) % grasps.shape[0]]
    rows = []
    for family in args.families:
        cfg = make_config(family)
        model = build_model(family, cfg).to(dev)
        pre = build_preprocessor(family, cfg)
        opt = torch.optim.AdamW(model.parameters(), lr=1.5e-3)
        loss_fn = torch.nn.BCEWithLogitsLoss()
        ds = GraspDataset(train_samples, pre)
        # Pipeline throughput: dataset (preprocessing, FPS cached per scene after first use) + step.
        for i in range(len(ds)):  # warm the per-scene caches the way a training epoch does
            if i % args.per_group == 0:
                ds[i]
        order = [i for b in grouped_batches(ds, len(ds), torch.Generator().manual_seed(0)) for i in b]
        spread = torch.randperm(len(ds), generator=torch.Generator().manual_seed(0)).tolist()

        def batch_indices(s: int, order: list) -> list:
            return [order[(s * args.train_batch + j) % len(order)] for j in range(args.train_batch)]

        def step(batch):
            inputs, y = batch
            inputs = {k: v.to(dev) for k, v in inputs.items()}
            loss = loss_fn(model(inputs), y.to(dev))
            opt.zero_grad()
            loss.backward()
            opt.step()

        model.train()
        step(collate_samples(ds.__getitems__(batch_indices(0, order))))
        t = time.perf_counter()
        for s in range(args.train_steps):  # baseline: every sample its own scene encoding
            step(collate_samples([ds[i] for i in batch_indices(s, spread)]))
        per_sample = args.train_steps * args.train_batch / (time.perf_counter() - t)
        t = time.perf_counter()
        for s in range(args.train_steps):
            step(collate_samples(ds.__getitems__(batch_indices(s, order))))
        pipeline = args.train_steps * args.train_batch / (time.perf_counter() - t)
        batches = [collate_samples(ds.__getitems__(batch_indices(s, order))) for s in range(args.train_steps)]
        t = time.perf_counter()
        for b in batches:
            step(b)
        model_only = args.train_steps * args.train_batch / (time.perf_counter() - t)
        # Inference latency of the exported module.
        model.eval()
        module = ExportedGraspFC(pre, model, 0.0).eval()
        with quiet_jit():
            scripted = torch.jit.script(module)
        p, s_ = sc.points.to(dev), seg.to(dev)
        with torch.no_grad():
            lat1 = timeit(lambda: scripted(p, s_, grasps[:1].to(dev)), args.repeats)
            lat64 = timeit(lambda: scripted(p, s_, grasps64.to(dev)), args.repeats)
            prepped = pre(p, s_, grasps64.to(dev))
            prepped["scene_index"] = torch.zeros(64, dtype=torch.long, device=dev)
            prep1 = pre(p, s_, grasps[:1].to(dev))
            prep1["scene_index"] = torch.zeros(1, dtype=torch.long, device=dev)
            with quiet_jit():
                smodel = torch.jit.script(model)
            core1 = timeit(lambda: smodel(prep1), args.repeats)
            core64 = timeit(lambda: smodel(prepped), args.repeats)
            pre64 = timeit(lambda: pre(p, s_, grasps64.to(dev)), args.repeats)
        rows.append(
            {
                "family": family,
                "parameters": count_parameters(model),
                "train_batch": args.train_batch,
                "train_samples_per_s": pipeline,
                "train_per_sample_encoding_samples_per_s": per_sample,
                "grouping_speedup": pipeline / per_sample,
                "train_model_only_samples_per_s": model_only,
                "latency_b1_ms": 1e3 * lat1,
                "latency_b64_ms": 1e3 * lat64,
                "candidates_per_s_b64": 64 / lat64,
                "model_only_b1_ms": 1e3 * core1,
                "model_only_b64_ms": 1e3 * core64,
                "preprocess_b64_ms": 1e3 * pre64,
            }
        )
        r = rows[-1]
        print(
            f"{family}: {r['parameters'] / 1e6:.2f}M params | train {r['train_samples_per_s']:.1f} samples/s "
            f"grouped vs {r['train_per_sample_encoding_samples_per_s']:.1f} one encoding per sample "
            f"({r['grouping_speedup']:.2f}x; model step only {r['train_model_only_samples_per_s']:.1f}) | "
            f"exported latency b1 "
            f"{r['latency_b1_ms']:.1f} ms, b64 {r['latency_b64_ms']:.1f} ms "
            f"({r['candidates_per_s_b64']:.0f} cand/s) "
            f"| classifier alone b1 {r['model_only_b1_ms']:.1f} ms, b64 {r['model_only_b64_ms']:.1f} ms | "
            f"preprocess b64 {r['preprocess_b64_ms']:.1f} ms",
            flush=True,
        )
    env = {
        "device": str(dev),
        "threads": args.threads,
        "scene_points": int(sc.points.shape[0]),
        "torch": torch.__version__,
    }
    print(json.dumps(env))
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps({"env": env, "results": rows}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
