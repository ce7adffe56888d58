# SPDX-License-Identifier: Apache-2.0
"""The structured-family benchmark in one command (issue 14): generate every family and split, label it, audit it,
and write the label-mix table with the generation and labelling cost.

    python experiments/run_families.py --out out/families --scenes 30
    python experiments/run_families.py --out out/families --families shelf,bin --splits seen --scenes 4

Per family ``F``: shards in ``<out>/F/data/<split>/``, labels in ``<out>/F/labels/``, ``mofeas audit``'s report in
``<out>/F/audit/`` (the re-planned false-infeasible rate of the 10k budget at 10x and 100x included). Then
``<out>/families.md`` and ``<out>/families.json``: per family the label mix (positive rate, each failure stage's
share, the cause classes), the spurious target blocks, the false-infeasible rate, generation speed (scenes/min,
grasps/min) and labelling cost (labels/s/core, and the share of labelling time spent on path-stage failures, i.e.
planner exhaustion). Every step is resumable: finished shards and label files are kept, so a rerun only does what
is missing. A family that one run generated and labelled from scratch keeps those costs in ``<out>/F/cost.json``,
and a rerun with nothing left to do for it reports them; otherwise the timings of a resumed step cover only its new
work and are marked so. The models on these labels
(Table 1 per family, the OOD rows, the cascade tables) are ``experiments/run_families_models.py``'s, on the same
``--out``.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import shutil
import subprocess
import sys
import time

from mofeas.data.environments import FAMILIES as _ALL_FAMILIES

FAMILIES = tuple(f for f in _ALL_FAMILIES if f != "tabletop")
SPLITS = ("train", "seen", "similar", "novel")


def run(*cmd) -> None:
    cmd = [str(c) for c in cmd]
    print("$", " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True)


def _exhaustion_share(label_dir: pathlib.Path) -> float | None:
    """Share of the labelling seconds (timings files) spent on labels that failed at the path stage."""
    from mofeas import io

    total = path_fail = 0.0
    for p in sorted(label_dir.glob("*.labels.h5")):
        for sc in io.read_labels(p).scenes.values():
            if sc.stage_seconds is not None:
                per = sc.stage_seconds.sum(axis=1)
                total += float(per.sum())
                path_fail += float(per[sc.failure_stage == io.FAILURE_STAGES.index("path")].sum())
    return path_fail / total if total > 0 else None


def _mix(report: dict) -> dict:
    """Labels, stage counts and stage/cause counts over the audited splits (from ``mofeas audit``'s report)."""
    stages: dict[str, int] = {"none": 0}
    causes: dict[str, int] = {}
    labels = 0
    for entry in report["splits"].values():
        labels += entry["labels"]
        stages["none"] += entry["feasible"]
        for stage, mode in entry["failure_modes"].items():
            stages[stage] = stages.get(stage, 0) + mode["count"]
        for stage, by_cause in entry["causes"]["by_stage"].items():
            for cause, n in by_cause.items():
                causes[f"{stage}/{cause}"] = causes.get(f"{stage}/{cause}", 0) + n
    return {"labels": labels, "stages": stages, "causes": dict(sorted(causes.items(), key=lambda kv: -kv[1]))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="out/families")
    ap.add_argument("--families", default=",".join(FAMILIES))
    ap.add_argument("--splits", default=",".join(SPLITS))
    ap.add_argument("--scenes", type=int, default=30, help="scenes per family and split")
    ap.add_argument(
        "--train-scenes",
        type=int,
        default=None,
        help="scenes of each family's train split (default: --scenes); the model stage "
        "(run_families_models.py) draws its 5K-Bal subsets from them, which 30 scenes do not fill",
    )
    ap.add_argument("--preset", default="small", choices=["small", "full"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument(
        "--max-replans", type=int, default=40, help="path failures re-planned per split by the audit"
    )
    args = ap.parse_args()

    families = [f for f in args.families.split(",") if f]
    splits = [s for s in args.splits.split(",") if s]
    for f in families:
        if f not in FAMILIES:
            ap.error(f"--families: unknown family {f!r}; expected some of {', '.join(FAMILIES)}")
    for s in splits:
        if s not in SPLITS:
            ap.error(f"--splits: unknown split {s!r}; expected some of {', '.join(SPLITS)}")
    exe = pathlib.Path(sys.executable).parent
    mofeas = shutil.which("mofeas", path=str(exe)) or "mofeas"
    from mofeas import io
    from mofeas.data import synth

    out = pathlib.Path(args.out)
    results = {}
    for fam in families:
        root = out / fam
        data, labels, audit = root / "data", root / "labels", root / "audit"
        gen = {"scenes": 0, "grasps": 0, "seconds": 0.0, "resumed": 0}
        for split in splits:
            n = args.train_scenes if split == "train" and args.train_scenes is not None else args.scenes
            ids = synth.scene_ids_for(split, n, args.preset)
            t0 = time.perf_counter()
            made = synth.generate_split(
                split, ids, args.seed, data, args.preset, workers=args.threads, overrides={"env": fam}
            )
            new = [r for r in made if not r["skipped"]]
            gen["seconds"] += time.perf_counter() - t0 if new else 0.0
            gen["scenes"] += len(new)
            gen["grasps"] += sum(r["grasps"] for r in new)
            gen["resumed"] += len(made) - len(new)
        shards = sorted(str(p) for s in splits for p in (data / s).glob("scene_*.h5"))
        unlabelled = [s for s in shards if not io.label_file_path(s, labels).is_file()]
        t0 = time.perf_counter()
        run(mofeas, "label", *shards, "--out", labels, "--threads", args.threads, "--seed", args.seed)
        label_wall = time.perf_counter() - t0
        # a family resumed with nothing left to do keeps the costs of the run that did the work
        cost_file = root / "cost.json"
        if gen["scenes"] == 0 and not unlabelled and cost_file.is_file():
            kept = json.loads(cost_file.read_text())
            gen, label_wall = kept["generation"], kept["label_wall_s"]
        elif gen["resumed"] == 0 and len(unlabelled) == len(shards):
            cost_file.write_text(json.dumps({"generation": gen, "label_wall_s": label_wall}, indent=2))
        run(
            mofeas,
            "audit",
            *sorted(labels.glob("*.labels.h5")),
            "--shards",
            data,
            "--out",
            audit,
            "--max-replans",
            args.max_replans,
            "--threads",
            args.threads,
            "--no-progress",
        )
        report = json.loads((audit / "audit.json").read_text())
        results[fam] = {
            "generation": gen,
            "label_wall_s": label_wall,
            **_mix(report),
            "exhaustion_share": _exhaustion_share(labels),
            "audit": _audit_summary(report),
        }
    (out / "families.json").write_text(json.dumps(results, indent=2))
    md = render(results, args)
    (out / "families.md").write_text(md)
    print(md)
    return 0


def _audit_summary(report: dict) -> dict:
    """Over the audited splits: spurious target blocks and the re-planned path failures that flipped."""
    spurious = blamed = replanned = flipped100 = flipped10 = failures = 0
    for entry in report["splits"].values():
        tb = entry["target_blocks"]
        spurious += tb.get("spurious", 0)
        blamed += tb.get("target_blamed", 0)
        noise = entry["budget_noise"]
        failures += noise["path_failures"]
        replanned += noise["replanned"]
        for b in noise["factors"]:
            if b["factor"] == 10:
                flipped10 += b["flipped_to_feasible"]
            if b["factor"] == 100:
                flipped100 += b["flipped_to_feasible"]
    return {
        "spurious": spurious,
        "target_blamed": blamed,
        "path_failures": failures,
        "replanned": replanned,
        "flipped_x10": flipped10,
        "flipped_x100": flipped100,
    }


def render(results: dict, args) -> str:
    def pct(a, b):
        return "-" if not b else f"{100 * a / b:.1f}%"

    lines = [
        (
            f"Structured families: {args.scenes} scenes per split ({args.splits}), preset {args.preset}, seed "
            f"{args.seed}, {args.threads} threads (`experiments/run_families.py`)."
        ),
        "",
        (
            "| family | labels | positive | ik | pre-grasp ik | path | approach | spurious target | path re-planned "
            "at 100x: feasible | labels/s/core | exhaustion share | scenes/min | grasps/min |"
        ),
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for fam, r in results.items():
        n, st, a, g = r["labels"], r["stages"], r["audit"], r["generation"]
        lps = n / (r["label_wall_s"] * args.threads) if r["label_wall_s"] > 0 else 0.0
        minutes = g["seconds"] / 60
        resumed = " (resumed)" if g["resumed"] else ""
        lines.append(
            f"| {fam} | {n} | {pct(st['none'], n)} | {pct(st['ik'], n)} | {pct(st['pregrasp_ik'], n)} | "
            f"{pct(st['path'], n)} | {pct(st['approach_collision'], n)} | {pct(a['spurious'], n)} | "
            f"{a['flipped_x100']} of {a['replanned']} | {lps:.0f} | "
            f"{'-' if r['exhaustion_share'] is None else format(100 * r['exhaustion_share'], '.0f') + '%'} | "
            f"{g['scenes'] / minutes if minutes else 0:.1f}{resumed} | {g['grasps'] / minutes if minutes else 0:.0f} |"
        )
    lines += ["", "Causes (stage/cause: count):", ""]
    for fam, r in results.items():
        top = ", ".join(f"{k} {v}" for k, v in list(r["causes"].items())[:8])
        lines.append(f"- {fam}: {top}")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
