# SPDX-License-Identifier: Apache-2.0
"""The gripper clearance features and the gripper geometry they measure.

Optional gripper clearance ``[B, 20]`` (:func:`gripper_clearance`): the gap between the Panda gripper's
collision boxes and hand hull, at the grasp and at the pre-grasp, and the voxels the labeller's octree would
build from the nearest points (plus the gripper's height above the table). Most infeasible grasps are a
finger touching the scene at the grasp, a precise geometric test that 5K samples do not teach a point network
(docs/models.md). The geometry is the collision checker's own, from ``mofeas._core`` (one home: the URDF as
the C++ core loads it): the finger boxes and the hand's convex hull (:func:`gripper_geometry`, from
``_core.gripper_solids``; the Preprocessor stores them as buffers) and the labeller's jaw region
(:func:`jaw_parameters`, from ``_core.jaw_region``).
"""

from __future__ import annotations

import functools

import torch
from torch import Tensor

from mofeas.models.preprocess.frames import grasp_rotation, grasp_translation

CLEARANCE_POINTS = 128  # voxels nearest the grasp-pose gripper that its clearance is measured against
CLEARANCE_PREGRASP_POINTS = 64  # and for the pre-grasp gripper
CLEARANCE_FEATURES = 20
TABLE_CLEARANCE_M = (
    0.002  # the labeller lowers its table plane by this much (LabelSettings.table_clearance_m)
)


def jaw_parameters() -> list[float]:
    """``[half_breadth, half_gap at width 0, palm_z, tip_z, max_opening, tcp_to_pad_end]`` of the labeller's jaw
    region (TCP frame), taken from ``mofeas._core.jaw_region`` (one home: the C++ gripper geometry); the half gap
    grows by width / 2, the width is capped at the hand's ``max_opening``, and the TCP sits ``tcp_to_pad_end``
    short of the grasp depth (``mofeas.grasp.grasp_to_tcp``). :func:`jaw_region_mask` reads them;
    ``tests/python/test_clearance.py`` checks it against the labeller's ``_core.jaw_region_contains``."""
    from mofeas import _core
    from mofeas.grasp import TCP_TO_PAD_END_M
    from mofeas.robot import load_panda

    robot = load_panda()
    wide = _core.jaw_region(robot, robot.max_opening)  # the pads' faces move by width / 2 each
    return [
        float(wide.half_breadth_m),
        float(wide.half_gap_m) - 0.5 * robot.max_opening,
        float(wide.palm_z_m),
        float(wide.tip_z_m),
        float(robot.max_opening),
        float(TCP_TO_PAD_END_M),
    ]


def jaw_region_mask(points_grasp: Tensor, grasps: Tensor, jaw: list[float]) -> Tensor:
    """``[B, P]``: which points, given in each grasp's frame (``[B, P, 3]``), lie in that grasp's jaw region,
    the labeller's jaw rule (``JawRegion::contains`` at the grasp's opening; ``jaw`` from
    :func:`jaw_parameters`). TCP frame: x_tcp = -z_g, y_tcp = y_g, z_tcp = x_g - (depth - tcp_to_pad_end)."""
    z_tcp = points_grasp[:, :, 0] - (grasps[:, 3:4] - jaw[5])
    half_gap = jaw[1] + 0.5 * grasps[:, 1:2].clamp(0.0, jaw[4])
    return (
        (points_grasp[:, :, 2].abs() <= jaw[0])
        & (points_grasp[:, :, 1].abs() < half_gap)
        & (z_tcp > jaw[2])
        & (z_tcp <= jaw[3])
    )


