# SPDX-License-Identifier: Apache-2.0
"""``mofeas stats``: a per-split table of objects, points, grasps, positive rate and failure stages."""

from __future__ import annotations

import argparse
import collections

import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("paths", nargs="+", help="shard files or folders (searched recursively)")
    parser.add_argument("--labels", default=None, help="folder of label files (default: next to the shards)")


def collect(paths, labels_dir=None) -> dict[str, dict]:
    """Per-split totals over shards (and their label files where present)."""
    from mofeas import io
    from mofeas.data.shard_files import find_shards

    rows: dict[str, dict] = collections.defaultdict(
        lambda: {
            "shards": 0,
            "clouds": 0,
            "objects": set(),
            "points": 0,
            "grasps": 0,
            "labelled": 0,
            "feasible": 0,
            "stages": np.zeros(len(io.FAILURE_STAGES), np.int64),
        }
    )
    for path in find_shards(paths):
        shard = io.read_shard(path)
        row = rows[shard.split]
        row["shards"] += 1
        for scene in shard.scenes.values():
            row["clouds"] += 1
            ids = scene.object_ids
            row["objects"].update(np.unique(ids[(ids >= 0) & (ids < io.FIXTURE_ID_BEGIN)]).tolist())
            row["points"] += len(scene.points)
            row["grasps"] += len(scene.grasps)
        lab_path = io.find_label_file(path, labels_dir)
        if lab_path is not None:
            for lab in io.read_labels(lab_path, path).scenes.values():
                row["labelled"] += len(lab.feasible)
                row["feasible"] += int(lab.feasible.sum())
                row["stages"] += np.bincount(lab.failure_stage, minlength=len(io.FAILURE_STAGES))
    return dict(rows)


def run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from mofeas import io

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
