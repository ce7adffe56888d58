# SPDX-License-Identifier: Apache-2.0
"""Smoke tests of the measurement scripts under tools/ and experiments/ that no other test runs: every experiments/
script answers --help, and a script is run on a toy benchmark and its output checked for what must hold whatever
the model (a control row that cannot move)."""

from __future__ import annotations

import json
import math
import pathlib
import subprocess
import sys

import pytest
import torch  # noqa: F401  (a declared dependency)
from mofeas import labelling

REPO = pathlib.Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("script", sorted((REPO / "experiments").glob("*.py")), ids=lambda p: p.name)
def test_experiments_answer_help(script):
    """Every experiments/ script starts: its imports resolve and its options parse (--help, nothing runs)."""
    r = subprocess.run(
        [sys.executable, str(script), "--help"], capture_output=True, text=True, timeout=120, cwd=REPO
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.startswith(f"usage: {script.name}"), r.stdout[:200]


@pytest.mark.slow
def test_relabel_ablation_control_row_changes_no_label(tmp_path):
    """experiments/relabel_ablation.py relabels perturbed clouds with the settings the stored labels were made with; its
    yaw-0 row is the control: the same cloud relabelled gives the stored labels back."""
    from toys.data import write_toy_shard
    from toys.models import export_untrained

    shard = write_toy_shard(
        tmp_path / "data" / "toy.h5", scenes=2, seed=5, split="novel", grasps_per_object=4, reachable_grasps=4
    )
    labels = tmp_path / "labels"
    r = subprocess.run(
        [str(labelling.label_binary()), str(shard), "--out", str(labels), "--threads", "1", "--quiet"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode == 0, r.stderr
    model = export_untrained("nnet", tmp_path / "nnet.ts", seed=1)
    out = tmp_path / "relabel.json"
    r = subprocess.run(
        [
            sys.executable,
            str(REPO / "experiments" / "relabel_ablation.py"),
            "--model",
            str(model),
            "--shards",
            str(shard),
            "--labels",
            str(labels),
            "--yaw",
            "0",
            "30",
            "--jitter-mm",
            "5",
            "--threads",
            "1",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        check=False,
        timeout=600,
    )
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    rows = {(row["setting"], row["value"]): row for row in json.loads(out.read_text())["results"]}
    assert set(rows) == {("yaw", 0.0), ("yaw", 30.0), ("jitter_mm", 5.0)}
    control = rows[("yaw", 0.0)]
    assert control["grasps"] > 0 and control["labels_changed"] == 0.0
    stored, relabelled = control["auroc_stored_labels"], control["auroc_relabelled"]
    assert stored == relabelled or (math.isnan(stored) and math.isnan(relabelled))  # NaN: one class only
