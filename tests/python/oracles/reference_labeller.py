# SPDX-License-Identifier: Apache-2.0
"""An independent reference labeller: frankik analytic IK + pybullet collision + pybullet-planning's
RRT-Connect (or a small numpy RRT-Connect), for label agreement in tests and benchmarks. It shares no code with mofeas' C++
labeller (only the grasp -> TCP formula of docs/shard-format.md and the shipped URDF).

Stages in the paper's order, like mofeas (docs/labeller.md), with its own choices:
* ik: every analytic solution within the Panda limits (q7 sampled over its range);
* pregrasp_ik: for each grasp solution (nearest to home first), the analytic solution at the standoff
  closest to it, collision-free in pybullet;
* path: pybullet-planning 0.6.1's ``rrt_connect`` (the paper's oracle, by default; ``planner="numpy"``
  selects the small numpy RRT-Connect below) home -> pre-grasp, ``max_iterations`` iterations, samples from a
  seeded numpy generator, extensions interpolated every ``edge_resolution_rad`` (no step range, as in
  pybullet-planning), collision by pybullet with the SRDF pairs passed explicitly (tools/bench_collision.py);
* approach: 21 poses, each the analytic solution closest to the previous one, joint jump <= 0.25 rad,
  collision-free.

The pybullet scene is rebuilt per grasp under the target-exclusion rule (docs/labeller.md):
* ``rule="ball"`` (the paper's): without the points within ``epsilon_m`` of t, every other point a 1 cm voxel;
* ``rule="jaw"`` (mofeas' default): the grasp's target's points inside the jaw region are dropped, its other
  points are spheres of radius ``target_clearance_m``, and every other object's points 1 cm voxels. The jaw
  region is computed here from the URDF's finger and hand collision geometry (ElementTree + trimesh) posed by
  pybullet's forward kinematics at the grasp's opening, in the TCP frame (pybullet's ``panda_hand_tcp``):
  |x| <= the fingers' largest |x|, |y| < the fingers' smallest |y| (the pads' inner faces), the hand's
  largest z < z <= the fingers' largest z.
"""

from __future__ import annotations

import functools
import importlib.util
import pathlib
import xml.etree.ElementTree as ET

import mofeas
import numpy as np
from mofeas import labelling

_TOOLS = pathlib.Path(__file__).resolve().parents[3] / "tools"


