# SPDX-License-Identifier: Apache-2.0
"""``mofeas stats``: a per-split table of objects, points, grasps, positive rate and failure stages
(the totals: :func:`mofeas.data.stats.collect`)."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("paths", nargs="+", help="shard files or folders (searched recursively)")
    parser.add_argument("--labels", default=None, help="folder of label files (default: next to the shards)")


def run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from mofeas import io
    from mofeas.data.stats import collect

    try:
        rows = collect(args.paths, args.labels)
    except (FileNotFoundError, ValueError) as e:
        from mofeas.cli import report_error

        return report_error("stats", e)
    table = Table(title="mofeas benchmark statistics")
    for col in (
        "split",
        "shards",
        "clouds",
        "objects",
        "points/cloud",
        "grasps",
        "grasps/cloud",
        "labelled",
        "positive %",
        *(f"fail:{s}" for s in io.FAILURE_STAGES[1:]),
    ):
        table.add_column(col, justify="right")
    for split in sorted(rows):
        r = rows[split]
        pos = f"{100 * r['feasible'] / r['labelled']:.1f}" if r["labelled"] else "-"
        stages = [str(int(v)) if r["labelled"] else "-" for v in r["stages"][1:]]
        table.add_row(
            split,
            str(r["shards"]),
            str(r["clouds"]),
            str(len(r["objects"])),
            f"{r['points'] / max(1, r['clouds']):.0f}",
            str(r["grasps"]),
            f"{r['grasps'] / max(1, r['clouds']):.1f}",
            str(r["labelled"]),
            pos,
            *stages,
        )
    Console(width=200).print(table)
    return 0
