# SPDX-License-Identifier: Apache-2.0
"""Probe: do static fixtures (a shelf, a raised cubby, an open-top bin) on the table make the labeller's
RRT-Connect stage fail, i.e. grasps that pass grasp IK and a collision-free pre-grasp IK but whose
home -> pre-grasp query exhausts the 10,000-iteration budget?

Per seed: one fixture (boxes sampled on their surfaces every 5 mm, table frame, robot base 0.5 m behind the
table centre as in mofeas.data.scenes), box objects inside it (and optionally around it), grasps on the
objects whose gripper alone is collision-free against everything but the target (closing axis along a box
axis, approach inside an azimuth/elevation cone pointing away from the robot), labelled with
``mofeas.labelling.label`` (one thread, default settings except ``--ik-candidates``). Fixture points get
object id 99 so the labeller keeps them as obstacles. Prints the failure-stage histogram, per-stage mean
times, the planner-iteration tail and the grasps that failed at the path stage. A fixture through the
robot's home pose is refused (every query would fail at the planner's start check). ``--sweep N`` labels N
random shelves/cubbies (one seed each) and prints the five with the largest path-failure share.

This is a measurement, not a test. Usage::

    python experiments/probe_fixture_paths.py --seeds 5 \\
        --config '{"kind": "shelf", "x0": -0.08, "depth": 0.36, "half_width": 0.26, "height": 0.37}'
    python experiments/probe_fixture_paths.py --sweep 60
"""

from __future__ import annotations

import argparse
import json

import mofeas
import numpy as np
from mofeas import io, labelling

BASE_OFFSET_X_M = 0.5
DEFAULTS = {
    "kind": "shelf",  # shelf | cubby (raised floor) | bin (open top) | none (same objects, no fixture)
    "x0": 0.05,  # front edge (table frame x, m)
    "depth": 0.3,
    "half_width": 0.25,
    "height": 0.3,  # underside of the top board (shelf, cubby) or wall height (bin)
    "floor": 0.0,  # cubby: top of the raised floor board
    "board_m": 0.02,
    "back": True,
    "objects_inside": 4,
    "objects_outside": 0,
    "grasps_per_object": 25,
    "min_depth_inside": 0.04,  # objects start this far behind the front edge
    "azimuth_rad": 0.8,  # approach azimuth within +-this of +x (away from the robot)
    "elevation_rad": 0.5,  # approach elevation within [-this, 0] (0 = horizontal, -pi/2 = top-down)
    "yaw": 0.0,  # fixture (and the objects inside) turned by this about its centre; 0 = open toward the robot
    "y0": 0.0,  # fixture centre moved sideways by this
}


def place(c: dict, p: np.ndarray) -> np.ndarray:
    """Fixture frame (built at yaw 0, y 0) -> table frame: turn by ``yaw`` about the centre, then shift
    sideways by ``y0``."""
    centre = np.array([c["x0"] + c["depth"] / 2, 0.0, 0.0])
    cy, sy = np.cos(c["yaw"]), np.sin(c["yaw"])
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    return (np.asarray(p, float).reshape(-1, 3) - centre) @ rz.T + centre + np.array([0.0, c["y0"], 0.0])


