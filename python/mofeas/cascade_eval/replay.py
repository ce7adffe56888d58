# SPDX-License-Identifier: Apache-2.0
"""Cascade evaluation, the replay: every candidate is labelled once (or its label and planner time read from
``mofeas label``'s files through :mod:`mofeas.io`), and each cascade mode is replayed on those verdicts and
times with the exported model's scores (:func:`replay_model`); :func:`live_check` runs the cascade itself
against the replay. The tables are drawn by :mod:`mofeas.cascade_eval.report`."""

from __future__ import annotations

import dataclasses
import pathlib
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from mofeas.io.labels import INVALID_INPUT_STAGE as INVALID_STAGE


@dataclasses.dataclass
class SceneData:
    shard: str
    key: str
    points: np.ndarray
    object_ids: np.ndarray
    base_pose: np.ndarray
    table_plane: np.ndarray
    grasps: np.ndarray
    feasible: np.ndarray  # [G] bool
    failure_stage: np.ndarray  # [G]
    planner_seconds: np.ndarray  # [G]
    seeds: np.ndarray  # [G] uint64: the labeller's per-grasp seeds (a live cascade run reuses them)

    @property
    def valid(self) -> np.ndarray:
        return self.failure_stage != INVALID_STAGE


def load_or_label(
    shards: Sequence[pathlib.Path],
    labels_dir: pathlib.Path | None,
    settings,
    seed: int,
    threads: int,
    progress: bool = True,
) -> list[SceneData]:
    """Scenes with per-grasp verdicts and planner times: from ``<stem>.labels.h5`` + ``<stem>.timings.h5``
    (next to the shard or in ``labels_dir``) when both exist, else labelled here with the C++ labeller."""
    import mofeas
    from mofeas import io

    scenes: list[SceneData] = []
    for shard in shards:
        # read and validated by mofeas.io (a malformed shard is a named ShardError)
        raw = sorted(io.read_shard(shard).scenes.items())
        label_file = (labels_dir or shard.parent) / f"{shard.stem}.labels.h5"
        timings_file = label_file.with_name(f"{shard.stem}.timings.h5")
        labels = io.read_labels(label_file) if label_file.exists() and timings_file.exists() else None
        it = raw
        if progress:
            from tqdm import tqdm

            it = tqdm(
                raw, desc=f"label {shard.name}" if labels is None else f"read {shard.name}", leave=False
            )
        for key, sc in it:
            if labels is not None:
                sl = labels.scenes[key]
                if sl.stage_seconds is None:
                    raise ValueError(f"{label_file}: scene {key} has no timings in {timings_file}")
                feasible, stage, seconds = sl.feasible.astype(bool), sl.failure_stage, sl.stage_seconds.sum(1)
                seeds = sl.seed
            elif len(sc.grasps):
                out = mofeas.label(
                    sc.points,
                    sc.object_ids,
                    sc.grasps,
                    sc.robot_base_pose,
                    table_plane=sc.table_plane,
                    seed=seed,
                    shard_name=shard.name,
                    scene_key=key,
                    settings=settings,
                    threads=threads,
                )
                feasible, stage, seconds = out.feasible, out.failure_stage, out.stage_seconds.sum(1)
                seeds = out.seed
            else:
                feasible, stage, seconds = np.zeros(0, bool), np.zeros(0, np.uint8), np.zeros(0)
                seeds = np.zeros(0, np.uint64)
            scenes.append(
                SceneData(
                    shard=shard.name,
                    key=key,
                    points=sc.points,
                    object_ids=sc.object_ids,
                    base_pose=sc.robot_base_pose,
                    table_plane=sc.table_plane,
                    grasps=sc.grasps,
                    feasible=np.asarray(feasible, bool),
                    failure_stage=np.asarray(stage),
                    planner_seconds=np.asarray(seconds, np.float64),
                    seeds=np.asarray(seeds, np.uint64),
                )
            )
    return scenes


def latency_stats(x: np.ndarray) -> dict[str, float]:
    """Count, mean, median and 95th percentile of ``x`` (seconds); NaN when empty."""
    if len(x) == 0:
        return {"n": 0, "mean": float("nan"), "median": float("nan"), "p95": float("nan")}
    return {
        "n": int(len(x)),
        "mean": float(np.mean(x)),
        "median": float(np.median(x)),
        "p95": float(np.percentile(x, 95)),
    }


