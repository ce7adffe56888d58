# SPDX-License-Identifier: Apache-2.0
"""Collision benchmark: exact checks/s of mofeas vs pybullet on the same configurations.

The Panda against a 20k-point tabletop cloud at 1 cm (``mofeas.collision.tabletop_cloud``), with the
table half-space and without it, in CPU time of one thread (robust to other jobs on the machine):

* mofeas with the early-out (conservative sphere covers first, FCL only where they touch),
* mofeas with the early-out off (every link against FCL's octree, half-space and every checked pair),
* both again with ``RobotGeometry(panda, solid_links=False)``: link meshes as triangle surfaces (the
  representation before solid convex links; it misses obstacles wholly inside a link), for comparison,
* pybullet 3.2.7 with the same URDF/STL meshes, the occupied voxels as one static box mesh and the
  table as a plane; ``getClosestPoints(distance=0)`` against the scene and for each SRDF-checked pair.

All three run on the same random in-limit configurations in the same process; the verdict mix
(fraction colliding) and the agreement with pybullet are printed too. This is a measurement, not a test.

Usage: ``python tools/bench_collision.py [--configs 1000] [--repeat 40]``; ``run(report)`` appends its
rows (dicts) to ``report``; ``tools/bench_core.py`` calls ``main([])``.
"""

from __future__ import annotations

import argparse
import pathlib
import tempfile
import time
import xml.etree.ElementTree as ET

import mofeas
import numpy as np
from mofeas.collision import tabletop_cloud

RESOLUTION = 0.01


