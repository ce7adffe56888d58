# SPDX-License-Identifier: Apache-2.0
"""The model stage of the structured-family benchmark (issue 14): on the shards and labels that
``experiments/run_families.py`` wrote into ``--out``, train the three model families, evaluate them and the
non-learned baseline, and run the cascade tables, in one command.

    python experiments/run_families.py --out out/families --scenes 30           # first: shards + labels
    python experiments/run_families_models.py --out out/families --tabletop out/table1

Training sets (each a 5K-Bal draw, ``mofeas.data.subsets``' balanced rule: score >= ``--min-score``, half
feasible, half infeasible; a family that has too few grasps gives what it has, and the report says how many):

- ``<F>`` (one per structured family): that family's train split (its scenes of the Seen objects), as
  ``run_table1.py`` trains on the tabletop's train split; tested on the family's seen, similar and novel splits.
- ``tabletop``: the models of a ``run_table1.py`` run (``--tabletop``: its ``--out`` folder,
  ``runs/<model family>/model.pt``), tested on every structured family (out of distribution).
- ``pooled``: all families' train splits pooled, an equal share of the subset from each; tested on each family.
- ``lofo-<F>``: leave one family out: the other families' train splits pooled the same way; tested on ``F``.

Steps, each a ``mofeas`` command it prints (``subset`` is drawn here with ``mofeas.data.subsets``): draw the
subsets, ``mofeas train`` (``--keep-best``), ``mofeas eval`` (Table 1's metrics and calibration; the baseline row
on each family's own evaluation), ``mofeas export`` and ``mofeas eval-cascade`` of each family's own models on its
``--cascade-split`` (Tables 2, 6 and 7 with the perfect-classifier ceiling; wall-clock with the classifier's time;
the pre-filter at the best threshold that keeps >= 95% of the feasible grasps). Everything is resumable (a
finished subset, checkpoint, evaluation, export or cascade run is kept; delete ``<out>/models/subsets`` and
``runs`` to redraw with another ``--subset-size``) and seeded (``--seed``).

Output under ``<out>/models/``: ``pools/`` (links that give every family's shards distinct names),
``subsets/``, ``runs/<set>/<model family>/``, ``eval/<F>/<set>/`` (``mofeas eval``'s results.json and
table1.md), ``export/<F>/``, ``cascade/<F>/`` (``mofeas eval-cascade``'s results.json and tables.md) and
``steps.json`` (the seconds of every step that ran); then ``<out>/families_models.md`` and
``<out>/families_models.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import shutil
import subprocess
import sys
import time

import numpy as np
from mofeas.data.environments import FAMILIES as _ALL_FAMILIES

ENVS = tuple(f for f in _ALL_FAMILIES if f != "tabletop")  # run_families.FAMILIES
MODEL_FAMILIES = ("nnet", "conv3d", "ptx")  # run_table1.FAMILIES
#: epochs per model family: run_table1's documented run (docs/models.md)
DEFAULT_EPOCHS = {"nnet": 10, "conv3d": 8, "ptx": 6}
TEST_SPLITS = ("seen", "similar", "novel")
#: the pre-filter's retention target (docs/cascade.md: 9.1x at >= 95% of the feasible grasps retained)
RETAIN = 0.95
TARGET_SPEEDUP = 9.1


class Steps:
    """Numbered progress lines and the seconds of every step that ran (``steps.json``, kept across resumes)."""

    def __init__(self, path: pathlib.Path, total: int):
        self.path, self.total, self.done, self.t0 = path, total, 0, time.perf_counter()
        self.seconds = json.loads(path.read_text()) if path.exists() else {}

    def start(self, key: str, skip: bool) -> bool:
        self.done += 1
        state = "kept" if skip else "running"
        print(
            f"[{self.done}/{self.total}] {key}: {state} ({(time.perf_counter() - self.t0) / 60:.1f} min so far)",
            flush=True,
        )
        self._start = time.perf_counter()
        return not skip

    def finish(self, key: str, **extra) -> None:
        self.seconds[key] = {"seconds": round(time.perf_counter() - self._start, 2), **extra}
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.path.write_text(json.dumps(self.seconds, indent=2, sort_keys=True))


def run(cmd, env=None) -> None:
    cmd = [str(c) for c in cmd]
    print("$", " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True, env=env)


def parse_epochs(items: list[str]) -> dict[str, int]:
    epochs = dict(DEFAULT_EPOCHS)
    for item in items:
        fam, _, n = item.partition("=")
        if fam not in MODEL_FAMILIES or not n.isdigit() or int(n) < 1:
            raise SystemExit(
                f"--epochs {item!r}: expected FAMILY=N with FAMILY in {', '.join(MODEL_FAMILIES)}, N >= 1"
            )
        epochs[fam] = int(n)
    return epochs


def training_sets(envs: list[str], tabletop: pathlib.Path | None) -> dict[str, dict]:
    """Name -> {"envs": families trained on (None: the tabletop run's models), "tested_on": families}."""
    sets = {e: {"envs": [e], "tested_on": [e], "kind": "own"} for e in envs}
    if tabletop is not None:
        sets["tabletop"] = {"envs": None, "tested_on": list(envs), "kind": "tabletop"}
    if len(envs) > 1:
        sets["pooled"] = {"envs": list(envs), "tested_on": list(envs), "kind": "pooled"}
        for e in envs:
            sets[f"lofo-{e}"] = {"envs": [o for o in envs if o != e], "tested_on": [e], "kind": "lofo"}
    return sets


def link_pool(root: pathlib.Path, out: pathlib.Path, name: str, envs: list[str]) -> pathlib.Path:
    """``<root>/pools/<name>/{data,labels}``: the train shards and label files of ``envs``, each named
    ``<family>_<file name>`` (every family numbers its scenes alike, and a subset names its shards by file name).
    Hard links (``mofeas train`` resolves symbolic ones back to the shared names), copies across file systems;
    one that no longer is the file it mirrors (a relabelled shard) is made again."""
    pool = root / "pools" / name
    for sub in ("data", "labels"):
        (pool / sub).mkdir(parents=True, exist_ok=True)
    for env in envs:
        shards = sorted((out / env / "data" / "train").glob("scene_*.h5"))
        if not shards:
            raise SystemExit(
                f"{out / env / 'data' / 'train'}: no train shards; run experiments/run_families.py "
                f"--out {out} --families {env} (with the train split) first"
            )
        for shard in shards:
            label = out / env / "labels" / f"{shard.stem}.labels.h5"
            if not label.is_file():
                raise SystemExit(f"{shard}: no label file {label}; run experiments/run_families.py first")
            for target, link in (
                (shard, pool / "data" / f"{env}_{shard.name}"),
                (label, pool / "labels" / f"{env}_{label.name}"),
            ):
                if link.exists() and os.path.samefile(link, target):
                    continue
                if link.exists() or link.is_symlink():
                    link.unlink()
                try:
                    os.link(target, link)
                except OSError:
                    shutil.copyfile(target, link)
    return pool


def draw_subset(pool: pathlib.Path, envs: list[str], path: pathlib.Path, args) -> dict:
    """A balanced subset of ``--subset-size`` grasps, an equal share from each of ``envs``' pools (seeded),
    written as a ``mofeas subset`` file; returns its composition."""
    from mofeas.data import subsets
    from mofeas.data.shard_files import find_shards

    grasps = subsets.collect_pool(find_shards([pool / "data"]), pool / "labels")
    names = np.array(grasps.shard_names)[grasps.shard_index]
    share = args.subset_size // len(envs)
    parts, composition = [], {}
    for env in envs:
        rows = np.flatnonzero(np.char.startswith(names.astype(str), f"{env}_"))
        part = subsets.make_subset(
            grasps.take(rows), "balanced", share, args.seed, args.min_score, allow_smaller=True
        )
        parts.append(part)
        composition[env] = {
            "requested": share,
            "rows": len(part),
            "feasible": int(part.feasible.sum()),
            "pool": len(rows),
        }
    cols = {
        c: np.concatenate([getattr(p, c) for p in parts])
        for c in ("shard_index", "scene_key", "grasp_index", "feasible", "score", "failure_stage")
    }
    order = np.lexsort((cols["grasp_index"], cols["scene_key"], cols["shard_index"]))
    subset = subsets.GraspPool(
        grasps.shard_names, **{c: v[order] for c, v in cols.items()}, shard_paths=grasps.shard_paths
    )
    subsets.write_subset(path, subset, "balanced", args.seed, args.min_score)
    return composition


def subset_record(path: pathlib.Path) -> dict:
    import h5py

    with h5py.File(path, "r") as f:
        return {"size": int(f.attrs["size"]), "positive_rate": float(f.attrs["positive_rate"])}


def eval_done(folder: pathlib.Path, models: list[pathlib.Path], key: str = "model") -> bool:
    """Whether ``folder/results.json`` exists for exactly these models (a rerun with other models redoes it)."""
    res = folder / "results.json"
    if not res.is_file():
        return False
    data = json.loads(res.read_text())
    entries = data["models"] if isinstance(data, dict) else [r for r in data if r.get("family") != "baseline"]
    return sorted(str(r[key]) for r in entries) == sorted(str(m) for m in models)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="out/families", help="run_families.py's --out folder (read and written)")
    ap.add_argument(
        "--envs",
        default=None,
        help="structured families (run_families.py's --families; default: every one labelled in --out)",
    )
    ap.add_argument(
        "--families", default=",".join(MODEL_FAMILIES), help="model families, as run_table1.py's --families"
    )
    ap.add_argument(
        "--ood-families",
        default=None,
        help="model families trained and tested on the OOD sets (tabletop, pooled, leave-one-out; default: "
        'every one of --families; "": none, the own sets only): the OOD sets cost about twice the own sets',
    )
    ap.add_argument("--epochs", action="append", default=[], metavar="FAMILY=N", help="per model family")
    ap.add_argument(
        "--tabletop",
        default=None,
        help="a run_table1.py --out folder: its runs/<family>/model.pt give the trained-on-tabletop rows",
    )
    ap.add_argument("--subset-size", type=int, default=5000, help="grasps per training subset (5K-Bal)")
    ap.add_argument("--min-score", type=float, default=0.8, help="the balanced subsets' quality filter")
    ap.add_argument("--max-samples", type=int, default=2000, help="natural-rate test grasps per split")
    ap.add_argument("--seed", type=int, default=0, help="subset, training, test-draw and cascade seed")
    ap.add_argument("--threads", type=int, default=2, help="torch threads of training and evaluation")
    ap.add_argument(
        "--cascade-threads",
        type=int,
        default=1,
        help="threads of mofeas eval-cascade (1: the classifier on one core, as the stored planner times)",
    )
    ap.add_argument("--cascade-split", default="novel", choices=TEST_SPLITS)
    ap.add_argument("--no-cascade", action="store_true", help="skip export and eval-cascade")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="model config override passed to every `mofeas train` (e.g. use_clearance=false)",
    )
    args = ap.parse_args()

    out = pathlib.Path(args.out)
    root = out / "models"
    epochs = parse_epochs(args.epochs)
    fams = [f for f in args.families.split(",") if f]
    for f in fams:
        if f not in MODEL_FAMILIES:
            ap.error(f"--families: unknown model family {f!r}; expected some of {', '.join(MODEL_FAMILIES)}")
    ood = fams if args.ood_families is None else [f for f in args.ood_families.split(",") if f]
    for f in ood:
        if f not in fams:
            ap.error(f"--ood-families: {f!r} is not one of --families ({', '.join(fams)})")
    if args.envs is None:
        envs = [e for e in ENVS if any((out / e / "labels").glob("*.labels.h5"))]
        if not envs:
            ap.error(f"--out {out}: no labelled family; run experiments/run_families.py --out {out} first")
    else:
        envs = [e for e in args.envs.split(",") if e]
        for e in envs:
            if e not in ENVS:
                ap.error(f"--envs: unknown family {e!r}; expected some of {', '.join(ENVS)}")
    for e in envs:
        for split in ("train", *TEST_SPLITS):
            if not any((out / e / "data" / split).glob("scene_*.h5")):
                ap.error(f"{out / e / 'data' / split}: no shards; run experiments/run_families.py first")
    tabletop = pathlib.Path(args.tabletop) if args.tabletop else None
    if tabletop is not None:
        for f in ood:
            if not (tabletop / "runs" / f / "model.pt").is_file():
                ap.error(f"--tabletop {tabletop}: no {tabletop / 'runs' / f / 'model.pt'} (run_table1.py's)")

    exe = pathlib.Path(sys.executable).parent
    mofeas = shutil.which("mofeas", path=str(exe)) or "mofeas"
    env = {**os.environ, "OMP_NUM_THREADS": str(args.threads)}
    sets = training_sets(envs, tabletop)
    for d in sets.values():
        d["families"] = fams if d["kind"] == "own" else ood
    sets = {n: d for n, d in sets.items() if d["families"]}  # --ood-families "": the own sets only
    trained = [s for s, d in sets.items() if d["envs"] is not None]
    evals = [(e, s) for s, d in sets.items() for e in d["tested_on"]]
    total = sum(1 + len(sets[s]["families"]) for s in trained) + len(evals)
    if not args.no_cascade:
        total += len(envs) * (len(fams) + 1)
    steps = Steps(root / "steps.json", total)
    t0 = time.perf_counter()

    # 1. subsets and training
    set_info: dict[str, dict] = {}
    models: dict[str, list[pathlib.Path]] = {}
    skipped: dict[str, str] = {}
    for name, d in sets.items():
        if d["envs"] is None:
            models[name] = [tabletop / "runs" / f / "model.pt" for f in d["families"]]
            set_info[name] = {"kind": d["kind"], "source": str(tabletop)}
            continue
        pool = link_pool(root, out, name, d["envs"])
        subset = root / "subsets" / f"{name}_bal.h5"
        composition_file = subset.with_suffix(".json")
        if steps.start(f"subset {name}", subset.is_file() and composition_file.is_file()):
            print(
                f"  balanced subset of {args.subset_size} from {', '.join(d['envs'])} -> {subset}", flush=True
            )
            composition = draw_subset(pool, d["envs"], subset, args)
            composition_file.write_text(json.dumps(composition, indent=2))
            steps.finish(f"subset {name}")
        composition = json.loads(composition_file.read_text())
        record = subset_record(subset)
        set_info[name] = {
            "kind": d["kind"],
            "envs": d["envs"],
            "subset": str(subset),
            **record,
            "share": composition,
        }
        print(
            f"  {name}: {record['size']} grasps, {100 * record['positive_rate']:.1f}% feasible ("
            + ", ".join(f"{e} {c['rows']} of {c['requested']}" for e, c in composition.items())
            + ")",
            flush=True,
        )
        n_pos = round(record["size"] * record["positive_rate"])
        if record["size"] < 2 or n_pos in (0, record["size"]):
            skipped[name] = (
                f"subset {subset} has {record['size']} grasps, {n_pos} feasible: one class or none"
            )
            print(f"  skipping {name}: {skipped[name]}", flush=True)
            for _ in d["families"]:
                steps.start(f"train {name}", True)
            continue
        models[name] = []
        for f in d["families"]:
            run_dir = root / "runs" / name / f
            summary = run_dir / "summary.json"
            done = (
                summary.is_file()
                and (run_dir / "model.pt").is_file()
                and json.loads(summary.read_text())["settings"]["epochs"] == epochs[f]
            )
            if steps.start(f"train {name}/{f}", done):
                run(
                    [
                        mofeas,
                        "train",
                        pool / "data",
                        "--subset",
                        subset,
                        "--labels",
                        pool / "labels",
                        "--family",
                        f,
                        "--epochs",
                        epochs[f],
                        "--seed",
                        args.seed,
                        "--keep-best",
                        "--out",
                        run_dir,
                        "--no-progress",
                        *[a for kv in args.set for a in ("--set", kv)],
                    ],
                    env,
                )
                steps.finish(f"train {name}/{f}", grasps=record["size"], epochs=epochs[f])
            models[name].append(run_dir / "model.pt")
        set_info[name]["runs"] = {
            f: {
                k: json.loads((root / "runs" / name / f / "summary.json").read_text()).get(k)
                for k in ("selected_epoch", "num_train", "num_val", "threshold", "val_metrics", "parameters")
            }
            for f in d["families"]
        }

    # 2. evaluation: each set on the families it is tested on; the baseline with each family's own models
    results: dict[str, dict[str, list]] = {}
    for e, name in evals:
        if name in skipped:
            steps.start(f"eval {e}/{name}", True)
            continue
        folder = root / "eval" / e / name
        shards = [p for s in TEST_SPLITS for p in sorted((out / e / "data" / s).glob("scene_*.h5"))]
        if steps.start(f"eval {e}/{name}", eval_done(folder, models[name])):
            run(
                [
                    mofeas,
                    "eval",
                    "--models",
                    *models[name],
                    "--shards",
                    *shards,
                    "--labels",
                    out / e / "labels",
                    "--out",
                    folder,
                    "--max-samples",
                    args.max_samples,
                    "--seed",
                    args.seed,
                    "--no-rotation",
                    "--no-robustness",
                    *([] if sets[name]["kind"] == "own" else ["--no-baseline"]),
                ],
                env,
            )
            steps.finish(f"eval {e}/{name}", models=len(models[name]))
        results.setdefault(e, {})[name] = json.loads((folder / "results.json").read_text())

    # 3. the cascade: each family's own models, exported, on its --cascade-split
    cascade: dict[str, dict] = {}
    if not args.no_cascade:
        for e in envs:
            if e in skipped:
                for _ in range(len(fams) + 1):
                    steps.start(f"cascade {e}", True)
                continue
            shards = sorted((out / e / "data" / args.cascade_split).glob("scene_*.h5"))
            exported = []
            for f, model in zip(fams, models[e]):
                ts = root / "export" / e / f"{f}.ts"
                fresh = ts.is_file() and ts.stat().st_mtime >= model.stat().st_mtime
                if steps.start(f"export {e}/{f}", fresh):
                    ts.parent.mkdir(parents=True, exist_ok=True)
                    run([mofeas, "export", model, "--out", ts, "--check-shard", shards[0]], env)
                    steps.finish(f"export {e}/{f}")
                exported.append(ts)
            folder = root / "cascade" / e
            if steps.start(f"cascade {e}", eval_done(folder, exported)):
                run(
                    [
                        mofeas,
                        "eval-cascade",
                        "--models",
                        *exported,
                        "--shards",
                        *shards,
                        "--labels",
                        out / e / "labels",
                        "--out",
                        folder,
                        "--threads",
                        args.cascade_threads,
                        "--seed",
                        args.seed,
                        "--no-progress",
                    ],
                    {**os.environ, "OMP_NUM_THREADS": str(args.cascade_threads)},
                )
                steps.finish(f"cascade {e}")
            cascade[e] = cascade_summary(json.loads((folder / "results.json").read_text()))
            cascade[e]["tables"] = str(folder / "tables.md")

    report = {
        "settings": {
            "out": str(out),
            "envs": envs,
            "families": fams,
            "ood_families": ood,
            "epochs": {f: epochs[f] for f in fams},
            "subset_size": args.subset_size,
            "min_score": args.min_score,
            "max_samples": args.max_samples,
            "seed": args.seed,
            "threads": args.threads,
            "cascade_threads": args.cascade_threads,
            "cascade_split": None if args.no_cascade else args.cascade_split,
            "set": args.set,
            "tabletop": str(tabletop) if tabletop else None,
        },
        "training_sets": set_info,
        "skipped": skipped,
        "table1": table1_cells(results, sets),
        "cascade": cascade,
        "steps": steps.seconds,
    }
    (out / "families_models.json").write_text(json.dumps(report, indent=2))
    md = render(report)
    (out / "families_models.md").write_text(md)
    print(md)
    print(f"done in {(time.perf_counter() - t0) / 60:.1f} min: {out / 'families_models.md'}")
    return 0


