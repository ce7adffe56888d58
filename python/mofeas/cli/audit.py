# SPDX-License-Identifier: Apache-2.0
"""``mofeas audit LABELS... --shards DIR --out DIR``: what decided each label (docs/audit.md).

    mofeas audit labels/*.labels.h5 --shards data/ --out out/audit [--json] [--budget-factors 10,100]
                 [--max-replans N] [--threads T]

Writes ``audit.md``, ``audit.json`` and ``causes.png`` into ``--out`` and prints the Markdown (``--json``:
the JSON). Bad input (a v1 label file, a missing shard or one with another SHA-256, label files of different
rules or settings) exits 3 (a bad input file, docs/cli.md) with the reason and writes nothing.
"""

from __future__ import annotations

import argparse
import json
import sys

EXIT_BAD_INPUT = 3  # label files or shards that do not fit (docs/cli.md)


def _factors(text: str) -> list[int]:
    try:
        factors = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected comma-separated integers such as 10,100"
        ) from None
    if not factors or any(f < 2 for f in factors) or factors != sorted(set(factors)):
        raise argparse.ArgumentTypeError(f"{text!r}: factors must be increasing integers above 1")
    return factors


def _non_negative(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text}: must be >= 0")
    return value


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text}: must be >= 1")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("labels", nargs="+", help="label files (<stem>.labels.h5, schema v2)")
    parser.add_argument("--shards", required=True, help="folder of their shards (searched recursively)")
    parser.add_argument("--out", required=True, help="output folder for audit.md, audit.json, causes.png")
    parser.add_argument("--json", action="store_true", help="print the JSON report instead of the Markdown")
    parser.add_argument(
        "--budget-factors",
        type=_factors,
        default=[10, 100],
        help="iteration-budget multiples for re-planning path failures (default 10,100)",
    )
    parser.add_argument(
        "--max-replans",
        type=_non_negative,
        default=None,
        help="re-plan at most N path failures per split (default: all)",
    )
    parser.add_argument("--threads", type=_positive, default=1, help="concurrent re-plans")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    from mofeas.audit import AuditError, audit, render_markdown, write_report

    try:
        report = audit(
            args.labels,
            args.shards,
            budget_factors=args.budget_factors,
            max_replans=args.max_replans,
            threads=args.threads,
            progress=not args.no_progress,
        )
    except AuditError as e:
        print(f"mofeas audit: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    paths = write_report(report, args.out)
    print(json.dumps(report, indent=2, sort_keys=True) if args.json else render_markdown(report))
    print("wrote " + ", ".join(str(p) for p in paths.values()), file=sys.stderr)
    return 0