def gripper_geometry() -> list[Tensor]:
    """The gripper as the collision checker holds it (``_core.gripper_solids`` of the shipped Panda), in the hand
    frame: ``[normals [F, 3], offsets [F], vertices [V, 3], boxes [N, 8], dims [2]]``.

    ``normals`` / ``offsets`` / ``vertices``: the hand's solid hull (``fcl.Convex`` of ``hand.stl``'s vertices),
    outward planes ``n.x <= d``, coplanar faces once. ``boxes``: :func:`gripper_box_table`. ``dims``: the hand
    origin's distance behind the grasp point along the approach (the TCP's offset plus
    ``mofeas.grasp.TCP_TO_PAD_END_M``) and the hand's maximum opening. float32; the Preprocessor stores these as
    buffers, so an exported model carries the geometry it was trained with."""
    normals, offsets, vertices, boxes, dims = _gripper_arrays()
    return [
        torch.tensor(normals),
        torch.tensor(offsets),
        torch.tensor(vertices),
        torch.tensor(boxes),
        torch.tensor(dims),
    ]


def gripper_box_table() -> list[list[float]]:
    """The finger boxes the clearance features measure, one row each: centre (3) and half extents (3) in the hand
    frame at zero opening, rotation about the hand x axis (rad), side (+1 left, -1 right: the box moves by
    ``side * opening / 2`` along hand y). From ``_core.gripper_solids``, left out the boxes that lie inside the
    hand's hull at every opening (the Panda's carriage sledges). The grasp frame has x = hand z (approach),
    y = hand y (closing), z = -hand x."""
    return [list(map(float, row)) for row in _gripper_arrays()[3]]


@functools.lru_cache(maxsize=1)
def _gripper_arrays():
    import math

    import numpy as np

    from mofeas import _core
    from mofeas.grasp import TCP_TO_PAD_END_M
    from mofeas.robot import load_panda

    robot = load_panda()
    solids = _core.gripper_solids(robot)
    rows = []
    for link, pose, half, travel, inside in zip(
        solids.box_links, solids.box_poses, solids.box_half_extents, solids.box_travel, solids.box_inside_hand
    ):
        if inside:
            continue
        rotation = pose[:3, :3]
        angle = math.atan2(rotation[2, 1], rotation[1, 1])
        c, s = math.cos(angle), math.sin(angle)
        if not np.allclose(rotation, [[1, 0, 0], [0, c, -s], [0, s, c]], atol=1e-12) or not np.allclose(
            np.abs(travel), [0, 1, 0], atol=1e-12
        ):
            raise ValueError(
                f"{link}: a finger box not rotated about the hand x axis or not moving along hand y; the clearance "
                "features model only those"
            )
        rows.append([*pose[:3, 3], *half, angle, float(np.sign(travel[1]))])
    # canonical planes: rounded to 1 nm and sorted, so the buffers do not depend on the hull algorithm's face order
    planes = np.unique(np.round(np.asarray(solids.hand_planes), 9), axis=0)
    dims = [float(solids.tcp_pose[2, 3]) + TCP_TO_PAD_END_M, float(robot.max_opening)]
    f32 = np.float32
    return (
        planes[:, :3].astype(f32),
        planes[:, 3].astype(f32),
        np.asarray(solids.hand_vertices, dtype=f32),
        np.asarray(rows, dtype=f32),
        np.asarray(dims, dtype=f32),
    )


def gripper_boxes(grasps: Tensor, gripper: list[Tensor]) -> list[Tensor]:
    """The fingers' collision boxes in each grasp frame at the grasp's width: ``centres [B, N, 3]``, ``axes
    [N, 3, 3]`` (columns: box axes in grasp coordinates) and ``halves [N, 3]``; ``gripper`` from
    :func:`gripper_geometry`."""
    table = gripper[3].to(dtype=grasps.dtype, device=grasps.device)
    hand_to_pad_end = float(gripper[4][0])
    width = grasps[:, 1].clamp(0.0, float(gripper[4][1]))
    depth = grasps[:, 3]
    # hand (hx, hy, hz) -> grasp (hz + depth - hand_to_pad_end, hy, -hx)
    cx = table[:, 2].unsqueeze(0) + (depth - hand_to_pad_end).unsqueeze(1)  # [B, N]
    cy = table[:, 1].unsqueeze(0) + table[:, 7].unsqueeze(0) * (0.5 * width).unsqueeze(1)
    cz = (-table[:, 0]).unsqueeze(0).expand_as(cx)
    centres = torch.stack([cx, cy, cz], dim=2)
    # Box axes in hand coordinates: Rx(a) columns (1,0,0), (0,c,s), (0,-s,c); mapped to grasp coordinates.
    c = torch.cos(table[:, 6])
    s = torch.sin(table[:, 6])
    z = torch.zeros_like(c)
    o = torch.ones_like(c)
    ax = torch.stack([z, z, -o], dim=1)  # hand x -> grasp (0, 0, -1)
    ay = torch.stack([s, c, z], dim=1)  # hand (0, c, s) -> grasp (s, c, 0)
    az = torch.stack([c, -s, z], dim=1)  # hand (0, -s, c) -> grasp (c, -s, 0)
    axes = torch.stack([ax, ay, az], dim=2)  # [N, 3, 3], columns
    return [centres, axes, table[:, 3:6]]


