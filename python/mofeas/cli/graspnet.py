# SPDX-License-Identifier: Apache-2.0
"""``mofeas graspnet``: build shards from a GraspNet-1Billion dataset folder (one shard per scene and camera).

Example: ``mofeas graspnet --root /data/graspnet --split seen --camera realsense --frames 40 --out data/``.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--root", required=True, help="GraspNet-1Billion root (holds scenes/, grasp_label/, ...)"
    )
    parser.add_argument("--split", default="train", help="train (0-99), seen, similar, novel")
    parser.add_argument(
        "--camera",
        default="realsense",
        choices=["realsense", "kinect", "both"],
        help="which camera folders to read",
    )
    parser.add_argument("--scenes", type=int, default=None, help="only the first N scenes of the split")
    parser.add_argument(
        "--scene-ids",
        type=_id_list,
        default=None,
        help="exactly these scene ids, comma-separated (e.g. 3,165); the shards still go to --split",
    )
    parser.add_argument(
        "--ann-ids",
        type=_id_list,
        default=None,
        help="exactly these annotation ids per scene and camera, comma-separated (e.g. 0,128); "
        "replaces --frames",
    )
    parser.add_argument("--frames", type=int, default=40, help="annotations sampled per (scene, camera)")
    parser.add_argument(
        "--frames-per-cloud",
        type=int,
        default=3,
        help="consecutive registered annotations fused into one cloud",
    )
    parser.add_argument(
        "--no-register", action="store_true", help="trust the calibrated poses (no RANSAC/ICP)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the registration's RANSAC")
    parser.add_argument("--out", default="data", help="output folder for the shards")


def _id_list(text: str) -> list[int]:
    try:
        ids = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected comma-separated integers such as 3,165"
        ) from None
    if not ids or any(i < 0 for i in ids):
        raise argparse.ArgumentTypeError(f"{text!r}: expected non-negative integers")
    return ids


def run(args: argparse.Namespace) -> int:
    from mofeas.data import graspnet

    try:
        ids = graspnet.split_scene_ids(args.split) if args.scene_ids is None else list(args.scene_ids)
        if args.scenes is not None:
            ids = ids[: args.scenes]
        settings = graspnet.GraspNetShardSettings(
            frames=args.frames, frames_per_cloud=args.frames_per_cloud, register=not args.no_register
        )
        cameras = list(graspnet.CAMERAS) if args.camera == "both" else [args.camera]
        graspnet.write_split_shards(
            args.root, ids, cameras, args.out, args.split, settings, args.seed, ann_ids=args.ann_ids
        )
    except ValueError as e:
        from mofeas.cli import report_error

        return report_error("graspnet", e)
    print(f"{args.split}: {len(ids)} scenes -> {args.out}/{args.split}/")
    return 0
