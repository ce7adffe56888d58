# SPDX-License-Identifier: Apache-2.0
"""`mofeas eval-cascade`: the tables' numbers recomputed independently from the labeller's verdicts and
the exported model's Python scores."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from mofeas import cascade as mc

if not mc.HAVE_CASCADE:
    pytest.skip("mofeas._core was built without libtorch: no cascade to evaluate", allow_module_level=True)

import mofeas
from mofeas import io
from mofeas.cascade_eval.replay import time_to_first
from mofeas.models.dataset import grasp_segmentation, table_to_base
from toys.data import write_toy_shard
from toys.models import export_untrained, load_scripted


def test_time_to_first():
    feasible = np.array([False, True, False, True])
    seconds = np.array([1.0, 2.0, 4.0, 8.0])
    assert time_to_first(np.array([2, 0, 3, 1]), feasible, seconds) == (13.0, True)
    assert time_to_first(np.array([0, 2]), feasible, seconds) == (5.0, False)


def test_eval_cascade_cli_tables_match_an_independent_recount(tmp_path):
    from mofeas.cli import main

    shard = write_toy_shard(
        tmp_path / "novel.h5", scenes=2, seed=41, split="novel", grasps_per_object=5, reachable_grasps=2
    )
    per_scene = 2 * 5 + 2
    (tmp_path / "novel.labels.h5").unlink()  # toy labels carry no timings: eval-cascade labels it itself
    model = export_untrained("nnet", tmp_path / "nnet.ts", seed=2)
    args = [
        "eval-cascade",
        "--models",
        str(model),
        "--shards",
        str(shard),
        "--out",
        str(tmp_path / "ev"),
        "--max-iterations",
        "300",
        "--latency-samples",
        "4",
        "--random-scans",
        "5",
        "--no-progress",
        "--threads",
        "1",
        "--threshold",
        "0.05",
    ]
    assert main(args) == 0
    report = json.loads((tmp_path / "ev" / "results.json").read_text())
    assert (tmp_path / "ev" / "latency_hist.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = (tmp_path / "ev" / "tables.md").read_text()
    assert "## Table 2" in table and "## Table 6" in table and "## Table 7" in table
    # Table 2: mean, median and p95 for the planner's feasible and infeasible calls and the classifier
    assert table.count("(p95)") == 3

    # Independent recount: labeller verdicts (same seeds) and the Python module's logits.
    settings = mofeas.LabelSettings()
    settings.planner.max_iterations = 300
    module = load_scripted(model)
    feasible, logits = [], []
    for key, sc in sorted(io.read_shard(shard).scenes.items()):
        out = mofeas.label(
            sc.points,
            sc.object_ids,
            sc.grasps,
            sc.robot_base_pose,
            table_plane=sc.table_plane,
            seed=0,
            shard_name=shard.name,
            scene_key=key,
            settings=settings,
        )
        feasible.append(out.feasible)
        pts, g = table_to_base(sc.points, sc.grasps, sc.robot_base_pose)
        ids = torch.from_numpy(sc.object_ids.astype(np.int64))
        lg = np.zeros(len(g), np.float32)
        for obj in np.unique(g[:, 16]):
            sel = g[:, 16] == obj
            with torch.no_grad():
                lg[sel] = module(
                    torch.from_numpy(pts), grasp_segmentation(ids, int(obj)), torch.from_numpy(g[sel])
                ).numpy()
        logits.append(lg)
    feasible, logits = np.concatenate(feasible), np.concatenate(logits)
    m = report["models"][0]
    pre = m["prefilter"]
    assert report["candidates"] == len(feasible) == pre["baseline"]["planner_calls"]
    assert report["feasible_rate"] == pytest.approx(feasible.mean())
    assert pre["tau"] == pytest.approx(0.05)
    assert pre["prefilter"]["planner_calls"] == int((logits >= 0.05).sum())
    assert feasible.any(), "the fixture needs feasible grasps for the retained / ceiling checks"
    assert pre["prefilter"]["feasible_retained"] == pytest.approx(
        feasible[logits >= 0.05].sum() / feasible.sum()
    )
    assert pre["prefilter"]["planner_seconds"] <= pre["baseline"]["planner_seconds"]
    assert m["batch1_latency"]["n"] == 4 and m["batch1_latency"]["mean"] > 0
    r = m["ranking"]
    scene_feasible = [f.any() for f in np.split(feasible, [per_scene])]
    assert r["queries"] == sum(scene_feasible)
    assert r["queries"] > 0
    # Top-1: the best-scored grasp of each scene with a feasible grasp.
    tops = [
        bool(f[np.argmax(lg)])
        for f, lg in zip(np.split(feasible, [per_scene]), np.split(logits, [per_scene]))
        if f.any()
    ]
    assert r["top1_accuracy"] == pytest.approx(np.mean(tops))
    # The perfect-classifier ceiling keeps exactly the feasible grasps, and no threshold does better.
    assert pre["perfect"]["planner_calls"] == int(feasible.sum())
    assert pre["perfect"]["planner_seconds"] <= pre["baseline"]["planner_seconds"]
    full_keep = [row for row in pre["sweep"] if row["feasible_retained"] == 1.0]
    assert all(row["speedup"] <= pre["perfect"]["speedup"] + 1e-9 for row in full_keep)
    assert "Perfect classifier (ceiling)" in table
    # The live run of the cascade makes exactly the replay's planner calls, with the stored verdicts.
    live = m["live"]
    assert live["scenes"] == 2 and live["scenes_with_the_replayed_calls"] == 2
    assert live["planner_calls"] == live["replayed_planner_calls"] > 0
    assert live["verdict_agreement"] == 1.0
    assert live["total_seconds"] >= live["planner_seconds"] + live["classifier_seconds"] - 1e-6
    assert "Live check" in table