def hand_to_grasp(v: Tensor) -> Tensor:
    """Hand-frame vectors ``[..., 3]`` in grasp axes: ``(hz, hy, -hx)`` (no translation)."""
    return torch.stack([v[..., 2], v[..., 1], -v[..., 0]], dim=-1)


def box_cell_gaps(
    local: Tensor, centres: Tensor, axes: Tensor, halves: Tensor, cell_axes: Tensor, half_cell: float
) -> Tensor:
    """Separation of voxel cells from the gripper boxes, per box: ``[B, M, K]`` (0 where they overlap).

    ``local [B, K, 3]``: cell centres in the grasp frames; ``centres [B, M, 3]``, ``axes [M, 3, 3]``
    (columns), ``halves [M, 3]``: the boxes; ``cell_axes [B, 3, 3]``: the grid's axes in grasp coordinates
    (columns). The separating-axis test: the gap is the largest separation along the six face normals of the
    two boxes, and a pair those do not separate is tested on the nine edge-edge axes too, so a zero gap means
    the cell and the box overlap (exactly, as FCL decides it for an octree voxel).
    """
    b = local.shape[0]
    k = local.shape[1]
    m = axes.shape[0]
    a_dot_g = torch.einsum("mci,bcj->bmij", axes, cell_axes)  # a_i . g_j: [B, M, 3, 3]
    cell_support = half_cell * a_dot_g.abs().sum(3)  # [B, M, 3] along the box axes
    box_support = (a_dot_g.abs() * halves.unsqueeze(0).unsqueeze(3)).sum(2)  # [B, M, 3] along the grid axes
    # Projections as two plain matmuls (inner dimension 3): onto every box axis, onto the grid axes.
    q = torch.matmul(local, axes.permute(1, 0, 2).reshape(3, m * 3)).reshape(b, k, m, 3)
    qc = torch.einsum("bmc,mci->bmi", centres, axes)
    # (in place: these [B, K, M, 3] temporaries are most of the cost)
    gap = (q - qc.unsqueeze(1)).abs_().sub_((halves.unsqueeze(0) + cell_support).unsqueeze(1)).amax(3)
    pg = torch.bmm(local, cell_axes)  # [B, K, 3]
    pc = torch.bmm(centres, cell_axes)  # [B, M, 3]
    gap_grid = (pg.unsqueeze(2) - pc.unsqueeze(1)).abs_().sub_((box_support + half_cell).unsqueeze(1)).amax(3)
    gap = torch.maximum(gap, gap_grid).clamp(min=0.0).transpose(1, 2)  # [B, M, K]
    # Edge-edge axes a_i x g_j, only where the face axes found no separation.
    hit = (gap <= 0.0).nonzero()
    if hit.shape[0] > 0:
        u = torch.linalg.cross(
            axes.transpose(1, 2).unsqueeze(0).unsqueeze(3).expand(b, m, 3, 3, 3),
            cell_axes.transpose(1, 2).unsqueeze(1).unsqueeze(2).expand(b, m, 3, 3, 3),
            dim=-1,
        ).reshape(b, m, 9, 3)
        norm = u.pow(2).sum(3).sqrt()  # ~0 for parallel edges, which separate nothing new
        u = u / norm.clamp(min=1e-9).unsqueeze(3)
        support = (torch.einsum("mci,bmuc->bmui", axes, u).abs() * halves.unsqueeze(0).unsqueeze(2)).sum(3)
        support = support + half_cell * torch.einsum("bcj,bmuc->bmuj", cell_axes, u).abs().sum(3)
        support = torch.where(norm > 1e-6, support, torch.full_like(support, 1.0e6))
        bb = hit[:, 0]
        mm = hit[:, 1]
        kk = hit[:, 2]
        dp = local[bb, kk] - centres[bb, mm]  # [P, 3]
        up = u[bb, mm]  # [P, 9, 3]
        sep = (dp.unsqueeze(1) * up).sum(2).abs() - support[bb, mm]
        gap = gap.index_put((bb, mm, kk), sep.amax(1).clamp(min=0.0))
    return gap


