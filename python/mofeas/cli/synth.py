# SPDX-License-Identifier: Apache-2.0
"""``mofeas synth``: generate a synthetic GraspNet-style benchmark as one HDF5 shard per scene.

Example: ``mofeas synth --split train --scenes 100 --seed 0 --out data/``. Reruns skip finished scenes.
``--env shelf|cabinet|bin|overhang|dense`` builds a structured family (``mofeas.data.environments``) with the
robot base drawn per scene (``--base-x/--base-y/--base-yaw``); the default ``tabletop`` is the paper's.
"""

from __future__ import annotations

import argparse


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
    parser.add_argument("--seed", type=int, default=0, help="run seed; every scene's RNG derives from it")
    parser.add_argument(
        "--env",
        default="tabletop",
        help="environment family: tabletop (default), shelf, cabinet, bin, overhang, dense; the structured "
        "families offer train, seen, similar and novel",
    )
    parser.add_argument(
        "--base-x",
        type=float,
        nargs=2,
        metavar=("MIN", "MAX"),
        default=None,
        help="robot base x range in the table frame, m (structured families, or tabletop with --vary-base; "
        "default -0.58 -0.47)",
    )
    parser.add_argument(
        "--vary-base",
        action="store_true",
        help="tabletop: draw the robot base per scene from the --base-x/--base-y/--base-yaw ranges instead of the "
        "paper's fixed base 0.5 m behind the table centre (default: off)",
    )
    parser.add_argument(
        "--base-y",
        type=float,
        nargs=2,
        metavar=("MIN", "MAX"),
        default=None,
        help="robot base y range, m (default -0.1 0.1)",
    )
    parser.add_argument(
        "--base-yaw",
        type=float,
        nargs=2,
        metavar=("MIN", "MAX"),
        default=None,
        help="robot base yaw range, rad (default -0.25 0.25)",
    )
    parser.add_argument(
        "--out", default="data", help="output folder; shards go to <out>/<split>/scene_NNNN.h5"
    )
    parser.add_argument(
        "--preset",
        default="full",
        choices=["full", "small"],
        help="sizes: full (paper) or small (demo, tests)",
    )
    parser.add_argument("--workers", type=int, default=2, help="parallel worker processes (default 2)")
    parser.add_argument("--frames", type=int, default=None, help="frames per camera (full: 40, small: 2)")
    parser.add_argument(
        "--objects-per-scene",
        type=int,
        default=None,
        help="objects per scene (default: the preset's, or the family's)",
    )
    parser.add_argument(
        "--image-width",
        type=int,
        default=None,
        help="rendered depth image width in pixels (default: the preset's)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from mofeas.data import environments, scenes, synth

    structured = args.env != "tabletop"
    all_splits = scenes.FAMILY_SPLITS if structured else scenes.SPLITS
    splits = list(all_splits) if args.split == "all" else [args.split]
    overrides = {
        k: v
        for k, v in {
            "frames": args.frames,
            "objects_per_scene": None if structured else args.objects_per_scene,
            "family_objects": args.objects_per_scene if structured else None,
            "image_width": args.image_width,
        }.items()
        if v is not None
    }
    try:
        environments.check_family(args.env)
        base = [args.base_x, args.base_y, args.base_yaw]
        if args.vary_base and structured:
            raise ValueError("--vary-base is for tabletop; the structured families always draw their base")
        if any(b is not None for b in base) and not (structured or args.vary_base):
            raise ValueError(
                "--base-x/--base-y/--base-yaw apply to the structured families (--env) and to tabletop with "
                "--vary-base; tabletop's default base is the paper's, fixed"
            )
        if args.vary_base:
            overrides["tabletop_base_varies"] = True
        if any(b is not None for b in base):
            default = environments.BaseRange()
            overrides["base_range"] = environments.BaseRange(
                tuple(args.base_x or default.x_m),
                tuple(args.base_y or default.y_m),
                tuple(args.base_yaw or default.yaw_rad),
            )
        if structured:
            overrides["env"] = args.env
            for split in splits:
                if split not in scenes.FAMILY_SPLITS:
                    raise ValueError(
                        f"split {split!r} is a tabletop construction; --env {args.env} offers "
                        f"{', '.join(scenes.FAMILY_SPLITS)}"
                    )
        settings = synth.SynthSettings.preset(args.preset, **overrides)
        scenes.validate_settings(settings.scene)
        plans = [(s, synth.scene_ids_for(s, args.scenes, args.preset)) for s in splits]
        for (
            split,
            ids,
        ) in plans:  # a folder holding another run's shards is refused before anything is written
            synth.check_resumable(split, ids, args.seed, args.out, args.preset, overrides)
    except ValueError as e:
        from mofeas.cli import report_error

        return report_error("synth", e)
    for split, ids in plans:
        try:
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
        except ValueError as e:
            # a layout that cannot be placed (too many objects for the family, say): named, no traceback
            from mofeas.cli import report_error

            return report_error("synth", e)
        made = [r for r in results if not r["skipped"]]
        grasps = sum(r["grasps"] for r in made)
        print(
            f"{split}: {len(made)} scenes written, {len(results) - len(made)} already done, {grasps} grasps "
            f"-> {args.out}/{split}/"
        )
    return 0
