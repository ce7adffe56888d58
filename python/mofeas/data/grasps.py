# SPDX-License-Identifier: Apache-2.0
"""Grasp candidates for the synthetic benchmark.

1. Antipodal sampling on each object mesh: a surface point, a ray into the object inside the friction cone,
   the exit point; the pair must fit the Panda's 8 cm opening.
2. Friction-cone check: the minimal friction coefficient for which the closing line lies in both contact
   cones, ``mu_min = tan(max angle)``; keep ``mu_min <= 0.4``; ``score = 1.1 - mu_min`` (GraspNet's rule).
3. Approach directions around the closing axis; the grasp point ``t`` is where the approach line through the
   contact midpoint enters the object, ``depth`` puts the contacts on the finger pads (GraspNet depths
   0.01-0.04 m).
4. Gripper-vs-scene collision: points filling the Panda hand and finger collision boxes (dimensions from the
   shipped ``panda.urdf``) must lie outside every object (open3d occupancy) and above the table.
5. Joint voxel-FPS downsampling in SE(3) that mixes quality rank with farthest-point selection.
"""

from __future__ import annotations

import dataclasses
import functools
import xml.etree.ElementTree as ET

import numpy as np
import trimesh

from mofeas import grasp as grasp_rule
from mofeas.grasp import pack_grasps
from mofeas.io.shards import PANDA_MAX_OPENING_M

GRASP_HEIGHT_M = 0.02


@dataclasses.dataclass(frozen=True)
class GraspSettings:
    surface_samples: int = 160  # per object
    approach_angles: int = 8
    friction_max: float = 0.4
    max_contact_width_m: float = PANDA_MAX_OPENING_M - 0.004
    width_margin_m: float = 0.01
    depths_m: tuple[float, ...] = (0.01, 0.02, 0.03, 0.04)
    max_upward_approach: float = 0.0  # reject approaches whose x has a z component above this (from below)
    collision_margin_m: float = 0.0015
    finger_point_spacing_m: float = 0.0025
    hand_point_spacing_m: float = 0.004
    max_candidates_per_object: int = 600  # after the friction check, before collision checking
    per_object: int = 20  # at most this many grasps per (cloud, object)
    voxel_m: float = 0.01
    rotation_weight_m_per_rad: float = 0.03
    quality_weight: float = 0.35


@dataclasses.dataclass
class GraspCandidates:
    """Collision-free antipodal grasps of one object, table frame."""

    object_id: int
    rotation: np.ndarray  # [N, 3, 3] columns: approach x, closing y, z
    translation: np.ndarray  # [N, 3] t (surface entry point)
    width: np.ndarray  # [N]
    depth: np.ndarray  # [N]
    score: np.ndarray  # [N]
    mu_min: np.ndarray  # [N]
    contacts: np.ndarray  # [N, 2, 3]

    def __len__(self) -> int:
        return len(self.score)

    def subset(self, idx) -> GraspCandidates:
        return GraspCandidates(
            self.object_id,
            self.rotation[idx],
            self.translation[idx],
            self.width[idx],
            self.depth[idx],
            self.score[idx],
            self.mu_min[idx],
            self.contacts[idx],
        )

    @staticmethod
    def concatenate(parts: list[GraspCandidates]) -> GraspCandidates:
        return GraspCandidates(
            parts[0].object_id,
            *(
                np.concatenate([getattr(p, f) for p in parts])
                for f in ("rotation", "translation", "width", "depth", "score", "mu_min", "contacts")
            ),
        )

    def to_array(self) -> np.ndarray:
        return pack_grasps(
            self.rotation,
            self.translation,
            self.width,
            self.depth,
            self.score,
            np.full(len(self), self.object_id),
            GRASP_HEIGHT_M,
        )


# ---------------------------------------------------------------------------------------------------------
# the Panda hand


@dataclasses.dataclass(frozen=True)
class HandBox:
    """A collision box in the TCP frame for opening 0; ``finger`` is +1 (left, moves +y), -1 (right), 0 hand."""

    centre: tuple[float, float, float]
    size: tuple[float, float, float]
    rotation: tuple[tuple[float, ...], ...]
    finger: int


def _rpy(r, p, y) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