def hull_cell_gaps(
    local: Tensor,
    origin: Tensor,
    normals: Tensor,
    offsets: Tensor,
    vertices: Tensor,
    cell_axes: Tensor,
    half_cell: float,
) -> Tensor:
    """Separation of voxel cells from the hand's convex hull: ``[B, K]`` (0 where they may overlap).

    ``local [B, K, 3]``: cell centres in the grasp frames; ``origin [B, 3]``: the hand frame's origin there;
    ``normals [F, 3]`` / ``offsets [F]`` / ``vertices [V, 3]``: the hull in the hand frame (:func:`gripper_geometry`);
    ``cell_axes [B, 3, 3]``: the grid axes in grasp coordinates (columns). Separating axes: the hull's face
    normals and the cell's three axes. The edge-edge axes are not tested, so a cell within a fraction of its
    size of a hull edge can read as touching (conservative).
    """
    n = hand_to_grasp(normals)  # [F, 3]
    d = offsets.unsqueeze(0) + origin @ n.t()  # [B, F]
    s = half_cell * torch.matmul(n.unsqueeze(0), cell_axes).abs().sum(2)  # [B, F]: the cell's support
    # n.p - (d + s) for every cell and face as one batched product over [p, 1] (a broadcast subtraction of
    # the [B, K, F] product costs ~6x the product itself)
    b = local.shape[0]
    w = torch.cat([n.t().unsqueeze(0).expand(b, -1, -1), -(d + s).unsqueeze(1)], dim=1)  # [B, 4, F]
    lp = torch.cat([local, torch.ones_like(local[:, :, :1])], dim=2)  # [B, K, 4]
    gap_face = torch.bmm(lp, w).amax(2)  # [B, K]
    v = hand_to_grasp(vertices).unsqueeze(0) + origin.unsqueeze(1)  # [B, V, 3]
    pv = torch.bmm(v, cell_axes)  # [B, V, 3] on the grid axes
    pc = torch.bmm(local, cell_axes)  # [B, K, 3]
    above = pc - half_cell - pv.amax(1).unsqueeze(1)
    below = pv.amin(1).unsqueeze(1) - pc - half_cell
    gap_grid = torch.maximum(above, below).amax(2)
    return torch.maximum(gap_face, gap_grid).clamp(min=0.0)


def gripper_gaps(
    points: Tensor,
    segmentation: Tensor,
    grasps: Tensor,
    grid_rotation: Tensor,
    gripper: list[Tensor],
    resolution: float,
    k: int,
    k_pregrasp: int,
    epsilon: float,
    standoff: float,
    jaw: list[float] | None = None,
) -> Tensor:
    """How close each grasp's gripper comes to the scene, as the labeller's collision model sees it.

    The labeller checks the robot against one ``resolution`` voxel per point (an octree in the base frame,
    the table as a plane lowered by 2 mm), after removing every point within ``epsilon`` of the grasp point.
    This measures the gap between those voxels and the hand's convex hull and the fingers' boxes (``gripper``,
    :func:`gripper_geometry`) and
    the fingers' boxes at the grasp width, at the grasp (against the ``k`` voxels nearest that gripper) and at
    the ``standoff`` pre-grasp (the ``k_pregrasp`` nearest), plus the gripper's lowest point above the table.
    ``grid_rotation [3, 3]`` maps voxel-grid axes into the current frame (the canonicalising yaw), so the
    voxels stay the labeller's.

    Returns ``[B, 11]`` in metres: the min gap of hand / left / right finger to target and to distractor
    voxels at the grasp (6), of hand / left / right to any voxel at the pre-grasp (3; 1e6 where no voxel was
    considered), and the height of the lowest gripper point above the labeller's table at the grasp and the
    pre-grasp (2).
    """
    cells = clearance_cells(points, segmentation, grid_rotation, resolution)
    return gripper_gaps_cells(
        cells, grasps, grid_rotation, gripper, resolution, k, k_pregrasp, epsilon, standoff, jaw
    )