def time_to_first(order: np.ndarray, feasible: np.ndarray, seconds: np.ndarray) -> tuple[float, bool]:
    """Planner time spent verifying ``order`` until the first feasible (all of it if none)."""
    spent = 0.0
    for i in order:
        spent += seconds[i]
        if feasible[i]:
            return spent, True
    return spent, False


def score_scenes(cascade, scenes: Sequence[SceneData]) -> tuple[list[np.ndarray], list[float]]:
    """Logits per scene (C++ cascade, batched and amortised) and the wall time of each scene's scoring."""
    logits, seconds = [], []
    warm = next((sc for sc in scenes if sc.valid.any()), None)
    if warm is not None:  # untimed: TorchScript optimises a method on its first runs
        first = np.flatnonzero(warm.valid)[:1]
        cascade.score_scene(warm.points, warm.object_ids, warm.grasps[first], warm.base_pose)
    for sc in scenes:
        if not sc.valid.any():
            logits.append(np.full(len(sc.grasps), -np.inf, np.float32))
            seconds.append(0.0)
            continue
        t0 = time.perf_counter()
        out = np.full(len(sc.grasps), -np.inf, np.float32)
        out[sc.valid] = cascade.score_scene(sc.points, sc.object_ids, sc.grasps[sc.valid], sc.base_pose)
        seconds.append(time.perf_counter() - t0)
        logits.append(out)
    return logits, seconds


def batch1_latency(cascade, scenes: Sequence[SceneData], samples: int, seed: int) -> np.ndarray:
    """Per-query classifier latency at batch 1 (one scene + one grasp per call, encoding included)."""
    rng = np.random.default_rng(seed)
    pool = [(s, i) for s, sc in enumerate(scenes) for i in np.flatnonzero(sc.valid)]
    if not pool:
        return np.zeros(0)
    pick = rng.choice(len(pool), size=min(samples, len(pool)), replace=False)
    out = []
    # One untimed call: TorchScript optimises a method on its first runs.
    s0, i0 = pool[int(pick[0])]
    cascade.score_scene(
        scenes[s0].points, scenes[s0].object_ids, scenes[s0].grasps[i0 : i0 + 1], scenes[s0].base_pose
    )
    for p in pick:
        s, i = pool[int(p)]
        sc = scenes[s]
        t0 = time.perf_counter()
        cascade.score_scene(sc.points, sc.object_ids, sc.grasps[i : i + 1], sc.base_pose)
        out.append(time.perf_counter() - t0)
    return np.asarray(out)


