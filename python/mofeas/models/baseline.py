# SPDX-License-Identifier: Apache-2.0
"""The non-learned baseline of Table 1: each grasp scored by the labeller's own cheap checks (grasp IK succeeds,
and the gripper alone at the grasp and at the pre-grasp is free under the label files' target-exclusion rule),
without planning. A learned model earns its Table-1 row only where it beats this baseline (docs/models.md)."""

from __future__ import annotations

import pathlib
from collections.abc import Sequence
from typing import Any

import numpy as np

from mofeas import io, labelling
from mofeas.data.subsets import collect_pool, make_subset
from mofeas.models.dataset import samples_from_pool
from mofeas.models.evaluate import OOD_SPLITS, split_metrics

FAMILY = "baseline"
NAME = "Cheap checks (non-learned)"


def _settings_for(shard: pathlib.Path, labels_dir) -> tuple[Any, dict, int]:
    from mofeas.audit import settings_from_json

    labels = io.read_labels(io.find_label_file(shard, labels_dir))
    return settings_from_json(labels.settings), labels.settings, int(labels.seed)


def evaluate_baseline(
    shards: Sequence[str | pathlib.Path],
    labels_dir: str | pathlib.Path | None = None,
    top_k: Sequence[int] = (1, 5),
    max_samples: int = 0,
    seed: int = 0,
) -> dict[str, Any]:
    """Per split (the shards' ``split`` attribute): the baseline's AUROC, TPR/TNR and top-k on the same samples a
    model's evaluation uses (``evaluate_model``: the same pools and natural-rate draws). The checks use each
    shard's label-file settings, so they follow the rule the labels were made with."""
    by_split: dict[str, list] = {}
    for shard in shards:
        by_split.setdefault(io.read_shard_header(shard).split, []).append(shard)
    result: dict[str, Any] = {
        "model": NAME,
        "family": FAMILY,
        "threshold": 0.5,
        "encoder_and_inputs": ["none (IK + gripper-alone collision)", "Pose + Cloud"],
        "train_set": "-",
        "splits": {},
        "roc": {},
    }
    rules = set()
    for split, split_shards in sorted(by_split.items()):
        pool = collect_pool(split_shards, labels_dir)
        if max_samples:
            pool = make_subset(pool, "natural", max_samples, seed, allow_smaller=True)
        samples = samples_from_pool(pool)
        wanted: dict[tuple[str, str], list[int]] = {}
        for s in samples:
            wanted.setdefault((s.shard, s.scene), []).append(s.grasp)
        scores: dict[tuple[str, str, int], float] = {}
        for shard_path in sorted({s.shard for s in samples}):
            settings, record, run_seed = _settings_for(pathlib.Path(shard_path), labels_dir)
            rules.add(record.get("target_exclusion", "ball"))
            shard = io.read_shard(shard_path)
            for key, scene in shard.scenes.items():
                if (shard_path, key) not in wanted:
                    continue
                checks = labelling.cheap_checks(
                    scene.points,
                    scene.object_ids,
                    scene.grasps,
                    scene.robot_base_pose,
                    table_plane=scene.table_plane,
                    seed=run_seed,
                    shard_name=pathlib.Path(shard_path).name,
                    scene_key=key,
                    settings=settings,
                )
                score = labelling.baseline_score(checks)
                for g in wanted[(shard_path, key)]:
                    scores[(shard_path, key, g)] = float(score[g])
        labels = np.array([s.label for s in samples], dtype=float)
        logits = (
            np.array([scores[(s.shard, s.scene, s.grasp)] for s in samples]) * 2.0 - 1.0
        )  # pass: +1, fail: -1
        scene_ids = np.array([f"{s.shard}/{s.scene}" for s in samples])
        metrics = split_metrics(labels, logits, 0.0, scene_ids, top_k)
        for key in [
            k for k in metrics if k.startswith(("ece", "brier", "nll", "mean_probability", "reliability"))
        ]:
            del metrics[key]  # a pass/fail score is not a probability: no calibration row
        result["splits"][split] = {**metrics, "ood": True} if split in OOD_SPLITS else metrics
    result["target_exclusion"] = sorted(rules)
    return result


def margins(results: Sequence[dict[str, Any]], baseline: dict[str, Any]) -> list[str]:
    """Markdown lines: each model's AUROC minus the baseline's, per split ("earns its row" where > 0)."""
    lines = [
        "",
        "AUROC margin over the non-learned baseline (model - baseline; a model earns its row where > 0):",
        "",
    ]
    splits = sorted(baseline["splits"])
    lines += ["| Model | " + " | ".join(splits) + " |", "|---|" + "---|" * len(splits)]
    for r in results:
        if r.get("family") == FAMILY:
            continue
        cells = []
        for s in splits:
            a = r["splits"].get(s, {}).get("auroc")
            b = baseline["splits"][s].get("auroc")
            a = a["mean"] if isinstance(a, dict) else a
            cells.append("–" if a is None or b is None else f"{a - b:+.3f}")
        inputs = (r.get("encoder_and_inputs") or ["", ""])[1]
        lines.append(f"| {r.get('family')} ({inputs}) | " + " | ".join(cells) + " |")
    return lines
