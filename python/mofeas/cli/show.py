# SPDX-License-Identifier: Apache-2.0
"""``mofeas show SHARD --scene I --out scene.png``: the paper's four panels, rendered offscreen by
:mod:`mofeas.data.scene_figure`; ``--trees`` adds RRT-Connect's trees (:func:`mofeas.audit.planner_trees`)."""

from __future__ import annotations

import argparse

import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("shard", help="shard file")
    parser.add_argument("--scene", default="0", help="scene key (e.g. 000003) or index (default 0)")
    parser.add_argument(
        "--grasp", type=int, default=None, help="grasp for the close-up (default: best score)"
    )
    parser.add_argument(
        "--labels", default=None, help="label file (default: <shard stem>.labels.h5 if present)"
    )
    parser.add_argument("--out", default="scene.png", help="PNG to write")
    parser.add_argument(
        "--trees",
        action="store_true",
        help="for a path failure (the --grasp, or the scene's first one): re-plan it with the label file's "
        "settings and seed and draw RRT-Connect's two trees (end-effector traces) in a fifth panel",
    )
    parser.add_argument(
        "--max-points", type=int, default=20000, help="points drawn at most (a seeded random sample)"
    )


def run(args: argparse.Namespace) -> int:
    import pathlib

    from mofeas.io import labels, shards

    try:
        keys = shards.shard_keys(args.shard)
        key = (
            args.scene
            if args.scene in keys
            else keys[int(args.scene)]
            if args.scene.isdigit() and int(args.scene) < len(keys)
            else None
        )
        if key is None:
            raise ValueError(f"{args.shard}: no scene {args.scene!r} ({len(keys)} scenes)")
        scene = shards.read_scene(args.shard, key)
        feasible = stages = None
        lab_path = pathlib.Path(args.labels) if args.labels else labels.label_file_path(args.shard)
        if lab_path.is_file():
            label_file = labels.read_labels(lab_path, args.shard)
            scene_labels = label_file.scenes[key]
            feasible, stages = scene_labels.feasible, scene_labels.failure_stage
        trees = None
        if args.trees:
            if stages is None:
                raise ValueError(f"--trees needs the scene's label file ({lab_path} not found)")
            path_stage = labels.FAILURE_STAGES.index("path")
            if args.grasp is None:
                failures = np.flatnonzero(stages == path_stage)
                if not len(failures):
                    raise ValueError(f"{args.shard} scene {key}: no path failure to draw the trees of")
                args.grasp = int(failures[0])
            elif not 0 <= args.grasp < len(stages) or stages[args.grasp] != path_stage:
                raise ValueError(f"--trees: grasp {args.grasp} of scene {key} is not a path failure")
            from mofeas.audit import planner_trees

            trees = planner_trees(args.shard, key, scene, label_file, args.grasp)
        if args.grasp is not None and not 0 <= args.grasp < len(scene.grasps):
            raise ValueError(f"--grasp {args.grasp} out of range: scene has {len(scene.grasps)} grasps")
    except ValueError as e:
        from mofeas.cli import report_error

        return report_error("show", e)
    from mofeas.data.scene_figure import render

    shown = render(
        scene,
        args.out,
        args.grasp,
        feasible,
        args.max_points,
        f"{pathlib.Path(args.shard).name} scene {key}: id {scene.scene_id}, {scene.camera} frame "
        f"{scene.frame}, {len(scene.points)} points, {len(scene.grasps)} grasps",
        stages,
        trees,
    )
    print(f"wrote {args.out} (grasp {shown})")
    return 0