def _pybullet_checker_class():
    spec = importlib.util.spec_from_file_location("bench_collision", _TOOLS / "bench_collision.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.PybulletChecker


class AnalyticIk:
    """frankik's analytic IK for the Panda at the hand TCP, over all branches and sampled q7."""

    def __init__(self, robot):
        import frankik

        self.frankik = frankik
        self.tcp_offset_inv = np.linalg.inv(frankik.FrankaKinematics.FrankaHandTCPOffset)
        self.lower, self.upper = np.asarray(robot.lower_limits), np.asarray(robot.upper_limits)

    def _within(self, q) -> bool:
        return bool(np.all(np.isfinite(q)) and np.all(q >= self.lower) and np.all(q <= self.upper))

    def all_solutions(self, tcp_pose: np.ndarray, samples: int = 90) -> np.ndarray:
        flange = tcp_pose @ self.tcp_offset_inv
        found = [
            q
            for q7 in np.linspace(self.lower[6] + 1e-3, self.upper[6] - 1e-3, samples)
            for q in self.frankik.ik_full(flange, None, q7, False)
            if self._within(q)
        ]
        return np.array(found).reshape(-1, 7)

    def closest(self, tcp_pose: np.ndarray, q_previous: np.ndarray) -> np.ndarray | None:
        flange = tcp_pose @ self.tcp_offset_inv
        best = None
        for q7 in np.clip(q_previous[6] + np.linspace(-0.3, 0.3, 31), self.lower[6], self.upper[6]):
            for q in self.frankik.ik_full(flange, q_previous, q7, False):
                if self._within(q) and (
                    best is None or np.abs(q - q_previous).max() < np.abs(best - q_previous).max()
                ):
                    best = q
        return best


def _pybullet_planning_rrt_connect():
    import warnings

    with warnings.catch_warnings():
        # pybullet_planning 0.6.1 imports scipy.spatial.kdtree (deprecated namespace) at import time.
        warnings.simplefilter("ignore", DeprecationWarning)
        from pybullet_planning.motion_planners.rrt_connect import rrt_connect as planner
    return planner


def pybullet_planning_rrt_connect(
    valid,
    start,
    goal,
    lower,
    upper,
    rng,
    max_iterations: int,
    edge_resolution_rad: float = 0.05,
    max_time_s: float = float("inf"),
):
    """pybullet-planning's RRT-Connect. Returns (path or None, iterations used = samples drawn).
    ``max_time_s`` is only a safety cap (pybullet-planning's ``max_time``); the budget is the iterations."""
    planner = _pybullet_planning_rrt_connect()
    samples = [0]

    def sample_fn():
        samples[0] += 1
        return tuple(rng.uniform(lower, upper))

    def distance_fn(a, b):
        return float(np.linalg.norm(np.subtract(b, a)))

    def extend_fn(a, b):
        a, b = np.asarray(a, float), np.asarray(b, float)
        n = max(1, int(np.ceil(np.abs(b - a).max() / edge_resolution_rad)))
        return [tuple(a + (k / n) * (b - a)) for k in range(1, n + 1)]

    def collision_fn(q):
        return not valid(np.asarray(q, float))

    path = planner(
        tuple(start),
        tuple(goal),
        distance_fn,
        sample_fn,
        extend_fn,
        collision_fn,
        max_iterations=max_iterations,
        max_time=max_time_s,
    )
    if path is None:
        return None, samples[0]
    return np.array(path, dtype=float), samples[0]


def rrt_connect(
    valid,
    start,
    goal,
    lower,
    upper,
    rng,
    max_iterations: int,
    edge_resolution_rad: float = 0.05,
    max_time_s: float = float("inf"),
):
    """Plain RRT-Connect (linear nearest-neighbour scan). Returns (path or None, iterations used)."""
    step = 0.2 * float(np.linalg.norm(upper - lower))
    trees = [([np.asarray(start, float)], [-1]), ([np.asarray(goal, float)], [-1])]

    def edge_free(a, b):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / edge_resolution_rad)))
        return all(valid(a + (k / n) * (b - a)) for k in range(1, n + 1))

    def extend(tree, target):
        nodes, parents = tree
        index = int(np.argmin([np.linalg.norm(n - target) for n in nodes]))
        near = nodes[index]
        d = np.linalg.norm(target - near)
        new = target if d <= step else near + (step / d) * (target - near)
        if not edge_free(near, new):
            return "trapped", None
        nodes.append(new)
        parents.append(index)
        return ("reached" if d <= step else "advanced"), len(nodes) - 1

    def branch(tree, index):
        nodes, parents = tree
        out = []
        while index >= 0:
            out.append(nodes[index])
            index = parents[index]
        return out

    for iteration in range(1, max_iterations + 1):
        a, b = (trees[0], trees[1]) if iteration % 2 else (trees[1], trees[0])
        status, new = extend(a, rng.uniform(lower, upper))
        if status == "trapped":
            continue
        target = a[0][new]
        connect = "advanced"
        while connect == "advanced":
            connect, other = extend(b, target)
        if connect == "reached":
            from_a, from_b = branch(a, new), branch(b, other)
            path = from_a[::-1] + from_b[1:]
            if a is trees[1]:
                path = path[::-1]
            return np.array(path), iteration
    return None, max_iterations


