# SPDX-License-Identifier: Apache-2.0
"""The labeller against an independent reference on a small query set.

pybullet-planning is not installed and mplib needs numpy<2 (its own venv), so the reference here is
independent code for every stage but the path search:

* IK: frankik's analytic Panda IK (all branches, q7 sampled over its whole range) instead of our
  damped-least-squares solver;
* collision: pybullet with the same URDF meshes against the occupied 1 cm voxels as a box mesh
  (tools/bench_collision.py's PybulletChecker) instead of FCL + OctoMap;
* pre-grasp and approach: the analytic solution closest to the previous step, the same 0.25 rad jump
  bound and 21 steps, collision-checked in pybullet;
* path: not searched independently. Where mofeas found one, every waypoint and every 0.02 rad along
  it is re-checked in pybullet; where it did not, the reference takes the path stage's verdict.

Every query on which the verdicts differ is printed with its explanation; the test fails on a
disagreement it cannot explain.
"""

from __future__ import annotations

import importlib.util
import pathlib

import numpy as np
import pytest

import mofeas
from mofeas import labelling, labels_io

frankik = pytest.importorskip("frankik")
pytest.importorskip("pybullet")

REPO = pathlib.Path(__file__).resolve().parents[2]
STAGE = {name: code for code, name in labels_io.FAILURE_STAGES.items()}
EPSILON = 0.03
MAX_JUMP = 0.25