def table1_cells(results: dict[str, dict[str, list]], sets: dict[str, dict]) -> dict:
    """family -> set -> model family -> the split metrics of ``mofeas eval`` that Table 1 shows."""
    keys = ("n", "positive_rate", "auroc", "tpr", "tnr", "balanced_accuracy", "top1", "top5", "ece", "brier")
    cells: dict = {}
    for e, by_set in results.items():
        for name, entries in by_set.items():
            for r in entries:
                cells.setdefault(e, {}).setdefault(name, {})[r["family"]] = {
                    "model": r["model"],
                    "threshold": r["threshold"],
                    "eval": sets[name]["kind"],
                    "splits": {
                        s: {k: r["splits"][s].get(k) for k in keys} for s in TEST_SPLITS if s in r["splits"]
                    },
                }
    return cells


def best_prefilter(m: dict, retain: float = RETAIN) -> dict | None:
    """Of the model's frozen threshold and ``mofeas eval-cascade``'s tau sweep, the threshold with the largest
    planner-time speedup that keeps >= ``retain`` of the feasible grasps, with its wall-clock speedup (all of
    the classifier's scoring time added to the planner's); None if none keeps that many."""
    f = m["prefilter"]
    base, clf = f["baseline"]["planner_seconds"], f["prefilter"]["classifier_seconds"]
    at_tau = {"tau": f["tau"], "source": "model threshold", **f["prefilter"]}
    points = [at_tau] + [{"source": "sweep", **p} for p in f["sweep"]]
    ok = [p for p in points if p["feasible_retained"] >= retain and np.isfinite(p["speedup"])]
    if not ok:
        return None
    p = max(ok, key=lambda p: (p["speedup"], p["feasible_retained"]))
    planner = base / p["speedup"]
    return {
        "tau": p["tau"],
        "source": p["source"],
        "planner_calls": p["planner_calls"],
        "speedup": p["speedup"],
        "feasible_retained": p["feasible_retained"],
        "speedup_with_classifier": base / (planner + clf) if planner + clf > 0 else float("inf"),
    }