@functools.cache
def panda_hand_boxes() -> tuple[HandBox, ...]:
    """Hand (bounding box of ``hand.stl``) and the 4+4 finger boxes of the shipped URDF, in the TCP frame."""
    from mofeas.robot import asset_dir

    urdf = asset_dir() / "urdf" / "panda.urdf"
    root = ET.parse(urdf).getroot()
    joints = {j.get("name"): j for j in root.iter("joint")}

    def origin_z(joint):
        return float(joint.find("origin").get("xyz").split()[2])

    tcp_z = origin_z(joints["panda_hand_tcp_joint"])
    finger_z = origin_z(joints["panda_finger_joint1"])
    boxes = []
    for link in root.iter("link"):
        name = link.get("name")
        if name not in ("panda_leftfinger", "panda_rightfinger"):
            continue
        side = 1 if name == "panda_leftfinger" else -1
        for col in link.findall("collision"):
            box = col.find("geometry/box")
            if box is None:
                continue
            org = col.find("origin")
            xyz = [float(v) for v in org.get("xyz").split()]
            rpy = [float(v) for v in org.get("rpy", "0 0 0").split()]
            size = tuple(float(v) for v in box.get("size").split())
            centre = (xyz[0], xyz[1], xyz[2] + finger_z - tcp_z)
            boxes.append(HandBox(centre, size, tuple(map(tuple, _rpy(*rpy))), side))
    hand = trimesh.load(asset_dir() / "meshes" / "collision" / "hand.stl", force="mesh")
    lo, hi = hand.bounds
    centre = tuple((lo + hi) / 2 + np.array([0.0, 0.0, -tcp_z]))
    boxes.append(HandBox(centre, tuple(hi - lo), tuple(map(tuple, np.eye(3))), 0))
    if len(boxes) != 9:
        raise ValueError(f"{urdf}: expected 8 finger collision boxes, found {len(boxes) - 1}")
    return tuple(boxes)


def _box_points(size, spacing, margin, surface_only) -> np.ndarray:
    axes = [
        np.linspace(-(s / 2 + margin), s / 2 + margin, max(2, int(np.ceil((s + 2 * margin) / spacing)) + 1))
        for s in size
    ]
    g = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    if surface_only:
        on = np.zeros(len(g), bool)
        for k in range(3):
            on |= np.isclose(np.abs(g[:, k]), size[k] / 2 + margin)
        g = g[on]
    return g


@functools.cache
def _gripper_templates(finger_spacing, hand_spacing, margin):
    finger_pts, finger_side, hand_pts = [], [], []
    for box in panda_hand_boxes():
        R = np.asarray(box.rotation)
        if box.finger == 0:
            pts = _box_points(box.size, hand_spacing, margin, surface_only=True) @ R.T + box.centre
            hand_pts.append(pts)
        else:
            pts = _box_points(box.size, finger_spacing, margin, surface_only=False) @ R.T + box.centre
            finger_pts.append(pts)
            finger_side.append(np.full(len(pts), box.finger))
    return np.concatenate(finger_pts), np.concatenate(finger_side), np.concatenate(hand_pts)


def gripper_points(width: float, settings: GraspSettings = GraspSettings()) -> np.ndarray:
    """Points filling the (slightly inflated) hand and finger boxes in the TCP frame at jaw opening ``width``."""
    fp, side, hp = _gripper_templates(
        settings.finger_point_spacing_m, settings.hand_point_spacing_m, settings.collision_margin_m
    )
    fp = fp.copy()
    fp[:, 1] += side * width / 2
    return np.concatenate([fp, hp])


def tcp_poses(
    rotation: np.ndarray, translation: np.ndarray, depth: np.ndarray, standoff_m: float = 0.0
) -> np.ndarray:
    """The labeller's TCP poses of the candidates (``mofeas.grasp.tcp_poses``, the one rule)."""
    return grasp_rule.tcp_poses(rotation, translation, depth, standoff_m)


@functools.cache
def _box_templates(finger_spacing, hand_spacing, margin):
    """Per box: (local points [n,3], local corners [8,3], finger side); fingers at opening 0."""
    out = []
    for box in panda_hand_boxes():
        R = np.asarray(box.rotation)
        spacing = hand_spacing if box.finger == 0 else finger_spacing
        pts = _box_points(box.size, spacing, margin, surface_only=box.finger == 0) @ R.T + box.centre
        half = np.asarray(box.size) / 2 + margin
        corners = (
            np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
        ) @ R.T
        out.append((pts, corners + box.centre, box.finger))
    return tuple(out)


