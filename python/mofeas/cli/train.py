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
    parser.add_argument(
        "--family", choices=["nnet", "conv3d", "ptx"], default="nnet", help="classifier family"
    )
    parser.add_argument(
        "--labels", default=None, help="folder of <shard stem>.labels.h5 files (default: shard folder)"
    )
    sub = parser.add_mutually_exclusive_group()
    sub.add_argument(
        "--subset",
        default=None,
        help="subset file from `mofeas subset`; its shards are looked up in the given shard folders/files "
        "(default: the subset file's folder)",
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
    parser.add_argument("--epochs", type=int, default=40, help="training epochs")
    parser.add_argument("--batch-size", type=int, default=64, help="grasps per optimiser step")
    parser.add_argument(
        "--lr", type=float, default=1.5e-3, help="peak learning rate (AdamW, cosine schedule)"
    )
    parser.add_argument("--weight-decay", type=float, default=0.05, help="AdamW weight decay")
    parser.add_argument(
        "--val-fraction", type=float, default=0.1, help="fraction of scenes held out for the threshold"
    )
    parser.add_argument(
        "--seed", type=int, default=0, help="seed of initialisation, batching and augmentation"
    )
    parser.add_argument("--yaw-augment", action="store_true", help="random yaw of scene+pose during training")
    parser.add_argument(
        "--canonicalize", action="store_true", help="yaw-canonicalise scenes (train and inference)"
    )
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="model config override"
    )
    parser.add_argument(
        "--workers", type=int, default=0, help="DataLoader worker processes (0: load in the main process)"
    )
    parser.add_argument(
        "--device", default="auto", help="auto (CUDA with bf16 autocast if present, else CPU), cpu or cuda"
    )
    parser.add_argument(
        "--max-steps-per-epoch", type=int, default=0, help="cap on optimiser steps per epoch (0: all)"
    )
    parser.add_argument(
        "--keep-best",
        action="store_true",
        help="keep the epoch with the best validation AUROC instead of the last one",
    )
    parser.add_argument(
        "--no-group-batches",
        action="store_true",
        help="plain shuffled batches (default: batches of few scene+target groups, one scene encoding each)",
    )
    parser.add_argument("--out", default="out/train", help="output folder (model.pt, checkpoint.pt, log.csv)")
    parser.add_argument("--no-resume", action="store_true", help="ignore an existing checkpoint in --out")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from mofeas.data import subsets
    from mofeas.models.dataset import samples_from_pool
    from mofeas.models.train import TrainSettings, train

    if not args.subset and not args.shards:
        raise SystemExit("give training shards or --subset FILE")
    try:
        pool, kind, subset = subsets.training_rows(
            args.shards,
            args.labels,
            subset_file=args.subset,
            balanced=args.balanced,
            natural=args.natural,
            seed=args.seed,
            min_score=args.min_score,
        )
    except (ValueError, FileNotFoundError) as e:
        from mofeas.cli import report_error

        return report_error("train", e)
    samples = samples_from_pool(pool)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    subsets.write_record(out / "train_subset.h5", pool, kind, args.seed, args.min_score)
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
        group_batches=not args.no_group_batches,
        keep_best=args.keep_best,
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
