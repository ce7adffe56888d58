# SPDX-License-Identifier: Apache-2.0
"""Evaluation: per-split AUROC/TPR/TNR/balanced accuracy, top-k per scene, calibration, OOD mean +- std over
seeds, the yaw-rotation ablation, jitter/dropout robustness; JSON, a Table-1 markdown table, ROC and
reliability PNGs."""

from __future__ import annotations

import json
import pathlib
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from mofeas import io
from mofeas.data.subsets import collect_pool, make_subset
from mofeas.models import build_preprocessor, make_config
from mofeas.models.augment import Dropout, FixedYaw, Jitter
from mofeas.models.dataset import GraspDataset, Sample, samples_from_pool
from mofeas.models.metrics import auroc, calibration, prior_logit, rates, roc_curve, top_k_success
from mofeas.models.train import load_model_file, predict, resolve_device
from mofeas.names import display_name

OOD_SPLITS = ("cluttered", "unseen")
TABLE1_SPLITS = ("seen", "similar", "novel")
ENCODERS = {
    "nnet": ("PointNeXt-S", "Pose + Cloud"),
    "conv3d": ("VGN + GIGA", "Pose + Voxel"),
    "ptx": ("PTv3", "Pose + Cloud"),
}


def encoder_and_inputs(family: str, model_config: dict[str, Any] | None) -> tuple[str, str]:
    """The Table-1 "Encoder" and "Input" cells of a model, from its configuration (branches switched off
    and the clearance stream show)."""
    enc, inp = ENCODERS.get(family, ("", ""))
    cfg = model_config or {}
    if family == "nnet":
        parts = ["Pose"]
        if cfg.get("use_local", True):
            parts.append("Crop")
        if cfg.get("use_global", True):
            parts.append("Cloud")
        enc = (
            "PointNeXt-S"
            if cfg.get("use_global", True)
            else ("PointNet" if cfg.get("use_local", True) else "MLP")
        )
        inp = " + ".join(parts)
    if cfg.get("use_clearance", False):
        inp += " + clearance"
    return enc, inp


class Permute:
    """Shuffle the point order with the sample's generator: FPS (fixed start index) then sub-samples the cloud
    differently per seed: the inference-time sampling stochasticity the OOD protocol averages over."""

    def __call__(self, points, seg, grasps, gen):
        perm = torch.randperm(points.shape[0], generator=gen)
        return points[perm], seg[perm], grasps


def split_metrics(
    labels: np.ndarray, logits: np.ndarray, threshold: float, scene_ids: np.ndarray, top_k: Sequence[int]
) -> dict[str, Any]:
    out: dict[str, Any] = {
        "n": int(labels.size),
        "positive_rate": float(labels.mean()) if labels.size else float("nan"),
        "auroc": auroc(labels, logits),
        **rates(labels, logits, threshold),
    }
    for k in top_k:
        out[f"top{k}"] = top_k_success(scene_ids, labels, logits, k)
    # Calibration of sigmoid(logit) as trained (class-weighted loss: an effective 50% prior), and after the
    # prior shift to this split's base rate (what a deployment that knows or estimates its base rate does).
    raw = calibration(labels, logits)
    shifted = calibration(labels, logits, prior_logit(out["positive_rate"]) if labels.size else 0.0)
    for name, cal in (("", raw), ("_prior", shifted)):
        out["ece" + name] = cal["ece"]
        out["brier" + name] = cal["brier"]
        out["nll" + name] = cal["nll"]
        out["mean_probability" + name] = cal["mean_probability"]
    out["reliability"] = raw["reliability"]
    out["reliability_prior"] = shifted["reliability"]
    return out


def mean_std(runs: list[dict[str, Any]]) -> dict[str, Any]:
    keys = [k for k, v in runs[0].items() if isinstance(v, float)]
    return {
        k: {"mean": float(np.nanmean([r[k] for r in runs])), "std": float(np.nanstd([r[k] for r in runs]))}
        for k in keys
    }


