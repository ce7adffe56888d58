# SPDX-License-Identifier: Apache-2.0
"""``mofeas eval-cascade``: the paper's cascade tables (2, 6, 7) on labelled shards, with the labeller as planner.

    mofeas eval-cascade --models out/graspfc_nnet.ts --shards data/novel_*.h5 --out out/cascade

Labels and per-grasp planner times come from ``<stem>.labels.h5`` + ``<stem>.timings.h5`` (``mofeas label``)
when present, else the shards are labelled here. Writes ``results.json``, ``tables.md`` and
``latency_hist.png``, and prints the tables.
"""

from __future__ import annotations

import argparse
import pathlib


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--models", nargs="+", required=True, help="exported model files (mofeas export)")
    parser.add_argument("--shards", nargs="+", required=True, help="shards of the evaluation split (Novel)")
    parser.add_argument(
        "--labels", default=None, help="folder of label + timings files (default: next to shards)"
    )
    parser.add_argument("--out", default="out/cascade", help="output folder")
    parser.add_argument(
        "--threshold",
        type=float,
        default=None,
        dest="threshold",
        help="pre-filter logit threshold tau (CascadeSettings.threshold; default: the model's)",
    )
    parser.add_argument("--tau", type=float, dest="threshold", help=argparse.SUPPRESS)  # the old name
    parser.add_argument(
        "--random-scans", type=int, default=50, help="random orders averaged for the baseline"
    )
    parser.add_argument("--latency-samples", type=int, default=50, help="queries timed at batch 1")
    parser.add_argument("--seed", type=int, default=0, help="run seed of the per-grasp planner seeds")
    parser.add_argument("--threads", type=int, default=2, help="labeller threads and torch threads")
    parser.add_argument(
        "--max-iterations", type=int, default=None, help="RRT-Connect budget when labelling here"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument(
        "--no-live",
        action="store_true",
        help="skip the live check (the cascade's own find_feasible on every scene)",
    )


def run(args: argparse.Namespace) -> int:
    import sys

    import torch

    import mofeas
    from mofeas.cascade import HAVE_CASCADE, Cascade

    if not HAVE_CASCADE:
        print(
            "mofeas eval-cascade: error: this mofeas was built without the C++ cascade (MOFEAS_WITH_TORCH=OFF); "
            "reinstall with torch present: pip install torch==2.13.0 && pip install .",
            file=sys.stderr,
        )
        return 1
    from mofeas.cascade_eval.replay import evaluate

    torch.set_num_threads(args.threads)
    Cascade.set_torch_threads(args.threads)
    settings = mofeas.LabelSettings()
    if args.max_iterations is not None:
        settings.planner.max_iterations = args.max_iterations
    out = pathlib.Path(args.out)
    report = evaluate(
        args.models,
        [pathlib.Path(s) for s in args.shards],
        out,
        labels_dir=pathlib.Path(args.labels) if args.labels else None,
        settings=settings,
        tau=args.threshold,
        random_scans=args.random_scans,
        latency_samples=args.latency_samples,
        seed=args.seed,
        threads=args.threads,
        progress=not args.no_progress,
        live=not args.no_live,
    )
    print((out / "tables.md").read_text())
    print(f"wrote {out / 'results.json'}, {out / 'tables.md'}, {out / 'latency_hist.png'}")
    return 0 if report["candidates"] else 1
