# SPDX-License-Identifier: Apache-2.0
"""``mofeas subset``: 5K-Bal-style (quality-filtered, class-balanced) or natural-rate training subsets.

Example: ``mofeas subset data/train --kind balanced --size 5000 --seed 0 --out data/subsets/5k_bal.h5``.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("paths", nargs="+", help="labelled shard files or folders")
    parser.add_argument(
        "--kind",
        default="balanced",
        choices=["balanced", "natural"],
        help="half feasible / half infeasible, or at the natural positive rate",
    )
    parser.add_argument(
        "--size", type=int, default=None, help="rows (default: balanced 5000, natural 200000)"
    )
    parser.add_argument("--seed", type=int, default=0, help="sampling seed")
    parser.add_argument("--min-score", type=float, default=0.8, help="quality filter for balanced subsets")
    parser.add_argument("--labels", default=None, help="folder of label files (default: next to the shards)")
    parser.add_argument("--allow-smaller", action="store_true", help="take what there is instead of failing")
    parser.add_argument("--out", required=True, help="subset file to write (.h5)")


def run(args: argparse.Namespace) -> int:
    from mofeas.data import subsets
    from mofeas.data.shard_files import find_shards

    size = args.size if args.size is not None else (5000 if args.kind == "balanced" else 200_000)
    try:
        pool = subsets.collect_pool(find_shards(args.paths), args.labels)
        subset = subsets.make_subset(pool, args.kind, size, args.seed, args.min_score, args.allow_smaller)
    except (ValueError, FileNotFoundError) as e:
        from mofeas.cli import report_error

        return report_error("subset", e)
    subsets.write_subset(args.out, subset, args.kind, args.seed, args.min_score)
    rate = 100 * subset.feasible.mean() if len(subset) else 0.0
    print(f"{args.kind} subset: {len(subset)} of {len(pool)} grasps, {rate:.1f}% feasible -> {args.out}")
    return 0
