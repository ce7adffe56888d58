# SPDX-License-Identifier: Apache-2.0
"""Collision benchmark: exact checks/s of mofeas vs pybullet on the same configurations.

The Panda against a 20k-point tabletop cloud at 1 cm (``mofeas.collision.tabletop_cloud``), with the
table half-space and without it, on one core:

* mofeas with the early-out (conservative sphere covers first, FCL only where they touch),
* mofeas with the early-out off (every link against FCL's octree, half-space and every checked pair),
* pybullet 3.2.7 with the same URDF/STL meshes, the occupied voxels as one static box mesh and the
  table as a plane; ``getClosestPoints(distance=0)`` against the scene and for each SRDF-checked pair.

All three run on the same random in-limit configurations in the same process; the verdict mix
(fraction colliding) and the agreement with pybullet are printed too. This is a measurement, not a test.

Usage: ``python tools/bench_collision.py [--configs 1000] [--repeat 40]``; ``run(report)`` appends its
rows (dicts) to ``report`` for ``tools/bench_core.py``.
"""

from __future__ import annotations

import argparse
import pathlib
import tempfile
import time
import xml.etree.ElementTree as ET

import numpy as np

import mofeas
from mofeas.collision import tabletop_cloud

RESOLUTION = 0.01


class PybulletChecker:
    """The shipped Panda in pybullet (DIRECT), against a voxel box mesh and an optional table plane."""

    def __init__(self, points: np.ndarray, table_plane):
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
        links = ["panda_link0", *[f"panda_link{i}" for i in range(1, 8)], "panda_hand", "panda_leftfinger", "panda_rightfinger"]
        self.pairs = [
            (self.link[a], self.link[b])
            for i, a in enumerate(links)
            for b in links[i + 1 :]
            if frozenset((a, b)) not in allowed
        ]
        voxels = np.unique(np.floor(points * (1.0 / RESOLUTION)).astype(np.int64), axis=0)
        corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
        vertices = (voxels[:, None, :] + corners[None]).reshape(-1, 3) * RESOLUTION
        faces = np.array(
            [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
             [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
        )
        indices = (faces[None] + 8 * np.arange(len(voxels))[:, None, None]).reshape(-1)
        shape = pybullet.createCollisionShape(
            pybullet.GEOM_MESH, vertices=vertices.tolist(), indices=indices.tolist(),
            flags=pybullet.GEOM_FORCE_CONCAVE_TRIMESH, physicsClientId=self.client,
        )
        self.scene = pybullet.createMultiBody(0, shape, physicsClientId=self.client)
        self.table = None
        if table_plane is not None:
            # Only a horizontal table is needed here: solid below z = -d.
            assert np.allclose(table_plane[:3], [0, 0, 1])
            plane = pybullet.createCollisionShape(pybullet.GEOM_PLANE, physicsClientId=self.client)
            self.table = pybullet.createMultiBody(0, plane, basePosition=[0, 0, -table_plane[3]], physicsClientId=self.client)
        self.voxel_count = len(voxels)

    def is_valid(self, q: np.ndarray, opening: float) -> bool:
        p, c = self.p, self.client
        for j, value in zip(self.arm, q):
            p.resetJointState(self.robot, j, value, physicsClientId=c)
        for j in self.fingers:
            p.resetJointState(self.robot, j, opening / 2, physicsClientId=c)
        if p.getClosestPoints(self.robot, self.scene, 0.0, physicsClientId=c):
            return False
        if self.table is not None and p.getClosestPoints(self.robot, self.table, 0.0, physicsClientId=c):
            return False
        for a, b in self.pairs:
            if p.getClosestPoints(self.robot, self.robot, 0.0, a, b, physicsClientId=c):
                return False
        return True

    def close(self):
        self.p.disconnect(self.client)
        self._tmp.cleanup()


def _rate(function, count: int) -> tuple[float, object]:
    start = time.perf_counter()
    result = function()
    return count / (time.perf_counter() - start), result


def run(report: list | None = None, configs: int = 1000, repeat: int = 40, seed: int = 0) -> list[dict]:
    """Runs the benchmark, prints a table and returns (and appends to ``report``) one dict per row."""
    panda = mofeas.load_panda()
    points, table_plane = tabletop_cloud(20000, seed=seed)
    rng = np.random.default_rng(seed + 1)
    q = rng.uniform(panda.lower_limits, panda.upper_limits, (configs, 7))
    opening = 0.04
    rows = []
    for label, plane in (("cloud + table", table_plane), ("cloud only", None)):
        start = time.perf_counter()
        scene = mofeas.Scene.from_points(points, resolution_m=RESOLUTION, table_plane=plane)
        build_s = time.perf_counter() - start
        fast = mofeas.CollisionChecker(panda, scene)  # builds the distance field once
        exact = mofeas.CollisionChecker(panda, scene, early_out=False)
        tiled = np.tile(q, (repeat, 1))
        fast_rate, verdict = _rate(lambda: fast.is_valid_batch(tiled, opening), len(tiled))
        verdict = verdict[:configs]
        exact_rate, exact_verdict = _rate(lambda: exact.is_valid_batch(q, opening), configs)
        assert np.array_equal(verdict, exact_verdict), "early-out changed a verdict"
        wide = rng.uniform(panda.lower_limits, panda.upper_limits, (100000, 7))
        wide_rate, wide_verdict = _rate(lambda: fast.is_valid_batch(wide, opening), len(wide))
        bullet = PybulletChecker(points, plane)
        bullet_rate, bullet_verdict = _rate(lambda: np.array([bullet.is_valid(x, opening) for x in q]), configs)
        bullet.close()
        row = {
            "scene": label,
            "points": len(points),
            "voxels": scene.occupied_leaf_count,
            "scene_build_ms": 1e3 * build_s,
            "colliding_fraction": float(1 - verdict.mean()),
            "colliding_fraction_100k": float(1 - wide_verdict.mean()),
            "mofeas_early_out_checks_per_s": fast_rate,
            "mofeas_early_out_100k_checks_per_s": wide_rate,
            "mofeas_exact_checks_per_s": exact_rate,
            "pybullet_checks_per_s": bullet_rate,
            "agreement_with_pybullet": float((verdict == bullet_verdict).mean()),
        }
        rows.append(row)
    print(f"\nPanda vs a {len(points)}-point tabletop cloud at {RESOLUTION * 100:.0f} cm, one core, "
          f"{configs} random in-limit configurations (opening {opening} m), same configurations for all")
    header = f"{'scene':<14} {'mix (coll.)':>11} {'early-out/s':>12} {'exact FCL/s':>12} {'pybullet/s':>11} " \
             f"{'early/exact':>11} {'early/pyb':>10} {'exact/pyb':>10} {'agree pyb':>9}"
    print(header)
    print("-" * len(header))
    for r in rows:
        print(f"{r['scene']:<14} {100 * r['colliding_fraction']:>10.1f}% {r['mofeas_early_out_checks_per_s']:>12,.0f} "
              f"{r['mofeas_exact_checks_per_s']:>12,.0f} {r['pybullet_checks_per_s']:>11,.0f} "
              f"{r['mofeas_early_out_checks_per_s'] / r['mofeas_exact_checks_per_s']:>10.0f}x "
              f"{r['mofeas_early_out_checks_per_s'] / r['pybullet_checks_per_s']:>9.0f}x "
              f"{r['mofeas_exact_checks_per_s'] / r['pybullet_checks_per_s']:>9.1f}x "
              f"{100 * r['agreement_with_pybullet']:>8.1f}%")
    for r in rows:
        print(f"{r['scene']}: {r['voxels']} voxels, scene built in {r['scene_build_ms']:.1f} ms; early-out on 100k "
              f"other configurations: {r['mofeas_early_out_100k_checks_per_s']:,.0f}/s "
              f"({100 * r['colliding_fraction_100k']:.1f}% colliding)")
    if report is not None:
        report.extend(rows)
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", type=int, default=1000, help="configurations shared by all checkers")
    parser.add_argument("--repeat", type=int, default=40, help="repetitions of them for the early-out timing")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    run(None, args.configs, args.repeat, args.seed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