class SceneCollider:
    """Gripper-vs-scene test: points filling the hand and finger boxes must be outside every object (open3d
    occupancy) and the boxes above the table plane. Boxes whose bounds miss every object are skipped."""

    def __init__(self, meshes: list[trimesh.Trimesh]):
        import open3d as o3d

        self._o3d = o3d
        self.raycaster = o3d.t.geometry.RaycastingScene()
        for m in meshes:
            self.raycaster.add_triangles(
                o3d.core.Tensor(np.asarray(m.vertices, np.float32)),
                o3d.core.Tensor(np.asarray(m.faces, np.uint32)),
            )
        self.bounds = np.array([m.bounds for m in meshes]).reshape(-1, 2, 3)

    def in_collision(self, tcp: np.ndarray, widths: np.ndarray, settings: GraspSettings) -> np.ndarray:
        """[N] bool for TCP poses [N, 4, 4] with jaw openings [N]."""
        n = len(tcp)
        hits = np.zeros(n, dtype=bool)
        R, t = tcp[:, :3, :3], tcp[:, :3, 3]
        Rt = np.transpose(R, (0, 2, 1))
        for pts, corners, side in _box_templates(
            settings.finger_point_spacing_m, settings.hand_point_spacing_m, settings.collision_margin_m
        ):
            shift = np.zeros((n, 1, 3))
            shift[:, 0, 1] = side * widths / 2
            wc = np.matmul(corners[None] + shift, Rt) + t[:, None]  # [n, 8, 3]
            hits |= wc[:, :, 2].min(axis=1) < 0.0
            lo, hi = wc.min(axis=1), wc.max(axis=1)
            if len(self.bounds) == 0:
                continue
            overlap = (
                (lo[:, None] <= self.bounds[None, :, 1]) & (hi[:, None] >= self.bounds[None, :, 0])
            ).all(2)
            todo = np.flatnonzero(overlap.any(axis=1) & ~hits)
            for start in range(0, len(todo), 512):
                sel = todo[start : start + 512]
                world = np.matmul(pts[None] + shift[sel], Rt[sel]) + t[sel, None]
                q = self._o3d.core.Tensor(world.reshape(-1, 3).astype(np.float32))
                occ = self.raycaster.compute_occupancy(q).numpy().reshape(len(sel), -1) > 0.5
                hits[sel] |= occ.any(axis=1)
        return hits


# ---------------------------------------------------------------------------------------------------------
# antipodal sampling


def _perp_basis(y: np.ndarray):
    a = np.where(np.abs(y[:, 2:3]) < 0.9, np.array([[0.0, 0.0, 1.0]]), np.array([[1.0, 0.0, 0.0]]))
    u = np.cross(y, a)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(y, u)
    return u, v


