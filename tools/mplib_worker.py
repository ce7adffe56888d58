# SPDX-License-Identifier: Apache-2.0
"""mplib 0.2.1 path-stage worker for tools/bench_labeller.py. Runs in its own venv (mplib pins numpy<2):
``.venv-mplib/bin/python tools/mplib_worker.py IN.npz OUT.npz``.

IN.npz: ``urdf``, ``srdf`` (paths), ``home`` (7,), ``goals`` (Q, 7), ``widths`` (Q,), ``points`` (P, 3),
``offsets`` (Q + 1,: query q's obstacle points are points[offsets[q]:offsets[q + 1]]), ``time_s``,
``resolution_m``, ``range_rad``. OUT.npz: ``solved`` (Q,) bool, ``status`` (Q,) str, ``seconds`` (Q,).
The raw planner (``planner.planner.plan``, OMPL RRTConnect, no simplification, no time parameterisation)
is budgeted by time only; mplib does not reject an in-collision goal up front, so the goal is checked first.
"""

from __future__ import annotations

import sys
import time

import numpy as np


def main(argv: list[str]) -> int:
    import mplib

    data = np.load(argv[0])
    planner = mplib.Planner(
        urdf=str(data["urdf"]),
        srdf=str(data["srdf"]),
        move_group="panda_hand_tcp",
        new_package_keyword="../../",
    )
    solved, status, seconds = [], [], []
    for q, goal in enumerate(data["goals"]):
        width = float(data["widths"][q])
        planner.update_point_cloud(
            data["points"][data["offsets"][q] : data["offsets"][q + 1]],
            resolution=float(data["resolution_m"]),
        )
        start = time.perf_counter()

        def collides(q7):
            state = np.concatenate([q7, [width / 2, width / 2]])
            return bool(
                planner.check_for_env_collision(state=state) or planner.check_for_self_collision(state=state)
            )

        if collides(goal):
            solved.append(False)
            status.append("invalid goal")
        elif collides(data["home"]):
            solved.append(False)
            status.append("invalid start")
        else:
            planner.robot.set_qpos(np.concatenate([data["home"], [width / 2, width / 2]]), True)
            result, _ = planner.planner.plan(
                np.asarray(data["home"], float),
                [np.asarray(goal, float)],
                time=float(data["time_s"]),
                range=float(data["range_rad"]),
                simplify=False,
            )
            solved.append(result == "Exact solution")
            status.append(str(result))
        seconds.append(time.perf_counter() - start)
    np.savez(argv[1], solved=np.array(solved, dtype=bool), status=np.array(status), seconds=np.array(seconds))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