@functools.lru_cache(maxsize=4)
def _urdf_collision_vertices(description: pathlib.Path) -> dict[str, np.ndarray]:
    """Collision vertices of the hand and the two fingers, each in its URDF link frame: box corners from the
    ``<box>`` elements (with their ``<origin>``), mesh vertices from the ``<mesh>`` STL files (trimesh)."""
    import trimesh

    def rotation(rpy):
        r, p, y = rpy
        rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
        ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
        rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
        return rz @ ry @ rx

    root = ET.parse(description / "urdf" / "panda.urdf").getroot()
    out = {}
    for link in root.findall("link"):
        name = link.get("name")
        if name not in ("panda_hand", "panda_leftfinger", "panda_rightfinger"):
            continue
        vertices = []
        for collision in link.findall("collision"):
            origin = collision.find("origin")
            xyz = np.array(
                [float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()]
            )
            rpy = [float(v) for v in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()]
            geometry = collision.find("geometry")[0]
            if geometry.tag == "box":
                half = np.array([float(v) for v in geometry.get("size").split()]) / 2
                local = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
            elif geometry.tag == "mesh":
                path = geometry.get("filename").replace(
                    "package://panda_description/", str(description) + "/"
                )
                local = np.asarray(trimesh.load(path).vertices)
            else:
                raise ValueError(f"{name}: unexpected collision geometry {geometry.tag}")
            vertices.append(local @ rotation(rpy).T + xyz)
        out[name] = np.concatenate(vertices)
    return out