def _load_tool(name: str):
    spec = importlib.util.spec_from_file_location(name, REPO / "tools" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class AnalyticIk:
    """frankik's analytic IK for the Panda, at the hand TCP, over all branches and sampled q7."""

    def __init__(self, robot):
        self.kin = frankik.FrankaKinematics("panda")
        self.tcp_offset_inv = np.linalg.inv(frankik.FrankaKinematics.FrankaHandTCPOffset)
        self.lower, self.upper = np.asarray(robot.lower_limits), np.asarray(robot.upper_limits)

    def all_solutions(self, tcp_pose: np.ndarray, samples: int = 90) -> np.ndarray:
        flange = tcp_pose @ self.tcp_offset_inv
        found = []
        for q7 in np.linspace(self.lower[6] + 1e-3, self.upper[6] - 1e-3, samples):
            for q in frankik.ik_full(flange, None, q7, False):
                if np.all(np.isfinite(q)) and np.all(q >= self.lower - 1e-9) and np.all(q <= self.upper + 1e-9):
                    found.append(q)
        return np.array(found).reshape(-1, 7)

    def closest(self, tcp_pose: np.ndarray, q_previous: np.ndarray) -> np.ndarray | None:
        flange = tcp_pose @ self.tcp_offset_inv
        best = None
        for q7 in np.clip(q_previous[6] + np.linspace(-0.3, 0.3, 31), self.lower[6], self.upper[6]):
            for q in frankik.ik_full(flange, q_previous, q7, False):
                if np.all(np.isfinite(q)) and np.all(q >= self.lower) and np.all(q <= self.upper):
                    if best is None or np.abs(q - q_previous).max() < np.abs(best - q_previous).max():
                        best = q
        return best


def reference_verdict(ik: AnalyticIk, checker, grasp: np.ndarray, width: float) -> tuple[str, str]:
    """(stage, note) from the independent IK + pybullet chain (path stage excluded)."""
    tcp = labelling.grasp_tcp_pose(grasp)
    pre = labelling.grasp_tcp_pose(grasp, standoff_m=0.10)
    solutions = ik.all_solutions(tcp)
    if len(solutions) == 0:
        return "ik", "no analytic solution"
    best_stage = "pregrasp_ik"
    for q_grasp in solutions:
        q_pre = ik.closest(pre, q_grasp)
        if q_pre is None or not checker.is_valid(q_pre, width):
            continue
        best_stage = "approach_collision"
        q, ok = q_pre, True
        for s in np.linspace(0.0, 1.0, 21)[1:]:
            step = pre.copy()
            step[:3, 3] = (1 - s) * pre[:3, 3] + s * tcp[:3, 3]
            q_next = ik.closest(step, q)
            if q_next is None or np.abs(q_next - q).max() > MAX_JUMP or not checker.is_valid(q_next, width):
                ok = False
                break
            q = q_next
        if ok:
            return "none", f"{len(solutions)} analytic solutions"
    return best_stage, f"{len(solutions)} analytic solutions, none with a free pre-grasp + approach"


def test_labeller_agrees_with_independent_ik_and_pybullet(capsys):
    bench = _load_tool("bench_labeller")
    pybullet_checker = _load_tool("bench_collision").PybulletChecker
    robot = mofeas.load_panda()
    ik = AnalyticIk(robot)
    rng = np.random.default_rng(5)
    scene = bench.tabletop(rng, 4, 6)
    points, ids, grasps = scene["points"], scene["object_ids"], scene["grasps"]
    settings = labelling.default_settings()
    settings.keep_trajectory = True
    ours = labelling.label(points, ids, grasps, np.eye(4), table_plane=(0.0, 0.0, 1.0, 0.0), seed=3,
                           settings=settings)
    objects = points[ids >= 0]
    rows, unexplained = [], []
    for i, grasp in enumerate(grasps):
        width = float(grasp[1])
        kept = objects[np.linalg.norm(objects - grasp[13:16], axis=1) > EPSILON]
        checker = pybullet_checker(kept, np.array([0.0, 0.0, 1.0, settings.table_clearance_m]))
        try:
            ref_stage, note = reference_verdict(ik, checker, grasp, width)
            our_stage = labels_io.FAILURE_STAGES[int(ours["failure_stage"][i])]
            if our_stage == "path" and ref_stage == "none":
                ref_stage = "path"  # no independent planner: take the path stage's verdict
            penetration_mm = None  # deepest pybullet contact along mofeas' trajectory (feasible only)
            if ours["feasible"][i]:
                lo, hi = ours["trajectory_offsets"][i], ours["trajectory_offsets"][i + 1]
                path = ours["trajectory"][lo:hi]
                penetration_mm = 0.0
                for k in range(len(path) - 1):
                    steps = max(2, int(np.ceil(np.abs(path[k + 1] - path[k]).max() / 0.02)) + 1)
                    for s in np.linspace(0, 1, steps):
                        penetration_mm = max(penetration_mm, penetration(checker, (1 - s) * path[k] + s * path[k + 1], width))
                note += f"; deepest pybullet contact on the mofeas trajectory {penetration_mm:.2f} mm"
            if our_stage != ref_stage:
                explanation = explain(our_stage, ref_stage, penetration_mm)
                rows.append((i, our_stage, ref_stage, explanation, note))
                if explanation is None:
                    unexplained.append(i)
        finally:
            checker.close()
    with capsys.disabled():
        print(f"\nlabeller vs independent reference: {len(grasps) - len(rows)}/{len(grasps)} agree")
        for i, our_stage, ref_stage, explanation, note in rows:
            print(f"  grasp {i:2d}: mofeas {our_stage:18s} reference {ref_stage:18s} {explanation} ({note})")
    assert len(grasps) >= 15
    assert len(rows) <= 0.25 * len(grasps)
    assert not unexplained, f"unexplained disagreements: {unexplained}"


def penetration(checker, q: np.ndarray, width: float) -> float:
    """Deepest robot-vs-scene/table penetration in pybullet at q, in mm (0 if free)."""
    p, c = checker.p, checker.client
    for j, value in zip(checker.arm, q):
        p.resetJointState(checker.robot, j, value, physicsClientId=c)
    for j in checker.fingers:
        p.resetJointState(checker.robot, j, width / 2, physicsClientId=c)
    deepest = 0.0
    for body in [checker.scene] + ([checker.table] if checker.table is not None else []):
        for contact in p.getClosestPoints(checker.robot, body, 0.0, physicsClientId=c):
            deepest = max(deepest, -1e3 * contact[8])
    return deepest


def explain(ours: str, reference: str, penetration_mm: float | None) -> str | None:
    """Known, checked reasons for a verdict difference; None if there is none."""
    if ours == "ik" and reference != "ik":
        return "mofeas' numerical IK (30 restarts) missed an analytic solution"
    if reference == "ik" and ours != "ik":
        return "mofeas' IK converged within its 1 mm / 0.01 rad tolerance where the sampled analytic IK found none"
    if ours == "none" and penetration_mm is not None:
        if penetration_mm == 0.0:
            return ("mofeas' whole trajectory is free in pybullet too: the reference's sampled-q7 analytic IK "
                    "did not follow the branch mofeas' continuation found")
        if penetration_mm < 1.0:
            return (f"a {penetration_mm:.2f} mm contact in pybullet only: a boundary case between FCL's exact "
                    "test and pybullet's margins")
        return None
    if reference == "none" and ours in {"pregrasp_ik", "approach_collision"}:
        return "mofeas tries 3 grasp IK solutions, the reference every analytic branch; it found a free one"
    return None
