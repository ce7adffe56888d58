# SPDX-License-Identifier: Apache-2.0
"""Per-split totals over shards and their label files (``mofeas stats`` prints them as a table)."""

from __future__ import annotations

import collections

import numpy as np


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