class PybulletChecker:
    """The shipped Panda in pybullet (DIRECT), against a voxel box mesh and an optional table plane."""

    def __init__(
        self, points: np.ndarray, table_plane, point_obstacles: tuple[np.ndarray, float] | None = None
    ):
        """``points``: the scene cloud, as 1 cm voxel boxes. ``point_obstacles``: (points [N, 3], radius) judged
        as points, each a sphere of that radius (the jaw rule's target points; tests/python/oracles/reference_labeller.py)."""
        import pybullet

        self.p = pybullet
        self.client = pybullet.connect(pybullet.DIRECT)
        description = mofeas.asset_dir()
        urdf = (description / "urdf" / "panda.urdf").read_text()
        urdf = urdf.replace("package://panda_description/", str(description) + "/")
        self._tmp = tempfile.TemporaryDirectory()
        urdf_path = pathlib.Path(self._tmp.name) / "panda_abs.urdf"
        urdf_path.write_text(urdf)
        self.robot = pybullet.loadURDF(str(urdf_path), useFixedBase=True, physicsClientId=self.client)
        self.joint = {}
        self.link = {"panda_link0": -1}
        for j in range(pybullet.getNumJoints(self.robot, physicsClientId=self.client)):
            info = pybullet.getJointInfo(self.robot, j, physicsClientId=self.client)
            self.joint[info[1].decode()] = j
            self.link[info[12].decode()] = j
        self.arm = [self.joint[f"panda_joint{i}"] for i in range(1, 8)]
        self.fingers = [self.joint["panda_finger_joint1"], self.joint["panda_finger_joint2"]]
        srdf = ET.parse(description / "srdf" / "panda.srdf").getroot()
        allowed = {frozenset((d.get("link1"), d.get("link2"))) for d in srdf.findall("disable_collisions")}
        links = [
            "panda_link0",
            *[f"panda_link{i}" for i in range(1, 8)],
            "panda_hand",
            "panda_leftfinger",
            "panda_rightfinger",
        ]
        self.pairs = [
            (self.link[a], self.link[b])
            for i, a in enumerate(links)
            for b in links[i + 1 :]
            if frozenset((a, b)) not in allowed
        ]
        voxels = np.unique(
            np.floor(np.asarray(points).reshape(-1, 3) * (1.0 / RESOLUTION)).astype(np.int64), axis=0
        )
        corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
        vertices = (voxels[:, None, :] + corners[None]).reshape(-1, 3) * RESOLUTION
        faces = np.array(
            [
                [0, 1, 3],
                [0, 3, 2],
                [4, 6, 7],
                [4, 7, 5],
                [0, 4, 5],
                [0, 5, 1],
                [2, 3, 7],
                [2, 7, 6],
                [0, 2, 6],
                [0, 6, 4],
                [1, 5, 7],
                [1, 7, 3],
            ]
        )
        indices = (faces[None] + 8 * np.arange(len(voxels))[:, None, None]).reshape(-1)
        self.scene = None  # no voxel (a scene of the target alone)
        if len(voxels):
            shape = pybullet.createCollisionShape(
                pybullet.GEOM_MESH,
                vertices=vertices.tolist(),
                indices=indices.tolist(),
                flags=pybullet.GEOM_FORCE_CONCAVE_TRIMESH,
                physicsClientId=self.client,
            )
            self.scene = pybullet.createMultiBody(0, shape, physicsClientId=self.client)
        self.table = None
        if table_plane is not None:
            # Only a horizontal table is needed here: solid below z = -d.
            assert np.allclose(table_plane[:3], [0, 0, 1])
            plane = pybullet.createCollisionShape(pybullet.GEOM_PLANE, physicsClientId=self.client)
            self.table = pybullet.createMultiBody(
                0, plane, basePosition=[0, 0, -table_plane[3]], physicsClientId=self.client
            )
        self.voxel_count = len(voxels)
        self.points_body = None
        if point_obstacles is not None and len(point_obstacles[0]) > 0:
            centres, radius = np.asarray(point_obstacles[0], float), float(point_obstacles[1])
            shapes = pybullet.createCollisionShapeArray(
                shapeTypes=[pybullet.GEOM_SPHERE] * len(centres),
                radii=[radius] * len(centres),
                collisionFramePositions=centres.tolist(),
                physicsClientId=self.client,
            )
            self.points_body = pybullet.createMultiBody(0, shapes, physicsClientId=self.client)

    def is_valid(self, q: np.ndarray, opening: float) -> bool:
        p, c = self.p, self.client
        for j, value in zip(self.arm, q):
            p.resetJointState(self.robot, j, value, physicsClientId=c)
        for j in self.fingers:
            p.resetJointState(self.robot, j, opening / 2, physicsClientId=c)
        if self.scene is not None and p.getClosestPoints(self.robot, self.scene, 0.0, physicsClientId=c):
            return False
        if self.table is not None and p.getClosestPoints(self.robot, self.table, 0.0, physicsClientId=c):
            return False
        if self.points_body is not None and p.getClosestPoints(
            self.robot, self.points_body, 0.0, physicsClientId=c
        ):
            return False
        for a, b in self.pairs:
            if p.getClosestPoints(self.robot, self.robot, 0.0, a, b, physicsClientId=c):
                return False
        return True

    def close(self):
        self.p.disconnect(self.client)
        self._tmp.cleanup()


def _rate(function, count: int) -> tuple[float, object]:
    # CPU time of this (single-threaded) process: robust to other jobs sharing the machine's cores.
    start = time.process_time()
    result = function()
    return count / max(time.process_time() - start, 1e-9), result