def replay_model(
    model: str,
    scenes: Sequence[SceneData],
    tau: float | None,
    random_scans: int,
    latency_samples: int,
    seed: int,
    batch_size: int = 64,
) -> dict[str, Any]:
    """One exported model's rows of the tables, replayed on the scenes' stored verdicts and planner times:
    its batch-1 latency (Table 2), pre-filtering at ``tau`` against the baseline, a perfect classifier and a
    tau sweep (Table 6), and ranking against ``random_scans`` random orders (Table 7)."""
    from mofeas.cascade import Cascade

    cascade = Cascade(model, threshold=tau, batch_size=batch_size)
    tau_used = cascade.threshold
    logits, score_seconds = score_scenes(cascade, scenes)
    lat = batch1_latency(cascade, scenes, latency_samples, seed)
    valid = np.concatenate([sc.valid for sc in scenes])
    feas = np.concatenate([sc.feasible for sc in scenes])[valid]
    secs = np.concatenate([sc.planner_seconds for sc in scenes])[valid]
    lg = np.concatenate(logits)[valid]
    keep = lg >= tau_used
    base_time = float(secs.sum())
    pre_time = float(secs[keep].sum())
    classifier_total = float(np.sum(score_seconds))
    prefilter = {
        "tau": tau_used,
        "baseline": {
            "planner_calls": int(valid.sum()),
            "planner_seconds": base_time,
            "feasible_retained": 1.0,
        },
        "prefilter": {
            "planner_calls": int(keep.sum()),
            "planner_seconds": pre_time,
            "classifier_seconds": classifier_total,
            "speedup": base_time / pre_time if pre_time > 0 else float("inf"),
            "speedup_with_classifier": base_time / (pre_time + classifier_total)
            if pre_time + classifier_total > 0
            else float("inf"),
            "feasible_retained": float(feas[keep].sum() / max(1, feas.sum())),
        },
        "candidates": int(valid.sum()),
        "feasible_rate": float(feas.mean()) if len(feas) else float("nan"),
    }
    # The ceiling: a perfect classifier keeps exactly the feasible grasps. When the planner rejects infeasible
    # grasps about as fast as it verifies feasible ones, no classifier can beat base / feasible time.
    feasible_time = float(secs[feas].sum())
    prefilter["perfect"] = {
        "planner_calls": int(feas.sum()),
        "planner_seconds": feasible_time,
        "speedup": base_time / feasible_time if feasible_time > 0 else float("inf"),
        "feasible_retained": 1.0,
    }
    # A tau sweep (on the evaluation data itself: an upper bound, not a tuned deployment setting).
    sweep = []
    for q in np.linspace(0.0, 0.95, 20):
        t = float(np.quantile(lg, q)) if len(lg) else 0.0
        k = lg >= t
        pt = float(secs[k].sum())
        sweep.append(
            {
                "tau": t,
                "planner_calls": int(k.sum()),
                "speedup": base_time / pt if pt > 0 else float("inf"),
                "feasible_retained": float(feas[k].sum() / max(1, feas.sum())),
            }
        )
    prefilter["sweep"] = sweep

    rng = np.random.default_rng(seed)
    rand_t, rank_t, rank_tc, both_t, both_tc, perfect_t = [], [], [], [], [], []
    top1, both_found, n_q = 0, 0, 0
    for sc, lgs, cs in zip(scenes, logits, score_seconds):
        idx = np.flatnonzero(sc.valid)
        if len(idx) == 0 or not sc.feasible[idx].any():
            continue  # no feasible grasp: time to first feasible is undefined
        n_q += 1
        scans = [
            time_to_first(rng.permutation(idx), sc.feasible, sc.planner_seconds)[0]
            for _ in range(random_scans)
        ]
        rand_t.append(float(np.mean(scans)))
        perfect_t.append(float(sc.planner_seconds[idx][sc.feasible[idx]].mean()))  # a feasible grasp first
        ranked = idx[np.argsort(-lgs[idx], kind="stable")]
        t, _ = time_to_first(ranked, sc.feasible, sc.planner_seconds)
        rank_t.append(t)
        rank_tc.append(t + cs)
        top1 += int(sc.feasible[ranked[0]])
        kept = ranked[lgs[ranked] >= tau_used]
        tb, found = time_to_first(kept, sc.feasible, sc.planner_seconds)
        both_found += int(found)
        both_t.append(tb)
        both_tc.append(tb + cs)
    mean = lambda x: float(np.mean(x)) if x else float("nan")  # noqa: E731
    ranking = {
        "queries": n_q,
        "random_scan_seconds": mean(rand_t),
        "ranked_seconds": mean(rank_t),
        "ranked_with_classifier_seconds": mean(rank_tc),
        "speedup": mean(rand_t) / mean(rank_t) if rank_t and mean(rank_t) > 0 else float("nan"),
        "speedup_with_classifier": mean(rand_t) / mean(rank_tc)
        if rank_tc and mean(rank_tc) > 0
        else float("nan"),
        "top1_accuracy": top1 / n_q if n_q else float("nan"),
        "perfect_seconds": mean(perfect_t),
        "perfect_speedup": mean(rand_t) / mean(perfect_t)
        if perfect_t and mean(perfect_t) > 0
        else float("nan"),
        "both": {
            "seconds": mean(both_t),
            "with_classifier_seconds": mean(both_tc),
            "speedup": mean(rand_t) / mean(both_t) if both_t and mean(both_t) > 0 else float("nan"),
            "found_fraction": both_found / n_q if n_q else float("nan"),
        },
    }
    inf_mean = float(secs[~feas].mean()) if (~feas).any() else float("nan")
    return {
        "model": str(model),
        "family": cascade.info.family,
        "threshold": cascade.info.threshold,
        "batch1_latency": latency_stats(lat),
        "batch1_speedup_vs_infeasible_planner": inf_mean / float(np.mean(lat)) if len(lat) else float("nan"),
        "throughput_candidates_per_s": float(valid.sum() / classifier_total)
        if classifier_total > 0
        else float("nan"),
        "latency_samples_s": lat.tolist(),
        "prefilter": prefilter,
        "ranking": ranking,
    }