def box_surface(lo, hi, step: float = 0.005) -> np.ndarray:
    """Points on the six faces of an axis-aligned box, ``step`` apart."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    parts = []
    for axis in range(3):
        u, v = [i for i in range(3) if i != axis]
        a, b = np.meshgrid(
            np.arange(lo[u], hi[u] + 1e-9, step), np.arange(lo[v], hi[v] + 1e-9, step), indexing="ij"
        )
        for value in (lo[axis], hi[axis]):
            p = np.zeros((a.size, 3))
            p[:, u], p[:, v], p[:, axis] = a.ravel(), b.ravel(), value
            parts.append(p)
    return np.unique(np.round(np.concatenate(parts), 6), axis=0)


def fixture_points(c: dict) -> np.ndarray:
    x0, d, hw, h, t = c["x0"], c["depth"], c["half_width"], c["height"], c["board_m"]
    if c["kind"] == "none":
        return np.zeros((0, 3))
    if c["kind"] == "bin":
        t = 0.01
        walls = [
            ([x0 - t, -hw - t, 0], [x0, hw + t, h]),
            ([x0 + d, -hw - t, 0], [x0 + d + t, hw + t, h]),
            ([x0, -hw - t, 0], [x0 + d, -hw, h]),
            ([x0, hw, 0], [x0 + d, hw + t, h]),
        ]
        return np.concatenate([box_surface(lo, hi) for lo, hi in walls])
    boxes = [
        ([x0, -hw, h], [x0 + d, hw, h + t]),  # top board
        ([x0, -hw - t, 0], [x0 + d, -hw, h + t]),  # side walls
        ([x0, hw, 0], [x0 + d, hw + t, h + t]),
    ]
    if c["back"]:
        boxes.append(([x0 + d - t, -hw, 0], [x0 + d, hw, h]))
    if c["kind"] == "cubby":
        boxes.append(([x0, -hw, c["floor"] - t], [x0 + d, hw, c["floor"]]))
    return np.concatenate([box_surface(lo, hi) for lo, hi in boxes])


def build(c: dict, rng: np.random.Generator):
    """(points, object_ids, grasps [G, 17]) of one probe scene, table frame."""
    floor = c["floor"] if c["kind"] == "cubby" else 0.0
    fix = place(c, fixture_points(c))
    points, ids, boxes = [fix], [np.full(len(fix), 99, np.int32)], []
    n_in, n_out = c["objects_inside"], c["objects_outside"]
    for k in range(n_in + n_out):
        size = rng.uniform([0.03, 0.03, 0.05], [0.06, 0.06, min(0.14, c["height"] - floor - 0.08)])
        if k < n_in:
            centre = [
                rng.uniform(c["x0"] + c["min_depth_inside"], c["x0"] + c["depth"] - 0.06),
                rng.uniform(-c["half_width"] + 0.05, c["half_width"] - 0.05),
                floor + size[2] / 2,
            ]
            centre = place(c, centre)[0]
        else:
            side = rng.choice([-1, 1]) * rng.uniform(c["half_width"] + 0.08, 0.4)
            centre = [rng.uniform(-0.15, 0.3), side, size[2] / 2]
        centre = np.asarray(centre)
        p = box_surface(centre - size / 2, centre + size / 2)
        points.append(p)
        ids.append(np.full(len(p), k, np.int32))
        boxes.append((centre, size, k < n_in))
    xs, ys = np.meshgrid(np.arange(-0.35, 0.35, 0.02), np.arange(-0.45, 0.45, 0.02), indexing="ij")
    table = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1)
    points.append(table)
    ids.append(np.full(len(table), -1, np.int32))
    P, ids_all = np.concatenate(points), np.concatenate(ids)

    robot = mofeas.load_panda()
    to_base = np.array([BASE_OFFSET_X_M, 0.0, 0.0])
    home = mofeas.CollisionChecker(
        robot, mofeas.Scene.from_points(P[ids_all >= 0] + to_base, table_plane=(0.0, 0.0, 1.0, 0.01))
    )
    if not home.is_valid(mofeas.HOME, robot.max_opening):
        # The planner starts at home: a fixture through the home pose fails every query at the path stage.
        contacts = home.contacts(mofeas.HOME, 0.04)
        raise ValueError(f"the home configuration collides with the scene: {contacts}")
    grasps = []
    for k, (centre, size, inside) in enumerate(boxes):
        others = (ids_all >= 0) & (ids_all != k)
        checker = mofeas.CollisionChecker(
            robot, mofeas.Scene.from_points(P[others] + to_base, table_plane=(0.0, 0.0, 1.0, 0.0))
        )
        got = 0
        for _ in range(3000):
            if got == c["grasps_per_object"]:
                break
            axis = int(rng.integers(0, 2))  # closing along the box's x or y axis
            if size[axis] > 0.07:
                continue
            y = np.eye(3)[axis] * rng.choice([-1, 1])
            az = rng.uniform(-c["azimuth_rad"], c["azimuth_rad"]) + (c["yaw"] if inside else 0.0)
            el = rng.uniform(-c["elevation_rad"], 0.0)
            x = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
            x -= x.dot(y) * y
            if np.linalg.norm(x) < 0.3:
                continue
            x /= np.linalg.norm(x)
            row = np.zeros(17, np.float32)
            row[:4] = [1.0, min(0.08, size[axis] + 0.015), 0.02, rng.uniform(0.01, 0.03)]
            row[4:13] = np.stack([x, y, np.cross(x, y)], axis=1).reshape(-1)
            row[13:16] = centre - np.min((size / 2) / np.maximum(np.abs(x), 1e-9)) * x  # box entry point
            row[16] = k
            tcp = labelling.grasp_tcp_pose(row)
            tcp[:3, 3] += to_base
            if not checker.gripper_in_collision(tcp, float(row[1])):
                grasps.append(row)
                got += 1
    if not grasps:
        raise ValueError("no collision-free grasp on any object")
    return P, ids_all, np.stack(grasps)


def random_config(rng: np.random.Generator) -> dict:
    """A random shelf or raised cubby a Panda could reach into, with a wide approach cone."""
    c = dict(DEFAULTS)
    c.update(
        kind=str(rng.choice(["shelf", "cubby"])),
        x0=float(rng.uniform(-0.2, 0.1)),
        depth=float(rng.uniform(0.25, 0.4)),
        half_width=float(rng.uniform(0.15, 0.3)),
        back=bool(rng.random() < 0.7),
        azimuth_rad=float(rng.uniform(0.5, 1.6)),
        elevation_rad=float(rng.uniform(0.3, 1.2)),
        yaw=float(rng.uniform(-0.7, 0.7)) if rng.random() < 0.5 else 0.0,
        y0=float(rng.uniform(-0.25, 0.25)),
        min_depth_inside=float(rng.uniform(0.04, 0.15)),
    )
    c["floor"] = float(rng.uniform(0.08, 0.25)) if c["kind"] == "cubby" else 0.0
    c["height"] = c["floor"] + float(rng.uniform(0.2, 0.4))
    return c


def label_config(c: dict, seeds, settings):
    base = np.eye(4)
    base[0, 3] = -BASE_OFFSET_X_M
    stages, seconds, iterations, path_rows = [], [], [], []
    for seed in seeds:
        P, ids_all, G = build(c, np.random.default_rng(seed))
        r = labelling.label(P, ids_all, G, base, threads=1, settings=settings)
        stages.append(r.failure_stage)
        seconds.append(r.stage_seconds)
        iterations.append(r.iterations)
        path_rows += [G[g] for g in np.flatnonzero(r.failure_stage == io.FAILURE_STAGES.index("path"))]
    return np.concatenate(stages), np.concatenate(seconds), np.concatenate(iterations), path_rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", default="{}", help="JSON overrides of DEFAULTS")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--sweep", type=int, default=0, help="label this many random configs (1 seed each)")
    parser.add_argument("--sweep-seed", type=int, default=0)
    parser.add_argument("--ik-candidates", type=int, default=None, help="LabelSettings.ik_candidates")
    args = parser.parse_args()
    c = dict(DEFAULTS, **json.loads(args.config))
    settings = labelling.default_settings()
    if args.ik_candidates is not None:
        settings.ik_candidates = args.ik_candidates
    if args.sweep:
        rng = np.random.default_rng(args.sweep_seed)
        totals: dict[str, int] = {}
        rows = []
        for k in range(args.sweep):
            c = random_config(rng)
            try:
                st, _, _, _ = label_config(c, [k], settings)
            except ValueError as error:  # no grasp survived the sampler
                print(f"config {k}: skipped ({error})")
                continue
            counts = {io.FAILURE_STAGES[v]: int((st == v).sum()) for v in np.unique(st)}
            for name, count in counts.items():
                totals[name] = totals.get(name, 0) + count
            rows.append((counts.get("path", 0) / len(st), k, c, counts))
            print(f"config {k}: {counts}", flush=True)
        n = sum(totals.values())
        print(
            f"sweep total over {len(rows)} configs, {n} grasps: "
            + ", ".join(f"{name} {100 * v / n:.1f}%" for name, v in sorted(totals.items()))
        )
        for frac, k, c, _counts in sorted(rows, key=lambda r: -r[0])[:5]:
            print(f"  config {k}: path {100 * frac:.1f}% {json.dumps(c)}")
        return
    st, sec, it, path_rows = label_config(c, range(args.seeds), settings)
    n = len(st)
    print(f"config {json.dumps(c)}, ik_candidates {settings.ik_candidates}, {args.seeds} seeds, {n} grasps")
    for s in np.unique(st):
        m = st == s
        mean_ms = 1e3 * sec[m].sum(1).mean()
        print(
            f"  {io.FAILURE_STAGES[s]:20s} {m.sum():5d} ({100 * m.mean():5.1f}%)  mean {mean_ms:7.1f} ms"
            f"  per stage [ik, pre, path, approach] {np.round(1e3 * sec[m].mean(0), 1).tolist()} ms"
        )
    planned = np.isin(st, [io.FAILURE_STAGES.index(k) for k in ("none", "path", "approach_collision")])
    if planned.any():
        q = it[planned]
        print(
            f"  planner runs {planned.sum()}: iterations median {np.median(q):.0f},"
            f" p99 {np.percentile(q, 99):.0f}, max {q.max()}, > 1000: {(q > 1000).sum()}"
        )
    for row in path_rows:
        print(
            f"  path failure: t - front {row[13] - c['x0']:.3f} m, y {row[14]:.3f}, z {row[15]:.3f},"
            f" approach {np.round(row[4:13].reshape(3, 3)[:, 0], 2).tolist()}"
        )


if __name__ == "__main__":
    main()
