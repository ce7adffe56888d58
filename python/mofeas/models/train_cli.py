# SPDX-License-Identifier: Apache-2.0
"""``mofeas train``: train a GraspFC classifier on labelled shards."""

from __future__ import annotations

import argparse
import json
import pathlib


def parse_overrides(items: list[str]) -> dict:
    """``key=value`` pairs; values are parsed as JSON when possible (numbers, bools, lists)."""
    out = {}
    for item in items:
        if "=" not in item:
            raise SystemExit(f"--set expects key=value, got {item!r}")
        key, value = item.split("=", 1)
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "shards", nargs="*", help="training shards (their label files sit next to them or in --labels)"
    )
    parser.add_argument("--family", choices=["nnet", "conv3d", "ptx"], default="nnet")
    parser.add_argument(
        "--labels", default=None, help="folder of <shard stem>.labels.h5 files (default: shard folder)"
    )
    sub = parser.add_mutually_exclusive_group()
    sub.add_argument(
        "--subset", default=None, help="subset index CSV (shard,scene,grasp) from `mofeas subset`"
    )
    sub.add_argument(
        "--balanced", type=int, default=0, metavar="N", help="build a class-balanced N-grasp subset here"
    )
    sub.add_argument(
        "--natural", type=int, default=0, metavar="N", help="draw N grasps at the natural positive rate"
    )
    parser.add_argument(
        "--min-score", type=float, default=0.0, help="quality filter for --balanced (grasp score)"
    )
    parser.add_argument("--epochs", type=int, default=40)
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--lr", type=float, default=1.5e-3)
    parser.add_argument("--weight-decay", type=float, default=0.05)
    parser.add_argument(
        "--val-fraction", type=float, default=0.1, help="fraction of scenes held out for the threshold"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--yaw-augment", action="store_true", help="random yaw of scene+pose during training")
    parser.add_argument(
        "--canonicalize", action="store_true", help="yaw-canonicalise scenes (train and inference)"
    )
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="model config override"
    )
    parser.add_argument("--workers", type=int, default=0)
    parser.add_argument("--device", default="auto")
    parser.add_argument("--max-steps-per-epoch", type=int, default=0)
    parser.add_argument("--out", default="out/train", help="output folder (model.pt, checkpoint.pt, log.csv)")
    parser.add_argument("--no-resume", action="store_true", help="ignore an existing checkpoint in --out")
    parser.add_argument("--no-progress", action="store_true")


def run(args: argparse.Namespace) -> int:
    from mofeas.models.dataset import balanced_subset, load_samples, natural_subset, read_index, write_index
    from mofeas.models.train import TrainSettings, train

    if args.subset:
        samples = read_index(args.subset, args.labels)
        subset = pathlib.Path(args.subset).stem
    else:
        if not args.shards:
            raise SystemExit("give training shards or --subset INDEX.csv")
        samples = load_samples(args.shards, args.labels)
        subset = "all"
        if args.balanced:
            samples = balanced_subset(samples, args.balanced, args.seed, args.min_score)
            subset = f"{len(samples) // 1000}K-Bal" if len(samples) >= 1000 else f"{len(samples)}-Bal"
        elif args.natural:
            samples = natural_subset(samples, args.natural, args.seed)
            subset = f"{len(samples) // 1000}K" if len(samples) >= 1000 else f"{len(samples)}"
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_index(out / "train_index.csv", samples)
    settings = TrainSettings(
        family=args.family,
        model=parse_overrides(args.set),
        epochs=args.epochs,
        batch_size=args.batch_size,
        lr=args.lr,
        weight_decay=args.weight_decay,
        val_fraction=args.val_fraction,
        seed=args.seed,
        yaw_augment=args.yaw_augment,
        canonicalize=args.canonicalize,
        num_workers=args.workers,
        device=args.device,
        out_dir=str(out),
        resume=not args.no_resume,
        progress=not args.no_progress,
        max_steps_per_epoch=args.max_steps_per_epoch,
        subset=subset,
    )
    summary = train(settings, samples)
    vm = summary["val_metrics"]
    print(
        f"{args.family}: {summary['parameters'] / 1e6:.2f}M parameters, {summary['num_train']} train / "
        f"{summary['num_val']} val samples; threshold {summary['threshold']:.4f} "
        f"({summary['threshold_source']}); "
        f"AUROC {vm['auroc']:.4f}, balanced accuracy {vm['balanced_accuracy']:.4f} -> {summary['model_path']}"
    )
    return 0
