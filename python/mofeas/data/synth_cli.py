# SPDX-License-Identifier: Apache-2.0
"""``mofeas synth``: generate a synthetic GraspNet-style benchmark as one HDF5 shard per scene.

Example: ``mofeas synth --split train --scenes 100 --seed 0 --out data/``. Reruns skip finished scenes.
"""

from __future__ import annotations

import argparse
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--split",
        default="train",
        help="train, seen, similar, novel, cluttered, unseen, or 'all' (default: train)",
    )
    parser.add_argument(
        "--scenes",
        type=int,
        default=None,
        help="number of scenes (default: the preset's size; full = paper sizes 100/30/30/30/1/1)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--out", default="data", help="output folder; shards go to <out>/<split>/scene_NNNN.h5"
    )
    parser.add_argument("--preset", default="full", choices=["full", "small"])
    parser.add_argument("--workers", type=int, default=2, help="parallel worker processes (default 2)")
    parser.add_argument("--frames", type=int, default=None, help="frames per camera (full: 40, small: 2)")
    parser.add_argument("--objects-per-scene", type=int, default=None)
    parser.add_argument("--image-width", type=int, default=None)
    parser.add_argument("--no-progress", action="store_true")


def run(args: argparse.Namespace) -> int:
    from mofeas.data import scenes, synth

    splits = list(scenes.SPLITS) if args.split == "all" else [args.split]
    overrides = {
        k: v
        for k, v in {
            "frames": args.frames,
            "objects_per_scene": args.objects_per_scene,
            "image_width": args.image_width,
        }.items()
        if v is not None
    }
    try:
        synth.SynthSettings.preset(args.preset, **overrides)
        plans = [(s, synth.scene_ids_for(s, args.scenes, args.preset)) for s in splits]
    except ValueError as e:
        print(f"mofeas synth: {e}", file=sys.stderr)
        return 2
    for split, ids in plans:
        results = synth.generate_split(
            split,
            ids,
            args.seed,
            args.out,
            args.preset,
            args.workers,
            overrides,
            progress=not args.no_progress,
        )
        made = [r for r in results if not r["skipped"]]
        grasps = sum(r["grasps"] for r in made)
        print(
            f"{split}: {len(made)} scenes written, {len(results) - len(made)} already done, {grasps} grasps "
            f"-> {args.out}/{split}/"
        )
    return 0