def clearance_cells(
    points: Tensor, segmentation: Tensor, grid_rotation: Tensor, resolution: float
) -> list[Tensor]:
    """The scene half of :func:`gripper_gaps`: the voxels the labeller's octree would hold (once per scene).

    Returns ``[centres [C, 3], seg [C], points [P, 3], cell [P], table_z [1]]``: the unique (voxel, class)
    pairs of the non-table points with their centres and class (1 target, 2 distractor), the non-table points
    themselves and each one's index into the cells (the epsilon test is per point, so a voxel survives while
    any of its points does), and the labeller's table height: the median height of the table points, lowered
    by the labeller's 2 mm clearance (0 without table points).
    """
    seg = segmentation.long()
    keep = seg != 0
    pts = points[keep]
    pseg = seg[keep]
    ijk = torch.floor((pts @ grid_rotation) / resolution).long()
    if pts.shape[0] > 0 and int(ijk.abs().max()) >= 524288:
        raise ValueError(
            "mofeas: cloud coordinates beyond 2^19 voxels of the origin; is the cloud in metres?"
        )
    off = 524288  # 2^19: the key (3 x 20 bits and the class bit) fits an int64
    span = 1048576  # 2^20
    key = (((ijk[:, 0] + off) * span + (ijk[:, 1] + off)) * span + (ijk[:, 2] + off)) * 2 + (pseg == 2).long()
    ukey, inverse = torch.unique(key, sorted=True, return_inverse=True)
    cell = torch.div(ukey, 2, rounding_mode="floor")
    cseg = torch.remainder(ukey, 2) + 1
    cijk = torch.stack(
        [
            torch.div(cell, span * span, rounding_mode="floor") - off,
            torch.remainder(torch.div(cell, span, rounding_mode="floor"), span) - off,
            torch.remainder(cell, span) - off,
        ],
        dim=1,
    )
    centres = ((cijk.to(points.dtype) + 0.5) * resolution) @ grid_rotation.t()
    table = seg == 0
    if bool(table.any()):
        table_z = points[table][:, 2].median().reshape(1) - 0.002  # TABLE_CLEARANCE_M
    else:
        table_z = torch.zeros(1, dtype=points.dtype, device=points.device)
    return [centres, cseg, pts, inverse, table_z]