def cascade_summary(report: dict) -> dict:
    """Per model: Table 6 at the model's threshold and at the best threshold that keeps >= 95% (planner time,
    and wall clock with the classifier), the perfect-classifier ceiling, Table 7's ranking, Table 2's latencies."""
    p = report["planner"]
    out = {
        "candidates": report["candidates"],
        "scenes": report["scenes"],
        "feasible_rate": report["feasible_rate"],
        "planner_feasible_mean_s": p["feasible"]["mean"],
        "planner_infeasible_mean_s": p["infeasible"]["mean"],
        "planner_all_seconds": report["models"][0]["prefilter"]["baseline"]["planner_seconds"]
        if report["models"]
        else 0.0,
        "models": {},
    }
    for m in report["models"]:
        f, r = m["prefilter"], m["ranking"]
        out["models"][m["family"]] = {
            "batch1_mean_s": m["batch1_latency"]["mean"],
            "classifier_seconds": f["prefilter"]["classifier_seconds"],
            "at_threshold": {
                "tau": f["tau"],
                "speedup": f["prefilter"]["speedup"],
                "speedup_with_classifier": f["prefilter"]["speedup_with_classifier"],
                "feasible_retained": f["prefilter"]["feasible_retained"],
            },
            "best_at_95": best_prefilter(m),
            "perfect_speedup": f["perfect"]["speedup"],
            "ranking": {
                "speedup": r["speedup"],
                "speedup_with_classifier": r["speedup_with_classifier"],
                "top1": r["top1_accuracy"],
                "perfect_speedup": r["perfect_speedup"],
                "queries": r["queries"],
            },
        }
    return out


