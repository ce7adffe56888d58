# SPDX-License-Identifier: Apache-2.0
"""C++ cascade scoring throughput (candidates/s, preprocessing included), amortised vs one-call, in one run.

For each family: a paper-size model with random weights (throughput does not depend on the weights) or
``--model FILE``, one scene of ``--points`` points and ``--candidates`` grasps scored at ``--batch``:

* ``one-call``: ``forward(points, segmentation, grasps)`` per batch (FPS, grids and the scene encoder
  re-run for every batch): the exported model's only path before the amortised methods existed;
* ``amortised_module_fps``: ``encode_scene`` once per scene, then ``score_encoded`` per batch, with the
  module's own TorchScript farthest-point sampling (``native_sampling=False``);
* ``amortised``: the same with the cascade's native sampling (the same indices; the default, what the
  cascade does). The scene encoding is included in the candidates/s figures, and reported separately.

Both paths run through the C++ cascade (``Cascade.score``) with ``--threads`` torch threads, after
``--warmup`` untimed calls (TorchScript's profiling executor optimises on the first runs).

    python tools/bench_cascade.py --families nnet --out out/bench_cascade.json
    python tools/bench_cascade.py --families nnet,nnet:use_clearance=false   # a config variant, same run

A family may carry config overrides after a colon (``FAMILY:KEY=VALUE[:KEY=VALUE...]``, values parsed as JSON
where they parse); each row also reports its amortised throughput relative to the first row of its family.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import sys
import tempfile
import time


def timed(fn, repeats: int, cpu: list[float] | None = None) -> list[float]:
    """Wall seconds per call; process CPU seconds per call appended to ``cpu`` (on a shared machine the
    CPU time divided by the thread count estimates the wall time the call would take alone)."""
    out = []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        out.append(time.perf_counter() - t0)
        if cpu is not None:
            cpu.append(time.process_time() - c0)
    return out


def parse_variant(spec: str) -> tuple[str, dict]:
    """``"nnet:use_clearance=false"`` -> ``("nnet", {"use_clearance": False})``."""
    family, *items = spec.split(":")
    overrides = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"--families {spec!r}: expected FAMILY:KEY=VALUE")
        if value in ("True", "False"):  # Python spelling of the booleans
            value = value.lower()
        try:
            overrides[key] = json.loads(value)
        except json.JSONDecodeError:
            overrides[key] = value
    return family, overrides


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--families",
        default="nnet",
        help="comma list of nnet, conv3d, ptx, each optionally FAMILY:KEY=VALUE...",
    )
    ap.add_argument("--model", default="", help="an exported model file instead of a random paper-size one")
    ap.add_argument("--points", type=int, default=12000)
    ap.add_argument("--candidates", type=int, default=640)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--out", default="")
    args = ap.parse_args()

    import torch
    from mofeas.cascade import Cascade

    # The random-weight exporter is test-only code (tests/python/toys), not part of the shipped package.
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests" / "python"))
    from toys.models import base_frame_inputs, export_untrained

    torch.set_num_threads(args.threads)
    Cascade.set_torch_threads(args.threads)
    n_obj = args.points // 6
    points, seg, grasps = base_frame_inputs(
        0, args.candidates, n_table=args.points - 2 * n_obj, n_obj=n_obj, n_distractor=n_obj
    )
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        families = [args.model] if args.model else args.families.split(",")
        first_of: dict[str, float] = {}
        for number, spec in enumerate(families):
            family, overrides = parse_variant(spec) if not args.model else (spec, {})
            path = (
                pathlib.Path(spec)
                if args.model
                else export_untrained(
                    family, pathlib.Path(tmp) / f"{family}_{number}.ts", overrides=overrides
                )
            )
            label = f"{family} {overrides}" if overrides else family
            row: dict = {"model": str(path) if args.model else f"{label} (paper size, random weights)"}
            row["overrides"] = overrides
            paths = (
                ("one_call", False, False),
                ("amortised_module_fps", True, False),
                ("amortised", True, True),
            )
            for name, amortize, native in paths:
                cascade = Cascade(
                    path, batch_size=args.batch, amortize_scene=amortize, native_sampling=native
                )
                row["family"] = cascade.info.family
                for _ in range(args.warmup):
                    cascade.score(points, seg, grasps[: args.batch])
                cpu: list[float] = []
                times = timed(lambda: cascade.score(points, seg, grasps), args.repeats, cpu)
                best = min(times)
                row[name] = {
                    "seconds_per_scene": best,
                    "candidates_per_s": args.candidates / best,
                    "seconds_all_repeats": times,
                    "cpu_seconds_per_scene": min(cpu),
                    # Wall-time estimate on idle cores: CPU seconds spread over the threads.
                    "candidates_per_s_idle_estimate": args.candidates * args.threads / min(cpu),
                }
                if amortize:
                    one = timed(lambda: cascade.score(points, seg, grasps[:1]), args.repeats)
                    row[name]["scene_plus_one_grasp_seconds"] = min(one)
            # The per-batch cost once the scene is encoded (steady state; Python side of the same module).
            from mofeas.models.export import quiet_jit

            with quiet_jit():
                module = torch.jit.load(str(path))
            p, s, g = map(torch.from_numpy, (points, seg, grasps[: args.batch]))
            with torch.no_grad():
                enc = module.encode_scene(p, s)
                for _ in range(args.warmup):
                    module.score_encoded(enc, g)
                enc_t = min(timed(lambda: module.encode_scene(p, s), args.repeats))
                batch_t = min(timed(lambda: module.score_encoded(enc, g), args.repeats))
            row["encode_scene_seconds"] = enc_t
            row["score_batch_seconds"] = batch_t
            row["steady_state_candidates_per_s"] = args.batch / batch_t
            row["speedup_amortised_vs_one_call"] = (
                row["amortised"]["candidates_per_s"] / row["one_call"]["candidates_per_s"]
            )
            row["speedup_native_vs_module_fps"] = (
                row["amortised"]["candidates_per_s"] / row["amortised_module_fps"]["candidates_per_s"]
            )
            base = first_of.setdefault(row["family"], row["amortised"]["candidates_per_s"])
            row["amortised_relative_to_first_of_family"] = row["amortised"]["candidates_per_s"] / base
            results.append(row)
            print(
                f"{row['model']}: amortised x{row['amortised_relative_to_first_of_family']:.2f} of the first {row['family']} row"
            )
            print(
                f"{row['family']:7s} [idle-core estimate from CPU time: one-call "
                f"{row['one_call']['candidates_per_s_idle_estimate']:.0f}, amortised "
                f"{row['amortised']['candidates_per_s_idle_estimate']:.0f} cand/s]"
            )
            print(
                f"{row['family']:7s} one-call {row['one_call']['candidates_per_s']:8.1f} cand/s | amortised, module FPS "
                f"{row['amortised_module_fps']['candidates_per_s']:8.1f} | amortised "
                f"{row['amortised']['candidates_per_s']:8.1f} cand/s (x{row['speedup_amortised_vs_one_call']:.1f} one-call, "
                f"x{row['speedup_native_vs_module_fps']:.2f} module FPS) | "
                f"encode {1e3 * enc_t:.0f} ms, batch {args.batch} {1e3 * batch_t:.0f} ms "
                f"-> steady {row['steady_state_candidates_per_s']:.0f} cand/s"
            )
    report = {
        "settings": vars(args),
        "machine": {
            "cpu_count": os.cpu_count(),
            "platform": platform.platform(),
            "load_average": os.getloadavg(),
        },
        "torch": torch.__version__,
        "results": results,
    }
    if args.out:
        pathlib.Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        pathlib.Path(args.out).write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