def live_check(
    model: str, scenes: Sequence[SceneData], tau: float | None, settings, batch_size: int = 64
) -> dict:
    """The tables replay stored verdicts and timings. This runs the cascade itself (``find_feasible``, mode
    ``both``, k = 1, the labeller's own per-grasp seeds) on every scene with a valid grasp and compares: the
    planner calls it makes against the replay's, its verdicts against the stored ones, and its measured
    planner, classifier and total times against the replayed planner time of the same calls."""
    from mofeas.cascade import Cascade

    cascade = Cascade(model, mode="both", threshold=tau, batch_size=batch_size, label_settings=settings)
    tau_used = cascade.threshold
    calls = replay_calls = scenes_matching = verdicts = verdicts_agree = n = 0
    planner = classifier = total = replay_seconds = 0.0
    for sc in scenes:
        idx = np.flatnonzero(sc.valid)
        if len(idx) == 0:
            continue
        n += 1
        r = cascade.find_feasible(
            sc.points,
            sc.object_ids,
            sc.grasps[idx],
            sc.base_pose,
            table_plane=sc.table_plane,
            k=1,
            seeds=[int(x) for x in sc.seeds[idx]],
        )
        st = r.stats
        calls += st.planner_calls
        planner += st.planner_seconds
        classifier += st.classifier_seconds
        total += st.total_seconds
        # the replay of the same rule: kept candidates by decreasing score until the first stored feasible
        lg = np.asarray(r.logits)
        ranked = np.argsort(-lg, kind="stable")
        kept = ranked[lg[ranked] >= tau_used]
        feas = sc.feasible[idx][kept]
        m = int(np.argmax(feas)) + 1 if feas.any() else len(kept)
        replay_calls += m
        replay_seconds += float(sc.planner_seconds[idx][kept[:m]].sum())
        scenes_matching += int(m == st.planner_calls)
        for c in r.calls:
            verdicts += 1
            verdicts_agree += int(bool(c.feasible) == bool(sc.feasible[idx][c.grasp_index]))
    return {
        "mode": "both",
        "k": 1,
        "tau": tau_used,
        "scenes": n,
        "planner_calls": calls,
        "replayed_planner_calls": replay_calls,
        "scenes_with_the_replayed_calls": scenes_matching,
        "verdicts": verdicts,
        "verdict_agreement": verdicts_agree / verdicts if verdicts else float("nan"),
        "planner_seconds": planner,
        "replayed_planner_seconds": replay_seconds,
        "classifier_seconds": classifier,
        "total_seconds": total,
    }


def evaluate(
    models: Sequence[str],
    shards: Sequence[pathlib.Path],
    out_dir: pathlib.Path,
    labels_dir: pathlib.Path | None = None,
    settings=None,
    tau: float | None = None,
    random_scans: int = 50,
    latency_samples: int = 50,
    seed: int = 0,
    threads: int = 2,
    progress: bool = True,
    live: bool = True,
) -> dict[str, Any]:
    """Everything: label (or read labels), score, the three tables, and (``live``) a run of the cascade
    itself against the tables' replay (:func:`live_check`); writes results.json, tables.md and
    latency_hist.png into ``out_dir`` (:func:`mofeas.cascade_eval.report.write_report`) and returns the
    report."""
    import mofeas
    from mofeas.cascade_eval.report import write_report

    settings = settings or mofeas.LabelSettings()
    scenes = load_or_label(shards, labels_dir, settings, seed, threads, progress)
    valid = np.concatenate([sc.valid for sc in scenes]) if scenes else np.zeros(0, bool)
    feas = np.concatenate([sc.feasible for sc in scenes])[valid] if scenes else np.zeros(0, bool)
    secs = np.concatenate([sc.planner_seconds for sc in scenes])[valid] if scenes else np.zeros(0)
    report: dict[str, Any] = {
        "shards": [str(s) for s in shards],
        "scenes": len(scenes),
        "candidates": int(valid.sum()),
        "feasible_rate": float(feas.mean()) if len(feas) else float("nan"),
        "max_iterations": int(settings.planner.max_iterations),
        "planner": {
            "feasible": latency_stats(secs[feas]),
            "infeasible": latency_stats(secs[~feas]),
            "all": latency_stats(secs),
        },
        "models": [replay_model(m, scenes, tau, random_scans, latency_samples, seed) for m in models],
    }
    if live:
        for m, entry in zip(models, report["models"]):
            entry["live"] = live_check(m, scenes, tau, settings)
    write_report(report, out_dir, secs[feas], secs[~feas])
    return report