def friction_coefficient(contacts: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Minimal mu for which the closing line is inside both friction cones. Normals point outwards.

    Args:
        contacts: [N, 2, 3] contact points p1, p2. normals: [N, 2, 3] outward unit normals at them.
    """
    axis = contacts[:, 1] - contacts[:, 0]
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    # The jaw at p1 pushes along +axis, the one at p2 along -axis; each must lie in the cone around -normal.
    c1 = np.clip(np.einsum("ij,ij->i", axis, -normals[:, 0]), -1.0, 1.0)
    c2 = np.clip(np.einsum("ij,ij->i", -axis, -normals[:, 1]), -1.0, 1.0)
    angle = np.maximum(np.arccos(c1), np.arccos(c2))
    return np.where(angle < np.pi / 2, np.tan(np.minimum(angle, np.pi / 2 - 1e-9)), np.inf)


def sample_antipodal(
    mesh: trimesh.Trimesh, object_id: int, rng: np.random.Generator, settings: GraspSettings = GraspSettings()
) -> GraspCandidates:
    """Antipodal grasp candidates (before collision checking) on one mesh in the table frame."""
    import open3d as o3d

    caster = o3d.t.geometry.RaycastingScene()
    caster.add_triangles(
        o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
        o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)),
    )
    n = settings.surface_samples
    p1, face = trimesh.sample.sample_surface(mesh, n, seed=int(rng.integers(0, 2**31 - 1)))
    n1 = mesh.face_normals[face]
    # ray into the object, tilted inside the friction cone
    tilt = np.arctan(settings.friction_max) * 0.8 * np.sqrt(rng.random(n))
    u, v = _perp_basis(-n1)
    phi = rng.uniform(0, 2 * np.pi, n)
    d = (-n1) * np.cos(tilt)[:, None] + (u * np.cos(phi)[:, None] + v * np.sin(phi)[:, None]) * np.sin(tilt)[
        :, None
    ]
    rays = np.concatenate([p1 + 2e-4 * d, d], axis=1).astype(np.float32)
    hit = caster.cast_rays(o3d.core.Tensor(rays))
    t_hit = hit["t_hit"].numpy().astype(np.float64)
    n2 = hit["primitive_normals"].numpy().astype(np.float64)
    ok = np.isfinite(t_hit)
    p2 = p1 + (2e-4 + np.where(ok, t_hit, 0.0))[:, None] * d
    contacts = np.stack([p1, p2], axis=1)
    normals = np.stack([n1, n2], axis=1)
    width_c = np.linalg.norm(p2 - p1, axis=1)
    ok &= (width_c > 0.004) & (width_c <= settings.max_contact_width_m)
    mu = np.full(n, np.inf)
    mu[ok] = friction_coefficient(contacts[ok], normals[ok])
    ok &= mu <= settings.friction_max
    contacts, mu, width_c = contacts[ok], mu[ok], width_c[ok]
    m = len(mu)
    empty = GraspCandidates(
        object_id,
        np.zeros((0, 3, 3)),
        np.zeros((0, 3)),
        np.zeros(0),
        np.zeros(0),
        np.zeros(0),
        np.zeros(0),
        np.zeros((0, 2, 3)),
    )
    if m == 0:
        return empty
    y = contacts[:, 1] - contacts[:, 0]
    y /= width_c[:, None]
    mid = contacts.mean(axis=1)
    a, b = _perp_basis(y)
    k = settings.approach_angles
    theta = rng.uniform(0, 2 * np.pi / k, m)[:, None] + np.arange(k)[None] * 2 * np.pi / k  # [m, k]
    x = a[:, None] * np.cos(theta)[..., None] + b[:, None] * np.sin(theta)[..., None]  # [m, k, 3]
    x = x.reshape(-1, 3)
    yy = np.repeat(y, k, axis=0)
    mid_r = np.repeat(mid, k, axis=0)
    keep = x[:, 2] <= settings.max_upward_approach
    # entry point of the approach line through the contact midpoint
    back = 0.15
    rays = np.concatenate([mid_r - back * x, x], axis=1).astype(np.float32)
    t_in = caster.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().astype(np.float64)
    keep &= np.isfinite(t_in) & (t_in <= back)
    entry_depth = back - np.where(np.isfinite(t_in), t_in, back)
    depths = np.asarray(settings.depths_m)
    depth = np.ceil((entry_depth + 0.003) / 0.01 - 1e-9) * 0.01
    depth = np.clip(depth, depths.min(), None)
    keep &= depth <= depths.max() + 1e-9
    idx = np.flatnonzero(keep)
    if len(idx) == 0:
        return empty
    x, yy = x[idx], yy[idx]
    z = np.cross(x, yy)
    R = np.stack([x, yy, z], axis=2)
    t = mid_r[idx] - entry_depth[idx, None] * x
    src = idx // k
    width = np.minimum(width_c[src] + settings.width_margin_m, PANDA_MAX_OPENING_M)
    return GraspCandidates(object_id, R, t, width, depth[idx], 1.1 - mu[src], mu[src], contacts[src])


def collision_free(
    cands: GraspCandidates, collider: SceneCollider, settings: GraspSettings, rng: np.random.Generator
) -> GraspCandidates:
    """Drops candidates whose hand or fingers hit the table or any object. The cheap table test runs on all
    candidates; at most ``max_candidates_per_object`` of the rest (chosen at random) get the object test."""
    if len(cands) == 0:
        return cands
    tcp = tcp_poses(cands.rotation, cands.translation, cands.depth)
    clear = np.flatnonzero(~SceneCollider([]).in_collision(tcp, cands.width, settings))
    if len(clear) > settings.max_candidates_per_object:
        clear = np.sort(rng.choice(clear, settings.max_candidates_per_object, replace=False))
    cands, tcp = cands.subset(clear), tcp[clear]
    if len(cands) == 0:
        return cands
    return cands.subset(np.flatnonzero(~collider.in_collision(tcp, cands.width, settings)))


def approach_clear(
    cands: GraspCandidates, collider: SceneCollider, settings: GraspSettings, standoffs_m
) -> GraspCandidates:
    """Keeps the candidates whose hand, moved back along its approach by each of ``standoffs_m`` (the labeller's
    pre-grasp and on back along the corridor, ``environments.approach_standoffs``), misses ``collider``'s meshes.
    The structured families test it against their fixtures: a grasp proposer for a shelf or a bin does not offer
    grasps whose approach starts inside a wall or must pass through one, and without this filter nine in ten of
    their labels would be that trivial hand-in-the-board failure."""
    for standoff in standoffs_m:
        if len(cands) == 0:
            break
        tcp = tcp_poses(cands.rotation, cands.translation, cands.depth, float(standoff))
        cands = cands.subset(np.flatnonzero(~collider.in_collision(tcp, cands.width, settings)))
    return cands


# ---------------------------------------------------------------------------------------------------------
# quality-diverse selection


def grasp_distance(Ra, ta, Rb, tb, rotation_weight: float) -> np.ndarray:
    """SE(3) distance between grasp a [3,3],[3] and grasps b [N,3,3],[N,3]: translation + weighted angle,
    symmetric under the parallel jaw's flip about the approach axis."""
    flip = np.diag([1.0, -1.0, -1.0])

    def angle(Rb_):
        c = (np.einsum("ij,nij->n", Ra, Rb_) - 1.0) / 2.0
        return np.arccos(np.clip(c, -1.0, 1.0))

    ang = np.minimum(angle(Rb), angle(Rb @ flip))
    return np.linalg.norm(tb - ta, axis=1) + rotation_weight * ang


def select_diverse(
    cands: GraspCandidates, settings: GraspSettings = GraspSettings(), limit: int | None = None
) -> np.ndarray:
    """Joint voxel-FPS selection: best score per (1 cm voxel, approach bin), then farthest-point sampling
    whose objective mixes the SE(3) spread with the quality rank. Returns indices, at most ``limit``."""
    limit = settings.per_object if limit is None else limit
    n = len(cands)
    if n == 0 or limit <= 0:
        return np.zeros(0, dtype=np.int64)
    vox = np.floor(cands.translation / settings.voxel_m).astype(np.int64)
    approach = cands.rotation[:, :, 0]
    abin = np.argmax(np.abs(approach), axis=1) * 2 + (
        approach[np.arange(n), np.argmax(np.abs(approach), 1)] > 0
    )
    keys = np.concatenate([vox, abin[:, None]], axis=1)
    order = np.lexsort((np.arange(n), -cands.score))  # best first, ties by index
    _, first = np.unique(keys[order], axis=0, return_index=True)
    pool = np.sort(order[first])
    if len(pool) <= limit:
        return pool[np.lexsort((pool, -cands.score[pool]))]
    rank = np.empty(len(pool))
    rank[np.lexsort((pool, -cands.score[pool]))] = np.arange(len(pool))
    quality = 1.0 - rank / max(1, len(pool) - 1)
    R, t = cands.rotation[pool], cands.translation[pool]
    chosen = [int(np.argmax(quality))]
    dmin = grasp_distance(R[chosen[0]], t[chosen[0]], R, t, settings.rotation_weight_m_per_rad)
    while len(chosen) < limit:
        spread = dmin / max(dmin.max(), 1e-12)
        objective = (1 - settings.quality_weight) * spread + settings.quality_weight * quality
        objective[chosen] = -np.inf
        nxt = int(np.argmax(objective))
        chosen.append(nxt)
        dmin = np.minimum(dmin, grasp_distance(R[nxt], t[nxt], R, t, settings.rotation_weight_m_per_rad))
    return pool[np.asarray(chosen)]
