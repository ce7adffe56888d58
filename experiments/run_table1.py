# SPDX-License-Identifier: Apache-2.0
"""The documented Table-1 run on a synthetic benchmark: generate, label, 5K-Bal, train the three families, evaluate.

Every step is resumable (finished shards, label files and checkpoints are kept), so the script can be stopped and
rerun. The sizes default to what fits a 2-core CPU (docs/models.md has the measured run and its training times); the paper-size run is
``--preset full --train-scenes 100 --eval-scenes 30`` with more epochs on a GPU.

    python experiments/run_table1.py --out out/table1
    python experiments/run_table1.py --out out/table1 --families nnet --epochs nnet=20

Output: ``<out>/eval/results.json``, ``<out>/eval/table1.md`` (the paper's Table 1 layout) and ROC PNGs, plus one
``<out>/runs/<family>/`` folder per family (``model.pt``, ``log.csv``, ``summary.json``).
"""

from __future__ import annotations

import argparse
import pathlib
import shutil
import subprocess
import sys
import time

FAMILIES = ("nnet", "conv3d", "ptx")
#: epochs per family of the documented run (docs/models.md; --keep-best picks the epoch)
DEFAULT_EPOCHS = {"nnet": 10, "conv3d": 8, "ptx": 6}


def run(*cmd) -> None:
    cmd = [str(c) for c in cmd]
    print("$", " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="out/table1")
    ap.add_argument("--preset", default="small", choices=["small", "full"])
    ap.add_argument("--train-scenes", type=int, default=80)
    ap.add_argument("--eval-scenes", type=int, default=10, help="scenes per Seen / Similar split")
    ap.add_argument("--novel-scenes", type=int, default=20)
    ap.add_argument("--objects", type=int, default=8, help="objects per training scene")
    ap.add_argument(
        "--eval-objects", type=int, default=7, help="objects per test scene (Novel shapes are larger)"
    )
    ap.add_argument("--subset-size", type=int, default=5000)
    ap.add_argument("--min-score", type=float, default=0.8)
    ap.add_argument("--families", default=",".join(FAMILIES))
    ap.add_argument("--epochs", action="append", default=[], metavar="FAMILY=N")
    ap.add_argument("--max-samples", type=int, default=2000, help="natural-rate test grasps per split")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="model config override passed to every `mofeas train` (e.g. use_clearance=false)",
    )
    ap.add_argument(
        "--label-args", default="", help="extra mofeas-label flags, e.g. '--target-exclusion ball'"
    )
    args = ap.parse_args()

    exe = pathlib.Path(sys.executable).parent
    mofeas = shutil.which("mofeas", path=str(exe)) or "mofeas"
    label_bin = shutil.which("mofeas-label", path=str(exe)) or "mofeas-label"
    out = pathlib.Path(args.out)
    data, labels = out / "data", out / "labels"
    epochs = dict(DEFAULT_EPOCHS)
    for item in args.epochs:
        fam, _, n = item.partition("=")
        if fam not in FAMILIES or not n.isdigit():
            raise SystemExit(f"--epochs {item!r}: expected FAMILY=N with FAMILY in {', '.join(FAMILIES)}")
        epochs[fam] = int(n)
    t0 = time.perf_counter()

    splits = [
        ("train", args.train_scenes, args.objects),
        ("novel", args.novel_scenes, args.eval_objects),
        ("seen", args.eval_scenes, args.eval_objects),
        ("similar", args.eval_scenes, args.eval_objects),
        ("cluttered", 1, args.eval_objects),
        ("unseen", 1, args.eval_objects),
    ]
    for seed, (split, n, k) in enumerate(splits):
        run(
            mofeas,
            "synth",
            "--split",
            split,
            "--preset",
            args.preset,
            "--scenes",
            n,
            "--objects-per-scene",
            k,
            "--seed",
            seed,
            "--out",
            data,
            "--workers",
            args.threads,
            "--no-progress",
        )
    for split, _, _ in splits:
        run(
            label_bin,
            *sorted((data / split).glob("*.h5")),
            "--out",
            labels,
            "--threads",
            args.threads,
            "--seed",
            "0",
            *args.label_args.split(),
        )
    subset = out / "subsets" / f"{args.subset_size // 1000}k_bal.h5"
    if not subset.exists():
        run(
            mofeas,
            "subset",
            data / "train",
            "--kind",
            "balanced",
            "--size",
            args.subset_size,
            "--min-score",
            args.min_score,
            "--labels",
            labels,
            "--out",
            subset,
        )
    models = []
    for fam in args.families.split(","):
        run(
            mofeas,
            "train",
            data / "train",
            "--subset",
            subset,
            "--labels",
            labels,
            "--family",
            fam,
            "--epochs",
            epochs[fam],
            "--keep-best",
            "--out",
            out / "runs" / fam,
            "--no-progress",
            *[a for kv in args.set for a in ("--set", kv)],
        )
        models.append(out / "runs" / fam / "model.pt")
    test_shards = [p for split, _, _ in splits[1:] for p in sorted((data / split).glob("*.h5"))]
    run(
        mofeas,
        "eval",
        "--models",
        *models,
        "--shards",
        *test_shards,
        "--labels",
        labels,
        "--out",
        out / "eval",
        "--max-samples",
        args.max_samples,
    )
    print(f"done in {(time.perf_counter() - t0) / 60:.1f} min: {out / 'eval' / 'table1.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
