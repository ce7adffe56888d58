# SPDX-License-Identifier: Apache-2.0
"""Cascade evaluation, the report: the paper's Tables 2 (latency), 6 (pre-filtering) and 7 (ranking) as
Markdown, the latency histogram, and the files ``mofeas eval-cascade`` writes, from the report dict that
:func:`mofeas.cascade_eval.replay.evaluate` returns."""

from __future__ import annotations

import json
import os
import pathlib
from typing import Any

import numpy as np

from mofeas.names import display_name


def ms(x: float) -> str:
    return "n/a" if not np.isfinite(x) else (f"{1e3 * x:.1f} ms" if x < 1 else f"{x:.2f} s")


def markdown(report: dict[str, Any]) -> str:
    p = report["planner"]
    lines = [
        f"# Cascade evaluation ({report['candidates']} candidates, {100 * report['feasible_rate']:.1f}% feasible, "
        f"{report['scenes']} scenes; planner = mofeas labeller, {report['max_iterations']} RRT-Connect iterations)",
        "",
        "## Table 2: per-query decision time",
        "",
        "| Method | Variant | Latency / query | Speedup vs. infeasible planner |",
        "|---|---|---|---|",
    ]
    inf = p["infeasible"]["mean"]

    def latency(stats: dict[str, float]) -> str:
        return f"{ms(stats['mean'])} (mean), {ms(stats['median'])} (median), {ms(stats['p95'])} (p95)"

    lines.append(
        f"| Motion planner | Feasible grasp | {latency(p['feasible'])} | {inf / p['feasible']['mean']:.1f}x |"
    )
    lines.append(f"| Motion planner | Infeasible grasp | {latency(p['infeasible'])} | 1x (reference) |")
    for m in report["models"]:
        lines.append(
            f"| {display_name(m['family'])} | batch 1, CPU, preprocessing included | "
            f"{latency(m['batch1_latency'])} | {m['batch1_speedup_vs_infeasible_planner']:.1f}x |"
        )
    for m in report["models"]:
        f = m["prefilter"]
        b, q = f["baseline"], f["prefilter"]
        name = display_name(m["family"])
        lines += [
            "",
            f"## Table 6: pre-filtering with {name} (tau = {f['tau']:.3f}; {f['candidates']} candidates, "
            f"{100 * f['feasible_rate']:.1f}% feasible)",
            "",
            "| Configuration | Planner calls | Total planner time | Speedup | Feasible retained |",
            "|---|---|---|---|---|",
            f"| No pre-filter (baseline) | {b['planner_calls']:,} | {b['planner_seconds']:.1f} s | 1x | 100% |",
            f"| With pre-filter | {q['planner_calls']:,} | {q['planner_seconds']:.1f} s | **{q['speedup']:.1f}x** "
            f"({q['speedup_with_classifier']:.1f}x incl. {q['classifier_seconds']:.1f} s classifier) | "
            f"{100 * q['feasible_retained']:.1f}% |",
            f"| Perfect classifier (ceiling) | {f['perfect']['planner_calls']:,} | "
            f"{f['perfect']['planner_seconds']:.1f} s | {f['perfect']['speedup']:.1f}x | 100% |",
        ]
        r = m["ranking"]
        lines += [
            "",
            f"## Table 7: ranking with {name} ({r['queries']} scenes with a feasible grasp)",
            "",
            "| Configuration | Order | Time to first feasible | Speedup | Top-1 accuracy |",
            "|---|---|---|---|---|",
            f"| No ranking (baseline) | random scan | {ms(r['random_scan_seconds'])} | 1x | --- |",
            f"| With ranking | by score | **{ms(r['ranked_seconds'])}** ({ms(r['ranked_with_classifier_seconds'])} "
            f"incl. classifier) | **{r['speedup']:.1f}x** ({r['speedup_with_classifier']:.1f}x) | "
            f"{100 * r['top1_accuracy']:.1f}% |",
            f"| Pre-filter + ranking | by score, tau | {ms(r['both']['seconds'])} | {r['both']['speedup']:.1f}x | "
            f"found in {100 * r['both']['found_fraction']:.1f}% |",
            f"| Perfect classifier (ceiling) | feasible first | {ms(r['perfect_seconds'])} | "
            f"{r['perfect_speedup']:.1f}x | 100% |",
        ]
        if "live" in m:
            lv = m["live"]
            lines += [
                "",
                f"Live check: the cascade itself (`find_feasible`, pre-filter + ranking, k = 1, the labeller's seeds) "
                f"on {lv['scenes']} scenes made {lv['planner_calls']:,} planner calls (the tables' replay: "
                f"{lv['replayed_planner_calls']:,}; the same count in {lv['scenes_with_the_replayed_calls']} scenes), "
                f"with {100 * lv['verdict_agreement']:.1f}% of its verdicts equal to the stored ones. It spent "
                f"{lv['planner_seconds']:.2f} s planning (replayed: {lv['replayed_planner_seconds']:.2f} s), "
                f"{lv['classifier_seconds']:.2f} s scoring and {lv['total_seconds']:.2f} s in all.",
            ]
    return "\n".join(lines) + "\n"


def histogram(
    report: dict[str, Any], planner_feasible: np.ndarray, planner_infeasible: np.ndarray, path
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    fig, ax = plt.subplots(figsize=(7, 4))
    allv = np.concatenate(
        [
            planner_feasible,
            planner_infeasible,
            *[np.asarray(m["latency_samples_s"]) for m in report["models"]],
        ]
    )
    allv = allv[allv > 0]
    lo, hi = (allv.min(), allv.max()) if len(allv) else (1e-4, 1.0)
    bins = np.logspace(np.log10(lo * 0.8), np.log10(hi * 1.25), 40)
    ax.hist(planner_feasible, bins=bins, alpha=0.6, label=f"planner, feasible (n={len(planner_feasible)})")
    ax.hist(
        planner_infeasible, bins=bins, alpha=0.6, label=f"planner, infeasible (n={len(planner_infeasible)})"
    )
    for m in report["models"]:
        ax.hist(
            m["latency_samples_s"],
            bins=bins,
            alpha=0.6,
            histtype="step",
            linewidth=2,
            label=f"{display_name(m['family'])} batch 1",
        )
    ax.set_xscale("log")
    ax.yaxis.set_major_locator(MaxNLocator(6, integer=True))
    ax.set_xlabel("latency per query (s)")
    ax.set_ylabel("queries")
    ax.set_title("Per-query decision time (Table 2)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_report(
    report: dict[str, Any],
    out_dir: os.PathLike | str,
    planner_feasible: np.ndarray,
    planner_infeasible: np.ndarray,
) -> dict[str, pathlib.Path]:
    """Writes ``results.json`` (the report), ``tables.md`` (:func:`markdown`) and ``latency_hist.png``
    (:func:`histogram`, with the planner times of the feasible and infeasible candidates) into ``out_dir``;
    returns their paths."""
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {
        "json": out_dir / "results.json",
        "markdown": out_dir / "tables.md",
        "histogram": out_dir / "latency_hist.png",
    }
    paths["json"].write_text(json.dumps(report, indent=2))
    paths["markdown"].write_text(markdown(report))
    histogram(report, planner_feasible, planner_infeasible, paths["histogram"])
    return paths