def render(report: dict) -> str:
    from mofeas.cascade_eval.report import ms
    from mofeas.names import display_name

    st, t1 = report["settings"], report["table1"]
    envs, fams = st["envs"], st["families"]
    sets = report["training_sets"]

    def num(v, pct=False):
        if v is None or (isinstance(v, float) and not np.isfinite(v)):
            return "–"
        return f"{100 * v:.1f}" if pct else f"{v:.3f}"

    def x(v):
        return "–" if v is None or not np.isfinite(v) else f"{v:.2f}x"

    def triple(e, name, fam):
        cell = t1.get(e, {}).get(name, {}).get(fam)
        if cell is None:
            return "–"
        return " / ".join(num(cell["splits"].get(s, {}).get("auroc")) for s in TEST_SPLITS)

    lines = [
        (
            f"Structured families, model stage (`experiments/run_families_models.py`): families {', '.join(envs)}; "
            f"model families {', '.join(fams)} (epochs "
            + ", ".join(f"{f} {n}" for f, n in st["epochs"].items())
            + f", `--keep-best`; OOD sets: {', '.join(st.get('ood_families', fams)) or 'none'})"
            + f"; balanced subsets of {st['subset_size']} (score >= {st['min_score']}); "
            f"{st['max_samples']} natural-rate test grasps per split; seed {st['seed']}; {st['threads']} threads"
            + (f"; model overrides {', '.join(st['set'])}" if st["set"] else "")
            + "."
        ),
        "",
        "## Training sets",
        "",
        "| set | trained on | grasps | feasible | per family: drawn of requested (pool) | epoch kept (val AUROC) |",
        "|---|---|---|---|---|---|",
    ]
    for name, info in sets.items():
        if info["kind"] == "tabletop":
            lines.append(f"| tabletop | `run_table1.py` models from {info['source']} | | | | |")
            continue
        share = ", ".join(
            f"{e} {c['rows']} of {c['requested']} ({c['pool']})" for e, c in info["share"].items()
        )
        runs = info.get("runs", {})
        kept = ", ".join(
            f"{f} {r['selected_epoch']} ({num((r.get('val_metrics') or {}).get('auroc'))})"
            for f, r in runs.items()
        )
        lines.append(
            f"| {name} | {', '.join(info['envs'])} train | {info['size']} | {num(info['positive_rate'], True)}% | "
            f"{share} | {kept or 'not trained: ' + report['skipped'].get(name, '')} |"
        )

    lines += [
        "",
        "## Table 1, a column per family (AUROC Seen / Similar / Novel; trained on the family's own train split)",
        "",
        "| Model | " + " | ".join(envs) + " |",
        "|---|" + "---|" * len(envs),
    ]
    for fam in ("baseline", *fams):
        lines.append(f"| {display_name(fam)} | " + " | ".join(triple(e, e, fam) for e in envs) + " |")
    lines += [
        "",
        "Novel TPR / TNR (%) at each model's frozen threshold (the baseline: passes all cheap checks):",
        "",
        "| Model | " + " | ".join(envs) + " |",
        "|---|" + "---|" * len(envs),
    ]
    for fam in ("baseline", *fams):
        cells = []
        for e in envs:
            nov = t1.get(e, {}).get(e, {}).get(fam, {}).get("splits", {}).get("novel")
            cells.append("–" if nov is None else f"{num(nov['tpr'], True)} / {num(nov['tnr'], True)}")
        lines.append(f"| {display_name(fam)} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "AUROC margin over the non-learned baseline, Novel (model - baseline; a model earns its row where > 0):",
        "",
        "| Model | " + " | ".join(envs) + " |",
        "|---|" + "---|" * len(envs),
    ]
    for fam in fams:
        cells = []
        for e in envs:
            b = t1.get(e, {}).get(e, {}).get("baseline", {}).get("splits", {}).get("novel", {}).get("auroc")
            a = t1.get(e, {}).get(e, {}).get(fam, {}).get("splits", {}).get("novel", {}).get("auroc")
            ok = a is not None and b is not None and np.isfinite(a) and np.isfinite(b)
            cells.append(f"{a - b:+.3f}" if ok else "–")
        lines.append(f"| {display_name(fam)} | " + " | ".join(cells) + " |")

    lines += [
        "",
        "## Out of distribution (AUROC Seen / Similar / Novel)",
        "",
        "Own: the family's train split (Table 1 above). Tabletop: `run_table1.py`'s models. Pooled: every "
        "family's train split. Leave-one-out: the other families' train splits, tested on the family held out.",
        "",
        "| Model | trained on | " + " | ".join(envs) + " |",
        "|---|---|" + "---|" * len(envs),
    ]
    for fam in fams:
        rows = [("own", lambda e: e)]
        if "tabletop" in sets:
            rows.append(("tabletop", lambda e: "tabletop"))
        if "pooled" in sets:
            rows.append(("all families (pooled)", lambda e: "pooled"))
            rows.append(("the other families (leave one out)", lambda e: f"lofo-{e}"))
        for label, pick in rows:
            if label != "own" and fam not in st.get("ood_families", fams):
                continue  # not trained on the OOD sets (--ood-families)
            cells = [triple(e, pick(e), fam) for e in envs]
            lines.append(f"| {display_name(fam)} | {label} | " + " | ".join(cells) + " |")

    if report["cascade"]:
        lines += [
            "",
            f"## Cascade on each family's {st['cascade_split']} split (its own models, exported; "
            f"`mofeas eval-cascade`, {st['cascade_threads']} thread)",
            "",
            "Planner times are the stored labelling timings (one core per grasp); the classifier's time is all of "
            "its scoring of every candidate. Pre-filter speedups are planner time only, then wall-clock "
            "(planner + classifier) against planning every candidate. *Best >= 95%*: of the model's frozen "
            "threshold and eval-cascade's tau sweep (quantiles of the scores on this split itself, so an upper "
            "bound), the one with the largest planner-time speedup that keeps >= 95% of the feasible grasps. "
            f"The pre-filter target: {TARGET_SPEEDUP}x at >= 95% retained.",
            "",
            "| family | model | candidates (feasible) | planner mean feasible / infeasible | classifier batch 1 / all "
            "| pre-filter at tau: speedup, wall-clock, retained | best >= 95%: speedup, wall-clock, retained "
            "| perfect ceiling | ranking: speedup, wall-clock, top-1 (ceiling) |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for e, c in report["cascade"].items():
            for fam, m in c["models"].items():
                a, b, r = m["at_threshold"], m["best_at_95"], m["ranking"]
                best = (
                    "none keeps 95%"
                    if b is None
                    else (
                        f"{x(b['speedup'])}, {x(b['speedup_with_classifier'])}, {num(b['feasible_retained'], True)}% "
                        f"({'tau' if b['source'] == 'model threshold' else 'sweep'} {b['tau']:.3f})"
                    )
                )
                lines.append(
                    f"| {e} | {display_name(fam)} | {c['candidates']} ({num(c['feasible_rate'], True)}%) | "
                    f"{ms(c['planner_feasible_mean_s'])} / {ms(c['planner_infeasible_mean_s'])} | "
                    f"{ms(m['batch1_mean_s'])} / {ms(m['classifier_seconds'])} (planning all: "
                    f"{ms(c['planner_all_seconds'])}) | "
                    f"{x(a['speedup'])}, {x(a['speedup_with_classifier'])}, {num(a['feasible_retained'], True)}% | "
                    f"{best} | {x(m['perfect_speedup'])} | {x(r['speedup'])}, {x(r['speedup_with_classifier'])}, "
                    f"{num(r['top1'], True)}% ({x(r['perfect_speedup'])}) |"
                )
        lines += ["", "Against planning every candidate, in wall-clock (classifier time included):", ""]
        for e, c in report["cascade"].items():
            pays = []
            for fam, m in c["models"].items():
                b = m["best_at_95"]
                if b is not None and b["speedup_with_classifier"] > 1.0:
                    pays.append(f"{display_name(fam)} ({x(b['speedup_with_classifier'])})")
            target = [
                fam
                for fam, m in c["models"].items()
                if m["best_at_95"] and m["best_at_95"]["speedup"] >= TARGET_SPEEDUP
            ]
            ceiling = max((m["perfect_speedup"] for m in c["models"].values()), default=float("nan"))
            lines.append(
                f"- {e}: "
                + (
                    "pays for itself at >= 95% retained: " + ", ".join(pays)
                    if pays
                    else "no model family pays for itself at >= 95% retained"
                )
                + f"; the {TARGET_SPEEDUP}x planner-time target "
                + (f"met by {', '.join(display_name(f) for f in target)}" if target else "not met")
                + f" (perfect-classifier ceiling {x(ceiling)})."
            )
        lines += ["", "The tables of each run (`mofeas eval-cascade`'s tables.md):"]
        for e, c in report["cascade"].items():
            body = (
                pathlib.Path(c["tables"]).read_text().replace("\n# ", "\n#### ").replace("\n## ", "\n##### ")
            )
            body = body.replace("# ", "#### ", 1) if body.startswith("# ") else body
            lines += ["", f"### {e}", "", body.rstrip()]
    if report["skipped"]:
        lines += ["", "Not trained:", ""] + [f"- {k}: {v}" for k, v in report["skipped"].items()]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