def evaluate_model(
    model_file: str | pathlib.Path,
    shards: Sequence[str | pathlib.Path],
    labels_dir: str | pathlib.Path | None = None,
    seeds: int = 3,
    top_k: Sequence[int] = (1, 5),
    max_samples: int = 0,
    rotation: bool = True,
    rotation_split: str | None = None,
    yaws_deg: Sequence[float] = (0, 30, 90, 180),
    canonicalize: bool | None = None,
    robustness: bool = True,
    batch_size: int = 64,
    device: str = "auto",
    seed: int = 0,
    progress: bool = False,
) -> dict[str, Any]:
    """Evaluate one trained model file on labelled shards grouped by their ``split`` attribute."""
    dev = resolve_device(device)
    model, pre, meta = load_model_file(model_file, map_location=str(dev))
    model.to(dev)
    if canonicalize is not None:
        cfg = make_config(meta["family"], meta["model_config"])
        pre = build_preprocessor(meta["family"], cfg, canonicalize=canonicalize)
    threshold = float(meta["threshold"])
    shards_by_split: dict[str, list] = {}
    for shard in shards:
        shards_by_split.setdefault(io.read_shard_header(shard).split, []).append(shard)
    by_split: dict[str, list[Sample]] = {}
    for split, split_shards in shards_by_split.items():
        pool = collect_pool(split_shards, labels_dir)
        if max_samples:  # a natural-rate draw (mofeas.data.subsets), as the paper's 50k per split
            pool = make_subset(pool, "natural", max_samples, seed, allow_smaller=True)
        by_split[split] = samples_from_pool(pool)
    result: dict[str, Any] = {
        "model": str(model_file),
        "family": meta["family"],
        "threshold": threshold,
        "canonicalize": bool(pre.canonicalize),
        "train_set": meta.get("settings", {}).get("subset", ""),
        "encoder_and_inputs": list(encoder_and_inputs(meta["family"], meta.get("model_config"))),
        "splits": {},
        "roc": {},
    }

    def run(samples: list[Sample], transform=None, changes=False, tseed: int = 0):
        ds = GraspDataset(samples, pre, transform=transform, transform_changes_points=changes, seed=tseed)
        logits, labels = predict(model, ds, batch_size, dev, progress=progress)
        scene_ids = np.array([f"{s.shard}/{s.scene}" for s in samples])
        return logits, labels, scene_ids

    for split, samples in sorted(by_split.items()):
        if split in OOD_SPLITS:
            runs = []
            for s in range(seeds):
                logits, labels, sids = run(samples, Permute(), True, seed + s)
                runs.append(split_metrics(labels, logits, threshold, sids, top_k))
            result["splits"][split] = {"seeds": runs, **mean_std(runs), "ood": True}
        else:
            logits, labels, sids = run(samples)
            result["splits"][split] = split_metrics(labels, logits, threshold, sids, top_k)
            fpr, tpr = roc_curve(labels, logits)
            result["roc"][split] = {"fpr": fpr.tolist(), "tpr": tpr.tolist()}

    probe = rotation_split or next((s for s in ("novel", "similar", "seen") if s in by_split), None)
    if probe is None and by_split:
        probe = sorted(by_split)[0]
    if rotation and probe is not None:
        result["rotation"] = {"split": probe, "auroc": {}}
        for yaw in yaws_deg:
            logits, labels, _ = run(by_split[probe], FixedYaw(yaw))
            result["rotation"]["auroc"][str(yaw)] = auroc(labels, logits)
    if robustness and probe is not None:
        result["robustness"] = {"split": probe, "auroc": {}}
        for name, tr, changes in [
            ("jitter_5mm", Jitter(0.005), False),
            ("jitter_10mm", Jitter(0.010), False),
            ("dropout_20", Dropout(0.2), True),
            ("dropout_50", Dropout(0.5), True),
        ]:
            logits, labels, _ = run(by_split[probe], tr, changes, seed)
            result["robustness"]["auroc"][name] = auroc(labels, logits)
    return result


def _fmt(v: Any, pct: bool = False) -> str:
    if isinstance(v, dict):
        m, s = v["mean"], v["std"]
        return f"{100 * m:.1f} ± {100 * s:.1f}" if pct else f"{m:.3f} ± {s:.3f}"
    if v is None or (isinstance(v, float) and np.isnan(v)):
        return "–"
    return f"{100 * v:.1f}" if pct else f"{v:.3f}"


def _per_split_table(pairs, columns: list[str], cells) -> list[str]:
    """Markdown rows ``| model | split | cells(split metrics)... |`` after a blank line (none without pairs)."""
    if not pairs:
        return []
    out = ["", "| Model | " + " | ".join(columns) + " |", "|---|" + "---|" * len(columns)]
    for r, split in pairs:
        row = [display_name(r["family"]), split] + cells(r["splits"][split])
        out.append("| " + " | ".join(row) + " |")
    return out