def gripper_gaps_cells(
    cells: list[Tensor],
    grasps: Tensor,
    grid_rotation: Tensor,
    gripper: list[Tensor],
    resolution: float,
    k: int,
    k_pregrasp: int,
    epsilon: float,
    standoff: float,
    jaw: list[float] | None = None,
) -> Tensor:
    """:func:`gripper_gaps` over the voxels of :func:`clearance_cells` (the per-grasp half).

    ``jaw`` selects the labeller's target-exclusion rule (docs/labeller.md). None: the paper's ball, every
    point within ``epsilon`` of the grasp point removed. ``jaw_parameters()`` (from
    ``mofeas._core.jaw_region``): the jaw rule; the target's points inside the jaw
    region (:func:`jaw_region_mask`) are removed and nothing else is. (The labeller then judges the target's remaining
    points with a 1 mm clearance; here they still count as their 1 cm voxels, a conservative stand-in.)"""
    centres_c = cells[0]
    cseg = cells[1]
    pts = cells[2]
    inverse = cells[3]
    table_z = cells[4]
    b = grasps.shape[0]
    r = grasp_rotation(grasps)
    t = grasp_translation(grasps)
    big = 1.0e6
    n = centres_c.shape[0]
    # cells in every grasp frame with one GEMM: (c - t) R = c R - t R
    local = torch.mm(centres_c, r.transpose(0, 1).reshape(3, 3 * b)).reshape(n, b, 3).transpose(0, 1)
    local = local - torch.bmm(t.unsqueeze(1), r)  # [B, C, 3]
    # The labeller removes every point within epsilon of the grasp point; a voxel survives while any of its
    # points does.
    if jaw is None:
        d_t = pts.pow(2).sum(1).unsqueeze(0) - 2.0 * torch.mm(t, pts.t()) + t.pow(2).sum(1, keepdim=True)
        alive = (d_t > epsilon * epsilon).to(local.dtype)  # [B, P]
    else:
        # Points in every grasp frame (jaw_region_mask goes on to the TCP frame).
        pl = torch.mm(pts, r.transpose(0, 1).reshape(3, 3 * b)).reshape(pts.shape[0], b, 3).transpose(0, 1)
        pl = pl - torch.bmm(t.unsqueeze(1), r)  # [B, P, 3]
        inside = jaw_region_mask(pl, grasps, jaw)
        point_is_target = cseg[inverse] == 1  # [P]
        alive = (~(inside & point_is_target.unsqueeze(0))).to(local.dtype)
    cell_alive = torch.zeros(b, n, dtype=local.dtype, device=local.device).scatter_reduce(
        1, inverse.unsqueeze(0).expand(b, -1), alive, "amax", include_self=True
    )
    depth = grasps[:, 3:4]
    hand_to_pad_end = float(gripper[4][0])
    width = grasps[:, 1:2].clamp(0.0, float(gripper[4][1]))
    x = local[:, :, 0]
    ay = local[:, :, 1].abs()
    az = local[:, :, 2].abs()
    half_cell = 0.5 * resolution
    cell_axes = torch.matmul(r.transpose(1, 2), grid_rotation.unsqueeze(0))  # [B, 3, 3]
    centres, axes, halves = gripper_boxes(grasps, gripper)
    left = gripper[3][:, 7] > 0.0  # the boxes of the left finger (side +1) and of the right one
    right = gripper[3][:, 7] < 0.0
    normals = gripper[0]
    offsets = gripper[1]
    vertices = gripper[2]
    shifts = [0.0, standoff]
    budgets = [k, k_pregrasp]
    feats: list[Tensor] = []
    for i in range(2):
        shift = shifts[i]
        # rank the voxels by their distance to the gripper's bounding box at this pose, then (a small tie
        # breaker inside it) to the fingers' and the hand's own bounding boxes
        xs = x + shift
        box = (
            torch.maximum((depth - 0.1388) - xs, xs - depth).clamp(min=0.0).pow(2)
            + (ay - 0.104).clamp(min=0.0).pow(2)
            + (az - 0.0316).clamp(min=0.0).pow(2)
        )
        fingers = (
            torch.maximum((depth - 0.054) - xs, xs - depth).clamp(min=0.0).pow(2)
            + (ay - (0.5 * width + 0.026)).clamp(min=0.0).pow(2)
            + (az - 0.011).clamp(min=0.0).pow(2)
        )
        hand = (
            torch.maximum((depth - 0.1388) - xs, xs - (depth - 0.0464)).clamp(min=0.0).pow(2)
            + (ay - 0.104).clamp(min=0.0).pow(2)
            + (az - 0.0316).clamp(min=0.0).pow(2)
        )
        score = box + 1.0e-3 * torch.minimum(fingers, hand)
        score = torch.where(cell_alive > 0.0, score, torch.full_like(score, big))
        kk = min(budgets[i], n)
        s_sel, idx = torch.topk(score, kk, dim=1, largest=False, sorted=False)
        near = torch.gather(local, 1, idx.unsqueeze(2).expand(-1, -1, 3))  # [B, kk, 3]
        nseg = cseg[idx]
        valid = s_sel < big
        c = centres.clone()
        c[:, :, 0] = c[:, :, 0] - shift
        box_gaps = box_cell_gaps(near, c, axes, halves, cell_axes, half_cell)  # [B, N, kk]
        origin = torch.zeros(b, 3, dtype=grasps.dtype, device=grasps.device)
        origin[:, 0] = grasps[:, 3] - hand_to_pad_end - shift
        hand_gap = hull_cell_gaps(near, origin, normals, offsets, vertices, cell_axes, half_cell)  # [B, kk]
        parts = [hand_gap, box_gaps[:, left].amin(1), box_gaps[:, right].amin(1)]
        for part in parts:
            part = torch.where(valid, part, torch.full_like(part, big))
            if i == 0:
                for cls in [1, 2]:
                    feats.append(torch.where(nseg == cls, part, torch.full_like(part, big)).amin(1))
            else:
                feats.append(part.amin(1))
    out = torch.stack(feats, dim=1)
    # the lowest gripper point above the labeller's table: hull vertices and finger box corners
    signs = torch.tensor(
        [
            [-1.0, -1.0, -1.0],
            [-1.0, -1.0, 1.0],
            [-1.0, 1.0, -1.0],
            [-1.0, 1.0, 1.0],
            [1.0, -1.0, -1.0],
            [1.0, -1.0, 1.0],
            [1.0, 1.0, -1.0],
            [1.0, 1.0, 1.0],
        ],
        dtype=grasps.dtype,
        device=grasps.device,
    )  # [8, 3]
    corner_off = torch.einsum("mci,mni->mnc", axes, halves.unsqueeze(1) * signs.unsqueeze(0))  # [N, 8, 3]
    hull_v = hand_to_grasp(vertices.to(grasps.dtype))  # [V, 3], hand origin at 0
    lows: list[Tensor] = []
    for i in range(2):
        shift = shifts[i]
        c = centres.clone()
        c[:, :, 0] = c[:, :, 0] - shift
        corners = (c.unsqueeze(2) + corner_off.unsqueeze(0)).reshape(b, -1, 3)  # [B, 48, 3] grasp frame
        hv = hull_v.unsqueeze(0).expand(b, -1, -1).clone()
        hv[:, :, 0] = hv[:, :, 0] + (grasps[:, 3] - hand_to_pad_end - shift).unsqueeze(1)
        everything = torch.cat([corners, hv], dim=1)
        zc = torch.einsum("bnc,bc->bn", everything, r[:, 2, :]) + t[:, 2:3]  # base z
        lows.append(zc.amin(1) - table_z)
    return torch.cat([out, torch.stack(lows, dim=1)], dim=1)


