# SPDX-License-Identifier: Apache-2.0
"""Embedding the mofeas cascade from Python: the twin of examples/embed_cascade/embed_cascade.cpp.

Load an exported classifier, read one scene of a shard, rank and pre-filter its candidate grasps and let
the labeller verify them until one is feasible. Prints one JSON line with the same fields as the C++
example::

    python examples/embed_cascade/embed_cascade.py MODEL.ts SHARD.h5 [SCENE_INDEX=0] [MODE=both] [K=1]
"""

from __future__ import annotations

import json
import sys

import h5py
import numpy as np
from mofeas.cascade import Cascade


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(__doc__, file=sys.stderr)
        return 2
    model, shard = argv[0], argv[1]
    scene_index = int(argv[2]) if len(argv) > 2 else 0
    mode = argv[3] if len(argv) > 3 else "both"
    k = int(argv[4]) if len(argv) > 4 else 1
    cascade = Cascade(model, mode=mode)
    with h5py.File(shard, "r") as f:
        keys = sorted(f["scenes"])
        if scene_index >= len(keys):
            print(f"{shard} has {len(keys)} scenes", file=sys.stderr)
            return 2
        g = f["scenes"][keys[scene_index]]
        points, ids = g["points"][()], g["object_ids"][()]
        grasps, base, plane = g["grasps"][()], g["robot_base_pose"][()], g["table_plane"][()]
    r = cascade.find_feasible(points, ids, grasps, base, table_plane=plane, k=k)
    first = r.calls[r.feasible[0]] if r.feasible else None
    s = r.stats
    print(
        json.dumps(
            {
                "family": cascade.info.family,
                "mode": mode,
                "scene": keys[scene_index],
                "candidates": s.candidates,
                "dropped": s.candidates_dropped,
                "planner_calls": s.planner_calls,
                "feasible_found": s.feasible_found,
                "first_feasible_grasp": first.grasp_index if first else -1,
                "waypoints": int(np.asarray(first.trajectory).shape[0]) if first else 0,
                "classifier_ms": round(1e3 * s.classifier_seconds, 3),
                "planner_ms": round(1e3 * s.planner_seconds, 3),
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