def table1_markdown(results: Sequence[dict[str, Any]], train_set: str = "") -> str:
    """Paper Table 1 layout: AUROC on Seen/Similar/Novel, TPR/TNR on Novel; then OOD, calibration, rotation and
    robustness tables where present."""
    lines = [
        "| Model | Encoder (Architecture) | Input | Train. set | Seen | Similar | Novel "
        "| TPR (%) | TNR (%) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        enc, inp = r.get("encoder_and_inputs") or ENCODERS.get(r["family"], ("", ""))
        sp = r["splits"]
        novel = sp.get("novel", {})
        cells = [display_name(r["family"]), enc, inp, r.get("train_set") or train_set]
        cells += [_fmt(sp.get(s, {}).get("auroc")) for s in TABLE1_SPLITS]
        cells += [_fmt(novel.get("tpr"), True), _fmt(novel.get("tnr"), True)]
        lines.append("| " + " | ".join(cells) + " |")
    lines += _per_split_table(
        [(r, s) for r in results for s in OOD_SPLITS if s in r["splits"]],
        ["Setting", "AUROC", "TPR (%)", "TNR (%)", "Top-5 (%)"],
        lambda d: [
            _fmt(d.get("auroc")),
            _fmt(d.get("tpr"), True),
            _fmt(d.get("tnr"), True),
            _fmt(d.get("top5"), True),
        ],
    )
    lines += _per_split_table(
        [(r, s) for r in results for s in sorted(r["splits"]) if "ece" in r["splits"][s]],
        [
            "Split",
            "Positive rate (%)",
            "Mean p (%)",
            "ECE",
            "Brier",
            "ECE, prior-shifted",
            "Brier, prior-shifted",
        ],
        lambda d: [
            _fmt(d.get("positive_rate"), True),
            _fmt(d.get("mean_probability"), True),
            _fmt(d.get("ece")),
            _fmt(d.get("brier")),
            _fmt(d.get("ece_prior")),
            _fmt(d.get("brier_prior")),
        ],
    )
    rot = [r for r in results if "rotation" in r]
    if rot:
        yaws = list(rot[0]["rotation"]["auroc"].keys())
        lines += [
            "",
            "| Model | canonicalised | " + " | ".join(f"{y}°" for y in yaws) + " |",
            "|---|---|" + "---|" * len(yaws),
        ]
        for r in rot:
            lines.append(
                f"| {display_name(r['family'])} | {'yes' if r['canonicalize'] else 'no'} | "
                + " | ".join(_fmt(r["rotation"]["auroc"][y]) for y in yaws)
                + " |"
            )
    rob = [r for r in results if "robustness" in r]
    if rob:
        names = list(rob[0]["robustness"]["auroc"].keys())
        lines += ["", "| Model | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
        for r in rob:
            lines.append(
                f"| {display_name(r['family'])} | "
                + " | ".join(_fmt(r["robustness"]["auroc"][n]) for n in names)
                + " |"
            )
    baseline = next((r for r in results if r.get("family") == "baseline"), None)
    if baseline is not None and any(r.get("family") != "baseline" for r in results):
        from mofeas.models.baseline import margins

        lines += margins(results, baseline)
    return "\n".join(lines) + "\n"


def plot_roc(results: Sequence[dict[str, Any]], path: str | pathlib.Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    splits = sorted({s for r in results for s in r["roc"]})
    fig, axes = plt.subplots(1, max(1, len(splits)), figsize=(4 * max(1, len(splits)), 4), squeeze=False)
    for ax, split in zip(axes[0], splits):
        for r in results:
            if split in r["roc"]:
                roc = r["roc"][split]
                ax.plot(
                    roc["fpr"],
                    roc["tpr"],
                    label=f"{display_name(r['family'])} (AUROC {r['splits'][split]['auroc']:.3f})",
                )
        _finish_panel(ax, split, "false-positive rate", "true-positive rate", "lower right", 8)
    _save(fig, path)


def _finish_panel(ax, title: str, xlabel: str, ylabel: str, legend_loc: str, fontsize: int) -> None:
    """A unit-square panel (both axes are rates in [0, 1]): equal aspect, at most 6 ticks an axis, a legend."""
    from matplotlib.ticker import MaxNLocator

    ax.plot([0, 1], [0, 1], "k:", lw=0.8, label="chance / perfect calibration")
    ax.set_xlim(0.0, 1.0)
    ax.set_ylim(0.0, 1.0)
    ax.set_aspect("equal")
    ax.xaxis.set_major_locator(MaxNLocator(5))
    ax.yaxis.set_major_locator(MaxNLocator(5))
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend(loc=legend_loc, fontsize=fontsize)


def _save(fig, path) -> None:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_reliability(results: Sequence[dict[str, Any]], path: str | pathlib.Path) -> None:
    """Reliability diagrams per split: positive rate against mean p per bin, as trained and prior-shifted
    (OOD splits: their first seed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def bins_of(r, split, key):
        d = r["splits"][split]
        return d["seeds"][0].get(key, []) if "seeds" in d else d.get(key, [])

    splits = sorted({s for r in results for s in r["splits"]})
    fig, axes = plt.subplots(1, max(1, len(splits)), figsize=(4 * max(1, len(splits)), 4), squeeze=False)
    for ax, split in zip(axes[0], splits):
        for r in results:
            if split not in r["splits"]:
                continue
            name = display_name(r["family"])
            for key, style, tag in (
                ("reliability", "-o", "as trained"),
                ("reliability_prior", "--s", "prior-shifted"),
            ):
                table = bins_of(r, split, key)
                if table:
                    ax.plot(
                        [b["mean_probability"] for b in table],
                        [b["positive_rate"] for b in table],
                        style,
                        ms=3,
                        label=f"{name}, {tag}",
                    )
        _finish_panel(ax, split, "mean predicted p (bin)", "positive rate (bin)", "upper left", 7)
    _save(fig, path)


def write_report(results: Sequence[dict[str, Any]], out_dir: str | pathlib.Path) -> dict[str, str]:
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "json": str(out / "results.json"),
        "markdown": str(out / "table1.md"),
        "roc": str(out / "roc.png"),
        "reliability": str(out / "reliability.png"),
    }
    pathlib.Path(paths["json"]).write_text(json.dumps(list(results), indent=2))
    pathlib.Path(paths["markdown"]).write_text(table1_markdown(results))
    plot_roc(results, paths["roc"])
    plot_reliability(results, paths["reliability"])
    return paths
