# SPDX-License-Identifier: Apache-2.0
"""Issue 16, item 7: the evaluation plots read without help: every panel has a legend, labelled axes, equal
aspect on the unit square and at most 6 ticks an axis (no overlapping labels)."""

from __future__ import annotations

import matplotlib  # noqa: F401  (a declared dependency)
import numpy as np
import pytest
from mofeas.models import evaluate


def _results():
    rng = np.random.default_rng(0)
    fpr = np.sort(rng.uniform(0, 1, 50))
    bins = [
        {"mean_probability": p, "positive_rate": min(1.0, p + 0.05), "count": 10}
        for p in np.linspace(0.05, 0.95, 10)
    ]
    split = {"auroc": 0.9, "reliability": bins, "reliability_prior": bins}
    return [
        {
            "family": family,
            "roc": {s: {"fpr": fpr, "tpr": np.sqrt(fpr)} for s in ("novel", "seen")},
            "splits": {"novel": dict(split), "seen": dict(split)},
        }
        for family in ("nnet", "conv3d")
    ]


@pytest.mark.parametrize("plot", ["plot_roc", "plot_reliability"])
def test_eval_panels_have_legends_labels_equal_aspect_and_few_ticks(plot, monkeypatch, tmp_path):
    figures = []
    monkeypatch.setattr(evaluate, "_save", lambda fig, path: figures.append(fig))
    getattr(evaluate, plot)(_results(), tmp_path / "x.png")
    (fig,) = figures
    axes = fig.axes
    assert len(axes) == 2
    for ax in axes:
        assert (
            ax.get_legend() is not None and len(ax.get_legend().get_texts()) >= 3
        )  # 2 models + the diagonal
        assert ax.get_xlabel() and ax.get_ylabel() and ax.get_title() in ("novel", "seen")
        assert ax.get_aspect() == 1.0
        assert ax.get_xlim() == (0.0, 1.0) and ax.get_ylim() == (0.0, 1.0)
        assert len(ax.get_xticks()) <= 6 and len(ax.get_yticks()) <= 6
