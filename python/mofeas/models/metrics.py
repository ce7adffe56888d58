# SPDX-License-Identifier: Apache-2.0
"""Binary classification metrics (numpy): AUROC, ROC curve, TPR/TNR, balanced accuracy, threshold tuning,
calibration (ECE, Brier, NLL, reliability bins)."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.stats import rankdata


def auroc(labels: np.ndarray, scores: np.ndarray) -> float:
    """Area under the ROC curve (Mann-Whitney U with tie correction); NaN when only one class is present."""
    labels = np.asarray(labels).astype(bool)
    scores = np.asarray(scores, dtype=np.float64)
    n_pos = int(labels.sum())
    n_neg = labels.size - n_pos
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    ranks = rankdata(scores)
    return float((ranks[labels].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def roc_curve(labels: np.ndarray, scores: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """False- and true-positive rates over all thresholds (descending score), starting at (0, 0)."""
    labels = np.asarray(labels).astype(bool)
    order = np.argsort(-np.asarray(scores, dtype=np.float64), kind="stable")
    s = np.asarray(scores, dtype=np.float64)[order]
    y = labels[order]
    distinct = np.r_[np.nonzero(np.diff(s))[0], y.size - 1]
    tps = np.cumsum(y)[distinct]
    fps = (distinct + 1) - tps
    tpr = np.r_[0.0, tps / max(1, y.sum())]
    fpr = np.r_[0.0, fps / max(1, (~y).sum())]
    return fpr, tpr


def rates(labels: np.ndarray, scores: np.ndarray, threshold: float) -> dict[str, float]:
    """TPR, TNR, balanced accuracy and accuracy of ``scores >= threshold``."""
    labels = np.asarray(labels).astype(bool)
    pred = np.asarray(scores) >= threshold
    pos = labels.sum()
    neg = (~labels).sum()
    tpr = float((pred & labels).sum() / pos) if pos else float("nan")
    tnr = float((~pred & ~labels).sum() / neg) if neg else float("nan")
    bacc = float(np.nanmean([tpr, tnr]))
    acc = float((pred == labels).mean()) if labels.size else float("nan")
    return {"tpr": tpr, "tnr": tnr, "balanced_accuracy": bacc, "accuracy": acc}


def best_threshold(labels: np.ndarray, scores: np.ndarray) -> float:
    """The logit threshold maximising balanced accuracy (midpoint between neighbouring distinct scores)."""
    labels = np.asarray(labels).astype(bool)
    scores = np.asarray(scores, dtype=np.float64)
    if labels.all() or (~labels).all() or scores.size == 0:
        return 0.0
    s = np.unique(scores)
    candidates = np.r_[s[0] - 1.0, (s[:-1] + s[1:]) / 2.0, s[-1] + 1.0]
    order = np.argsort(scores)
    ss = scores[order]
    yy = labels[order]
    # predicted positive: score >= c. Count positives/negatives below each candidate.
    pos_below = np.r_[0, np.cumsum(yy)]
    neg_below = np.r_[0, np.cumsum(~yy)]
    k = np.searchsorted(ss, candidates, side="left")
    tpr = 1.0 - pos_below[k] / yy.sum()
    tnr = neg_below[k] / (~yy).sum()
    bacc = 0.5 * (tpr + tnr)
    return float(candidates[int(np.argmax(bacc))])


def top_k_success(scene_ids: np.ndarray, labels: np.ndarray, scores: np.ndarray, k: int) -> float:
    """Fraction of scenes (with a feasible grasp) whose k best-scored grasps contain a feasible one."""
    scene_ids = np.asarray(scene_ids)
    hits = []
    for sid in np.unique(scene_ids):
        m = scene_ids == sid
        y = np.asarray(labels)[m].astype(bool)
        if not y.any():
            continue
        top = np.argsort(-np.asarray(scores)[m], kind="stable")[:k]
        hits.append(bool(y[top].any()))
    return float(np.mean(hits)) if hits else float("nan")


def calibration(
    labels: np.ndarray, logits: np.ndarray, logit_shift: float = 0.0, bins: int = 15
) -> dict[str, Any]:
    """How well ``p = sigmoid(logit + logit_shift)`` reads as a probability of feasibility.

    ``ece``: expected calibration error over ``bins`` equal-width bins of ``p`` (bin 0 closed on both sides,
    the others ``(lo, hi]``), the count-weighted mean of ``|positive rate - mean p|``; ``brier``: mean squared
    error of ``p``; ``nll``: mean binary cross-entropy (from the logits, so saturated scores stay finite);
    ``mean_probability`` against ``positive_rate``; ``reliability``: per non-empty bin, its count, mean ``p``
    and positive rate (for a reliability diagram). ``logit_shift = log(pi / (1 - pi))`` moves a model trained
    at an effective 50% prior (class-weighted loss) to the base rate ``pi``.
    """
    y = np.asarray(labels).astype(np.float64)
    z = np.asarray(logits, dtype=np.float64) + logit_shift
    if y.size == 0:
        nan = float("nan")
        return {
            "ece": nan,
            "brier": nan,
            "nll": nan,
            "mean_probability": nan,
            "positive_rate": nan,
            "reliability": [],
        }
    p = 1.0 / (1.0 + np.exp(-z))
    # log(1 + e^-z) for positives, log(1 + e^z) for negatives, without overflow
    nll = np.where(y > 0.5, np.logaddexp(0.0, -z), np.logaddexp(0.0, z))
    edges = np.linspace(0.0, 1.0, bins + 1)
    which = np.clip(np.searchsorted(edges, p, side="left") - 1, 0, bins - 1)
    ece = 0.0
    table = []
    for b in range(bins):
        m = which == b
        if not m.any():
            continue
        conf, freq = float(p[m].mean()), float(y[m].mean())
        ece += m.sum() / y.size * abs(freq - conf)
        table.append({"bin": b, "count": int(m.sum()), "mean_probability": conf, "positive_rate": freq})
    return {
        "ece": float(ece),
        "brier": float(np.mean((p - y) ** 2)),
        "nll": float(nll.mean()),
        "mean_probability": float(p.mean()),
        "positive_rate": float(y.mean()),
        "reliability": table,
    }


def prior_logit(rate: float) -> float:
    """``log(rate / (1 - rate))``: the logit shift to the base rate ``rate`` (0 outside (0, 1))."""
    return float(np.log(rate / (1.0 - rate))) if 0.0 < rate < 1.0 else 0.0
