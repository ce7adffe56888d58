# SPDX-License-Identifier: Apache-2.0
"""The paper's GraspFC-NNet branch ablation (its Table app_mlp_features) on a Table-1 benchmark: train NNet with
branch subsets on the same 5K-Bal subset and recipe, evaluate each on Novel, write one markdown table.

The benchmark is one ``experiments/run_table1.py`` output (or any folder with ``data/``, ``labels/`` and a subset file);
every training is resumable, so the script can be stopped and rerun. A variant is ``NAME=KEY=VALUE,KEY=VALUE``
over ``NNetConfig`` fields (``--set`` of ``mofeas train``); an already trained model can be named instead with
``NAME=@path/to/model.pt`` (the documented full model, for instance).

    python experiments/run_nnet_ablation.py --bench out/table1 --out out/nnet_ablation \\
        --variant "full=@out/table1/runs/nnet/model.pt"

Output: ``<out>/ablation.md``, ``<out>/ablation.json`` and one ``<out>/<name>/`` training folder per variant.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import shutil
import subprocess
import sys

#: the paper's three branch combinations, each with and without the gripper-clearance stream's partner
DEFAULT_VARIANTS = [
    "pose+clearance=use_local=false,use_global=false",
    "pose+local+clearance=use_global=false",
    "pose+global+clearance=use_local=false",
    "pose+local=use_global=false,use_clearance=false",
    "pose+global=use_local=false,use_clearance=false",
]


def run(*cmd) -> None:
    cmd = [str(c) for c in cmd]
    print("$", " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True)


def parse_variant(spec: str) -> tuple[str, list[str] | pathlib.Path]:
    name, sep, rest = spec.partition("=")
    if not sep or not name:
        raise SystemExit(f"--variant {spec!r}: expected NAME=KEY=VALUE[,KEY=VALUE...] or NAME=@model.pt")
    if rest.startswith("@"):
        return name, pathlib.Path(rest[1:])
    sets = [item for item in rest.split(",") if item]
    for item in sets:
        if "=" not in item:
            raise SystemExit(f"--variant {spec!r}: {item!r} is not KEY=VALUE")
    return name, sets


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bench", required=True, help="a run_table1.py output folder (data/, labels/, subsets/)")
    ap.add_argument("--subset", default="subsets/5k_bal.h5", help="training subset, relative to --bench")
    ap.add_argument("--out", default="out/nnet_ablation")
    ap.add_argument(
        "--variant", action="append", default=[], help="extra NAME=KEY=VALUE,... or NAME=@model.pt"
    )
    ap.add_argument("--no-defaults", action="store_true", help="only the --variant ones")
    ap.add_argument("--epochs", type=int, default=10)
    ap.add_argument("--max-samples", type=int, default=2000, help="natural-rate Novel test grasps")
    args = ap.parse_args()

    exe = pathlib.Path(sys.executable).parent
    mofeas = shutil.which("mofeas", path=str(exe)) or "mofeas"
    bench, out = pathlib.Path(args.bench), pathlib.Path(args.out)
    novel = sorted((bench / "data" / "novel").glob("*.h5"))
    if not novel:
        raise SystemExit(f"{bench}/data/novel has no shards")
    specs = ([] if args.no_defaults else DEFAULT_VARIANTS) + args.variant
    rows = []
    for name, what in map(parse_variant, specs):
        folder = out / name
        if isinstance(what, pathlib.Path):
            model = what
        else:
            model = folder / "model.pt"
            if not model.exists():
                sets = [x for item in what for x in ("--set", item)]
                run(
                    mofeas,
                    "train",
                    bench / "data" / "train",
                    "--subset",
                    bench / args.subset,
                    "--labels",
                    bench / "labels",
                    "--family",
                    "nnet",
                    "--epochs",
                    args.epochs,
                    "--keep-best",
                    "--out",
                    folder,
                    "--no-progress",
                    *sets,
                )
        ev = folder / "eval"
        if not (ev / "results.json").exists():
            run(
                mofeas,
                "eval",
                "--models",
                model,
                "--shards",
                *novel,
                "--labels",
                bench / "labels",
                "--out",
                ev,
                "--max-samples",
                args.max_samples,
                "--no-rotation",
                "--no-robustness",
            )
        result = json.loads((ev / "results.json").read_text())[0]
        meta = (
            json.loads((model.parent / "summary.json").read_text())
            if (model.parent / "summary.json").exists()
            else {}
        )
        novel_m = result["splits"]["novel"]
        rows.append(
            {
                "variant": name,
                "model": str(model),
                "parameters": meta.get("parameters"),
                "selected_epoch": meta.get("selected_epoch"),
                **{k: novel_m[k] for k in ("auroc", "tpr", "tnr", "ece")},
            }
        )
    lines = [
        "| Branches | Params | Novel AUROC | TPR (%) | TNR (%) | ECE | epoch kept |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        params = f"{r['parameters'] / 1e6:.2f}M" if r["parameters"] else "?"
        lines.append(
            f"| {r['variant']} | {params} | {r['auroc']:.3f} | {100 * r['tpr']:.1f} | {100 * r['tnr']:.1f} | "
            f"{r['ece']:.3f} | {r['selected_epoch']} |"
        )
    out.mkdir(parents=True, exist_ok=True)
    (out / "ablation.json").write_text(json.dumps(rows, indent=2))
    (out / "ablation.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
