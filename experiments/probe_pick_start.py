# SPDX-License-Identifier: Apache-2.0
"""Would a pick-sequence start make the path stage decide? (issue 14, item 2's varied start)

For labelled structured-family shards (``mofeas synth --env F`` + ``mofeas-label``), each scene is labelled
again with trajectories kept, so every feasible grasp's pre-grasp configuration is known. The arm then starts
at the pre-grasp of one feasible grasp (a random one, seeded), as it would after picking that object, and
RRT-Connect (10,000 iterations, the labeller's settings) plans to the pre-grasp of up to ``--goals`` feasible
grasps on other objects. Reported: how many of those plans exhaust their budget (a path failure under that
start) and the median CPU time per plan. Approximations, stated: the cloud is used whole (the goal's target
points stay obstacles, which can only add failures), and only goals that are feasible from home are tried.

    python experiments/probe_pick_start.py out/families/shelf/data/seen --scenes 20 --goals 8
"""

from __future__ import annotations

import argparse
import pathlib
import time

import mofeas
import numpy as np
from mofeas import io
from mofeas.labelling import default_settings, label
from mofeas.robot import load_panda


def probe(shard_dir: pathlib.Path, scenes: int, goals: int, seed: int) -> dict:
    robot = load_panda()
    rng = np.random.default_rng(seed)
    planned = unsolved = scenes_used = 0
    cpu = []
    settings = default_settings()
    settings.keep_trajectory = True
    steps = settings.approach_steps
    for path in sorted(shard_dir.glob("*.h5"))[:scenes]:  # `scenes` shards, each several clouds
        shard = io.read_shard(path)
        for key, scene in shard.scenes.items():
            out = label(
                scene.points,
                scene.object_ids,
                scene.grasps,
                scene.robot_base_pose,
                table_plane=scene.table_plane,
                seed=0,
                shard_name=path.name,
                scene_key=key,
                settings=settings,
                threads=2,
                robot=robot,
            )
            feasible = np.flatnonzero(out.feasible)
            offsets, trajectory = out.trajectory_offsets, out.trajectory
            # the approach's steps end each feasible trajectory; its first pose is the pre-grasp
            pregrasp = {int(i): trajectory[offsets[i + 1] - steps].astype(np.float64) for i in feasible}
            objects = scene.grasp_object_ids
            if len(set(objects[feasible].tolist())) < 2:
                continue
            scenes_used += 1
            start = int(rng.choice(feasible))
            others = [int(i) for i in feasible if objects[i] != objects[start]]
            base_from_table = np.linalg.inv(scene.robot_base_pose)
            points = scene.points @ base_from_table[:3, :3].T + base_from_table[:3, 3]
            for goal in rng.permutation(others)[:goals]:
                plan_settings = mofeas.ScenePlanSettings()
                plan_settings.planner = settings.planner
                plan_settings.opening_m = float(scene.grasps[goal, 1])
                plan_settings.scene.resolution_m = settings.scene_resolution_m
                t0 = time.process_time()
                result = mofeas.plan(
                    robot, points, pregrasp[start], pregrasp[int(goal)], int(goal), plan_settings
                )
                cpu.append(time.process_time() - t0)
                planned += 1
                unsolved += not result.success
    return {
        "scenes": scenes_used,
        "plans": planned,
        "unsolved": unsolved,
        "unsolved_fraction": unsolved / planned if planned else float("nan"),
        "median_cpu_s": float(np.median(cpu)) if cpu else float("nan"),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("shards", type=pathlib.Path, help="a folder of labelled structured-family shards")
    parser.add_argument("--scenes", type=int, default=20)
    parser.add_argument("--goals", type=int, default=8, help="goals per scene")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    r = probe(args.shards, args.scenes, args.goals, args.seed)
    print(
        f"{args.shards}: {r['scenes']} clouds, {r['plans']} plans from a pick start, {r['unsolved']} unsolved "
        f"at 10,000 iterations ({100 * r['unsolved_fraction']:.1f}%), median {1e3 * r['median_cpu_s']:.0f} ms CPU"
    )


if __name__ == "__main__":
    main()