def run(report: list | None = None, configs: int = 1000, repeat: int = 40, seed: int = 0) -> list[dict]:
    """Runs the benchmark, prints a table and returns (and appends to ``report``) one dict per row."""
    panda = mofeas.load_panda()
    points, table_plane = tabletop_cloud(20000, seed=seed)
    rng = np.random.default_rng(seed + 1)
    q = rng.uniform(panda.lower_limits, panda.upper_limits, (configs, 7))
    opening = 0.04
    # A harder, labeller-like mix: configurations whose TCP is over the table and low (z < 0.25 m).
    pool = rng.uniform(panda.lower_limits, panda.upper_limits, (40 * configs, 7))
    tcp = panda.fk(pool)[:, :3, 3]
    over = (tcp[:, 0] > 0.25) & (tcp[:, 0] < 0.95) & (np.abs(tcp[:, 1]) < 0.55) & (tcp[:, 2] < 0.25)
    q_low = pool[over][:configs]
    surface = mofeas.RobotGeometry(panda, solid_links=False)
    rows = []
    q_all = q
    for label, plane, q in (
        ("cloud + table", table_plane, q_all),
        ("cloud only", None, q_all),
        ("TCP low over table", table_plane, q_low),
    ):
        start = time.perf_counter()
        scene = mofeas.Scene.from_points(points, resolution_m=RESOLUTION, table_plane=plane)
        build_s = time.perf_counter() - start
        fast = mofeas.CollisionChecker(panda, scene)  # builds the distance field once
        exact = mofeas.CollisionChecker(panda, scene, early_out=False)
        tiled = np.tile(q, (repeat, 1))
        fast_rate, verdict = _rate(lambda: fast.is_valid_batch(tiled, opening), len(tiled))
        verdict = verdict[: len(q)]
        exact_rate, exact_verdict = _rate(lambda: exact.is_valid_batch(q, opening), len(q))
        assert np.array_equal(verdict, exact_verdict), "early-out changed a verdict"
        surface_fast = mofeas.CollisionChecker(surface, scene)
        surface_exact = mofeas.CollisionChecker(surface, scene, early_out=False)
        surface_rate, surface_verdict = _rate(lambda: surface_fast.is_valid_batch(tiled, opening), len(tiled))
        surface_verdict = surface_verdict[: len(q)]
        surface_exact_rate, _ = _rate(lambda: surface_exact.is_valid_batch(q, opening), len(q))
        wide = rng.uniform(panda.lower_limits, panda.upper_limits, (100000, 7))
        wide_rate, wide_verdict = _rate(lambda: fast.is_valid_batch(wide, opening), len(wide))
        bullet = PybulletChecker(points, plane)
        bullet_rate, bullet_verdict = _rate(
            lambda: np.array([bullet.is_valid(x, opening) for x in q]), len(q)
        )
        bullet.close()
        row = {
            "scene": label,
            "configurations": len(q),
            "points": len(points),
            "voxels": scene.occupied_leaf_count,
            "scene_build_ms": 1e3 * build_s,
            "colliding_fraction": float(1 - verdict.mean()),
            "colliding_fraction_100k": float(1 - wide_verdict.mean()),
            "mofeas_early_out_checks_per_s": fast_rate,
            "mofeas_early_out_100k_checks_per_s": wide_rate,
            "mofeas_exact_checks_per_s": exact_rate,
            "surface_early_out_checks_per_s": surface_rate,
            "surface_exact_checks_per_s": surface_exact_rate,
            "solid_vs_surface_disagreements": int((verdict != surface_verdict).sum()),
            "pybullet_checks_per_s": bullet_rate,
            "agreement_with_pybullet": float((verdict == bullet_verdict).mean()),
        }
        rows.append(row)
    print(
        f"\nPanda vs a {len(points)}-point tabletop cloud at {RESOLUTION * 100:.0f} cm, checks per CPU-second "
        f"on one thread, "
        f"{configs} random in-limit configurations (opening {opening} m), the same ones for all checkers;\n"
        f"'TCP low over table': {len(q_low)} random configurations with the TCP over the table below z = 0.25 m"
    )
    header = (
        f"{'scene':<19} {'mix (coll.)':>11} {'early-out/s':>12} {'exact FCL/s':>12} {'pybullet/s':>11} "
        f"{'early/exact':>11} {'early/pyb':>10} {'exact/pyb':>10} {'agree pyb':>9}"
    )
    print(header)
    print("-" * len(header))
    for r in rows[:3]:
        print(
            f"{r['scene']:<19} {100 * r['colliding_fraction']:>10.1f}% {r['mofeas_early_out_checks_per_s']:>12,.0f} "
            f"{r['mofeas_exact_checks_per_s']:>12,.0f} {r['pybullet_checks_per_s']:>11,.0f} "
            f"{r['mofeas_early_out_checks_per_s'] / r['mofeas_exact_checks_per_s']:>10.0f}x "
            f"{r['mofeas_early_out_checks_per_s'] / r['pybullet_checks_per_s']:>9.0f}x "
            f"{r['mofeas_exact_checks_per_s'] / r['pybullet_checks_per_s']:>9.1f}x "
            f"{100 * r['agreement_with_pybullet']:>8.1f}%"
        )
    print("solid convex links (the default) vs triangle-surface links (solid_links=False), same run:")
    for r in rows[:3]:
        print(
            f"  {r['scene']:<19} early-out {r['mofeas_early_out_checks_per_s']:>10,.0f}/s solid, "
            f"{r['surface_early_out_checks_per_s']:>10,.0f}/s surface; exact {r['mofeas_exact_checks_per_s']:>8,.0f}/s "
            f"solid, {r['surface_exact_checks_per_s']:>8,.0f}/s surface; verdicts differ on "
            f"{r['solid_vs_surface_disagreements']}/{r['configurations']}"
        )
    for r in rows[:2]:
        print(
            f"{r['scene']}: {r['voxels']} voxels, scene built in {r['scene_build_ms']:.1f} ms; early-out on 100k "
            f"other configurations: {r['mofeas_early_out_100k_checks_per_s']:,.0f}/s "
            f"({100 * r['colliding_fraction_100k']:.1f}% colliding)"
        )
    # The labeller's other query: the gripper alone at TCP poses close to the table and its objects.
    scene = mofeas.Scene.from_points(points, resolution_m=RESOLUTION, table_plane=table_plane)
    poses = np.tile(panda.fk(q_low), (repeat // 4 or 1, 1, 1))
    fast = mofeas.CollisionChecker(panda, scene)
    exact = mofeas.CollisionChecker(panda, scene, early_out=False)
    gripper_fast, hits = _rate(lambda: fast.gripper_in_collision_batch(poses, opening), len(poses))
    gripper_exact, exact_hits = _rate(
        lambda: exact.gripper_in_collision_batch(poses[: len(q_low)], opening), len(q_low)
    )
    assert np.array_equal(hits[: len(q_low)], exact_hits)
    surface_fast = mofeas.CollisionChecker(surface, scene)
    surface_exact = mofeas.CollisionChecker(surface, scene, early_out=False)
    surface_gripper_fast, _ = _rate(
        lambda: surface_fast.gripper_in_collision_batch(poses, opening), len(poses)
    )
    surface_gripper_exact, _ = _rate(
        lambda: surface_exact.gripper_in_collision_batch(poses[: len(q_low)], opening), len(q_low)
    )
    gripper_row = {
        "scene": "gripper alone, TCP low over table",
        "configurations": len(q_low),
        "colliding_fraction": float(hits[: len(q_low)].mean()),
        "mofeas_early_out_checks_per_s": gripper_fast,
        "mofeas_exact_checks_per_s": gripper_exact,
        "surface_early_out_checks_per_s": surface_gripper_fast,
        "surface_exact_checks_per_s": surface_gripper_exact,
    }
    rows.append(gripper_row)
    print(
        f"gripper alone at those {len(q_low)} TCP poses ({100 * gripper_row['colliding_fraction']:.1f}% colliding): "
        f"{gripper_fast:,.0f}/s with the early-out, {gripper_exact:,.0f}/s exact FCL "
        f"({gripper_fast / gripper_exact:.0f}x); surface links: {surface_gripper_fast:,.0f}/s early-out, "
        f"{surface_gripper_exact:,.0f}/s exact"
    )
    if report is not None:
        report.extend(rows)
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", type=int, default=1000, help="configurations shared by all checkers")
    parser.add_argument("--repeat", type=int, default=40, help="repetitions of them for the early-out timing")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    run(None, args.configs, args.repeat, args.seed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