def jaw_region(checker, opening: float) -> dict[str, float]:
    """The jaw region at ``opening`` (module docstring), from pybullet's link frames of ``checker``'s robot."""
    p, c = checker.p, checker.client
    for j in checker.fingers:
        p.resetJointState(checker.robot, j, opening / 2, physicsClientId=c)

    def frame(name):  # the URDF link frame (not the inertial frame) in the world
        if checker.link[name] == -1:
            raise ValueError(name)
        state = p.getLinkState(
            checker.robot, checker.link[name], computeForwardKinematics=True, physicsClientId=c
        )
        T = np.eye(4)
        T[:3, :3] = np.array(p.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        T[:3, 3] = state[4]
        return T

    tcp_inv = np.linalg.inv(frame("panda_hand_tcp"))
    in_tcp = {}
    for name, vertices in _urdf_collision_vertices(mofeas.asset_dir()).items():
        T = tcp_inv @ frame(name)
        in_tcp[name] = vertices @ T[:3, :3].T + T[:3, 3]
    fingers = np.concatenate([in_tcp["panda_leftfinger"], in_tcp["panda_rightfinger"]])
    return {
        "half_breadth_m": float(np.abs(fingers[:, 0]).max()),
        "half_gap_m": float(np.abs(fingers[:, 1]).min()),
        "palm_z_m": float(in_tcp["panda_hand"][:, 2].max()),
        "tip_z_m": float(fingers[:, 2].max()),
    }


class ReferenceLabeller:
    """Independent labels for the grasps of one scene (table frame = robot base frame here), under the paper's
    ``rule="ball"`` or mofeas' default ``rule="jaw"`` (module docstring)."""

    def __init__(
        self,
        points,
        object_ids,
        *,
        rule: str = "ball",
        epsilon_m=0.03,
        target_clearance_m=0.001,
        table_z=-0.002,
        edge_resolution_rad=0.05,
        planner: str = "pybullet_planning",
    ):
        if planner not in ("pybullet_planning", "numpy"):
            raise ValueError(f"planner must be 'pybullet_planning' or 'numpy', got {planner!r}")
        if rule not in ("ball", "jaw"):
            raise ValueError(f"rule must be 'ball' or 'jaw', got {rule!r}")
        self.plan = pybullet_planning_rrt_connect if planner == "pybullet_planning" else rrt_connect
        self.robot = mofeas.load_panda()
        self.ik = AnalyticIk(self.robot)
        ids = np.asarray(object_ids)
        self.points, self.ids = np.asarray(points)[ids >= 0], ids[ids >= 0]
        self._probe = None  # a robot-only pybullet scene for the jaw region (rule "jaw"), made once
        self.rule, self.target_clearance_m = rule, target_clearance_m
        self.epsilon_m, self.table_z, self.edge_resolution_rad = epsilon_m, table_z, edge_resolution_rad
        self.checker_class = _pybullet_checker_class()
        self.home = np.asarray(mofeas.HOME)

    def obstacles(self, grasp) -> tuple[np.ndarray, np.ndarray]:
        """(points judged as 1 cm voxels, points judged as spheres of ``target_clearance_m``) for ``grasp``."""
        if self.rule == "ball":
            kept = self.points[np.linalg.norm(self.points - grasp[13:16], axis=1) > self.epsilon_m]
            return kept, np.zeros((0, 3))
        target = self.ids == int(round(float(grasp[16])))
        if self._probe is None:
            self._probe = self.checker_class(np.zeros((0, 3)), None)
        region = jaw_region(self._probe, min(float(grasp[1]), self.robot.max_opening))
        tcp = labelling.grasp_tcp_pose(np.asarray(grasp, dtype=np.float64))
        local = (self.points[target] - tcp[:3, 3]) @ tcp[:3, :3]
        inside = (
            (np.abs(local[:, 0]) <= region["half_breadth_m"])
            & (np.abs(local[:, 1]) < region["half_gap_m"])
            & (local[:, 2] > region["palm_z_m"])
            & (local[:, 2] <= region["tip_z_m"])
        )
        return self.points[~target], self.points[target][~inside]

    def close(self) -> None:
        if self._probe is not None:
            self._probe.close()
            self._probe = None

    def checker(self, grasp):
        voxels, spheres = self.obstacles(grasp)
        return self.checker_class(
            voxels,
            np.array([0.0, 0.0, 1.0, -self.table_z]),
            point_obstacles=(spheres, self.target_clearance_m),
        )

    def label(self, grasp, *, max_iterations=10000, seed=0, max_time_s=float("inf")) -> dict:
        width = float(grasp[1])
        checker = self.checker(grasp)
        try:
            return self._label(checker, grasp, width, max_iterations, seed, max_time_s)
        finally:
            checker.close()

    def _label(self, checker, grasp, width, max_iterations, seed, max_time_s) -> dict:
        def valid(q):
            return checker.is_valid(q, width)

        tcp = labelling.grasp_tcp_pose(grasp)
        pre = labelling.grasp_tcp_pose(grasp, standoff_m=0.10)
        solutions = self.ik.all_solutions(tcp)
        result = {"stage": "ik", "iterations": 0, "solutions": len(solutions), "trajectory": None}
        if len(solutions) == 0:
            return result
        order = np.argsort(np.abs(solutions - self.home).max(axis=1))
        q_pre = None
        for q_grasp in solutions[order]:
            candidate = self.ik.closest(pre, q_grasp)
            if candidate is not None and valid(candidate):
                q_pre = candidate
                break
        if q_pre is None:
            result["stage"] = "pregrasp_ik"
            return result
        result["q_pre"] = q_pre
        if not valid(self.home):
            result["stage"] = "path"
            return result
        rng = np.random.default_rng(seed)
        path, iterations = self.plan(
            valid,
            self.home,
            q_pre,
            self.ik.lower,
            self.ik.upper,
            rng,
            max_iterations,
            self.edge_resolution_rad,
            max_time_s,
        )
        result["iterations"] = iterations
        if path is None:
            result["stage"] = "path"
            return result
        q, approach = q_pre, []
        for s in np.linspace(0.0, 1.0, 21)[1:]:
            step = pre.copy()
            step[:3, 3] = (1 - s) * pre[:3, 3] + s * tcp[:3, 3]
            q_next = self.ik.closest(step, q)
            if q_next is None or np.abs(q_next - q).max() > 0.25 or not valid(q_next):
                result["stage"] = "approach_collision"
                return result
            approach.append(q_next)
            q = q_next
        result["stage"] = "none"
        result["trajectory"] = np.concatenate([path, np.array(approach)])
        return result
