# SPDX-License-Identifier: Apache-2.0
"""``mofeas eval``: metrics per split, OOD mean +- std, rotation and robustness ablations, Table 1 + ROC."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--models", nargs="+", required=True, help="trained model files (model.pt)")
    parser.add_argument(
        "--shards", nargs="+", required=True, help="labelled test shards, grouped by their split"
    )
    parser.add_argument("--labels", default=None, help="folder of label files (default: next to each shard)")
    parser.add_argument("--out", default="out/eval", help="output folder (results.json, table1.md, ROC PNGs)")
    parser.add_argument(
        "--seeds", type=int, default=3, help="sampling seeds for OOD splits (cluttered, unseen)"
    )
    parser.add_argument("--top-k", default="1,5", help="comma-separated K of the top-K ranking metrics")
    parser.add_argument("--max-samples", type=int, default=0, help="per split, 0 = all (paper: 50000)")
    parser.add_argument("--no-rotation", action="store_true", help="skip the yaw-rotation ablation")
    parser.add_argument(
        "--rotation-split",
        default=None,
        help="split of the rotation ablation (default: novel, else similar, else seen)",
    )
    parser.add_argument(
        "--yaws", default="0,30,90,180", help="yaw angles (deg) of scene+pose for the ablation"
    )
    canon = parser.add_mutually_exclusive_group()
    canon.add_argument(
        "--canonicalize",
        dest="canonicalize",
        action="store_true",
        default=None,
        help="force inference-time yaw canonicalisation",
    )
    canon.add_argument(
        "--no-canonicalize",
        dest="canonicalize",
        action="store_false",
        help="force it off (default: as each model was trained)",
    )
    parser.add_argument("--no-robustness", action="store_true", help="skip the sensor-noise robustness study")
    parser.add_argument(
        "--no-baseline",
        dest="baseline",
        action="store_false",
        help="skip the non-learned baseline row (grasp IK + gripper-alone collision checks)",
    )
    parser.add_argument("--batch-size", type=int, default=64, help="grasps per classifier call")
    parser.add_argument("--device", default="auto", help="auto, cpu or cuda")
    parser.add_argument("--seed", type=int, default=0, help="sampling seed of the test grasps")


def run(args: argparse.Namespace) -> int:
    from mofeas.models.evaluate import evaluate_model, table1_markdown, write_report

    results = []
    for model in args.models:
        results.append(
            evaluate_model(
                model,
                args.shards,
                labels_dir=args.labels,
                seeds=args.seeds,
                top_k=[int(k) for k in args.top_k.split(",") if k],
                max_samples=args.max_samples,
                rotation=not args.no_rotation,
                rotation_split=args.rotation_split,
                yaws_deg=[int(y) if float(y).is_integer() else float(y) for y in args.yaws.split(",")],
                canonicalize=args.canonicalize,
                robustness=not args.no_robustness,
                batch_size=args.batch_size,
                device=args.device,
                seed=args.seed,
                progress=False,
            )
        )
    if args.baseline:
        from mofeas.models.baseline import evaluate_baseline

        results.append(
            evaluate_baseline(
                args.shards,
                labels_dir=args.labels,
                top_k=[int(k) for k in args.top_k.split(",") if k],
                max_samples=args.max_samples,
                seed=args.seed,
            )
        )
    paths = write_report(results, args.out)
    print(table1_markdown(results))
    print(f"wrote {paths['json']}, {paths['markdown']}, {paths['roc']}, {paths['reliability']}")
    return 0