def gripper_clearance(
    points: Tensor,
    segmentation: Tensor,
    grasps: Tensor,
    grid_rotation: Tensor,
    gripper: list[Tensor],
    resolution: float,
    k: int,
    k_pregrasp: int,
    epsilon: float,
    standoff: float,
    jaw: list[float] | None = None,
) -> Tensor:
    """The network's encoding of :func:`gripper_gaps`: ``[B, 20]``.

    A contact is a sharp boundary (gap exactly 0), which an MLP does not find from a gap scaled to [0, 1]
    (a pose + clearance MLP reaches 0.94 Novel AUROC that way against 0.995 with this encoding). So each of
    the 9 gaps gives a contact flag (9) and a log-scaled gap ``log1p(min(gap, 5 cm) / 1 mm) / log1p(50)``
    (9); the two table heights are divided by 5 cm and clamped to [-1, 1] (2).
    """
    return encode_clearance(
        gripper_gaps(
            points,
            segmentation,
            grasps,
            grid_rotation,
            gripper,
            resolution,
            k,
            k_pregrasp,
            epsilon,
            standoff,
            jaw,
        )
    )


def encode_clearance(raw: Tensor) -> Tensor:
    """:func:`gripper_gaps` ``[B, 11]`` -> the ``[B, 20]`` network input of :func:`gripper_clearance`."""
    gaps = raw[:, 0:9]
    contact = (gaps <= 0.0).to(raw.dtype)
    scaled = torch.log1p(gaps.clamp(max=0.05) / 0.001) / 3.9318256327243257  # log1p(50)
    heights = (raw[:, 9:11] / 0.05).clamp(-1.0, 1.0)
    return torch.cat([contact, scaled, heights], dim=1)
