# SPDX-License-Identifier: Apache-2.0
"""Frames, rotations and crops: the grasp pose's parts, the target centroid, the yaw canonicalisation and the
scene seen from each grasp frame.

    * Optional inference-time yaw canonicalisation: rotate scene and grasps about the base z axis so that the
      target centroid lies on the +x half-plane (azimuth 0).
    * 256-point local crop of radius 12 cm around the grasp point, in the grasp frame.
    * 24^3 rotated crop over an 8 cm cube centred on the grasp point, axes of the grasp frame, the occupancy
      grid's channels (:data:`mofeas.models.preprocess.descriptors.GRID_CHANNELS`).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor


def grasp_rotation(grasps: Tensor) -> Tensor:
    """Grasp-to-base rotation ``R [B, 3, 3]`` (columns: approach x, closing y, z)."""
    return grasps[:, 4:13].reshape(-1, 3, 3)


def grasp_translation(grasps: Tensor) -> Tensor:
    """Grasp target point ``t [B, 3]``."""
    return grasps[:, 13:16]


def one_hot_segmentation(segmentation: Tensor) -> Tensor:
    """``[N] int -> [N, 3] float`` one-hot (table, target, distractor)."""
    return F.one_hot(segmentation.long(), 3).float()


def target_centroid(points: Tensor, segmentation: Tensor) -> Tensor:
    """Mean of the target points ``[3]`` (validate_inputs guarantees at least one)."""
    mask = (segmentation == 1).to(points.dtype)
    return (points * mask[:, None]).sum(0) / mask.sum().clamp(min=1.0)


def yaw_rotation(yaw: Tensor) -> Tensor:
    """Rotation ``[3, 3]`` about +z by a scalar tensor angle (radians)."""
    c = torch.cos(yaw)
    s = torch.sin(yaw)
    z = torch.zeros_like(c)
    o = torch.ones_like(c)
    return torch.stack([torch.stack([c, -s, z]), torch.stack([s, c, z]), torch.stack([z, z, o])])


def rotate_scene(points: Tensor, grasps: Tensor, rot: Tensor) -> list[Tensor]:
    """Apply a base-frame rotation ``rot [3, 3]`` to points and grasps (pose and target point)."""
    new_points = points @ rot.t()
    r = grasp_rotation(grasps)
    new_r = torch.matmul(rot.unsqueeze(0), r).reshape(-1, 9)
    new_t = grasp_translation(grasps) @ rot.t()
    new_grasps = torch.cat([grasps[:, 0:4], new_r, new_t, grasps[:, 16:17]], dim=1)
    return [new_points, new_grasps]


def canonicalize_yaw(points: Tensor, segmentation: Tensor, grasps: Tensor) -> list[Tensor]:
    """Rotate scene and grasps about the base z axis so the target centroid has azimuth 0."""
    c = target_centroid(points, segmentation)
    yaw = -torch.atan2(c[1], c[0])
    return rotate_scene(points, grasps, yaw_rotation(yaw).to(points.dtype))


def to_grasp_frame(points: Tensor, grasps: Tensor) -> Tensor:
    """Points ``[N, 3]`` expressed in each grasp frame: ``[B, N, 3] = R^T (p - t)``."""
    r = grasp_rotation(grasps)
    t = grasp_translation(grasps)
    rel = points.unsqueeze(0) - t.unsqueeze(1)
    return torch.bmm(rel, r)


def local_crop(points: Tensor, segmentation: Tensor, grasps: Tensor, k: int, radius: float) -> list[Tensor]:
    """The ``k`` nearest points within ``radius`` of each grasp point, in the grasp frame.

    Returns ``features [B, k, 6]`` (xyz / radius, one-hot) and ``mask [B, k]`` (True where the point lies
    inside the ball); masked slots have zero features.

    Distances are rotation invariant, so the neighbours are chosen in the base frame with one ``[B, N]``
    matrix product, and only the ``k`` chosen points are moved into the grasp frames (not all ``N``).
    """
    r = grasp_rotation(grasps)
    t = grasp_translation(grasps)
    # Only points within the radius of the grasp points' bounding box can be in any ball: the rest of the
    # cloud (most of it for one target's grasps) skips the [B, N] distance matrix and its top-k.
    lo = t.amin(0)
    hi = t.amax(0)
    gap = points - torch.minimum(torch.maximum(points, lo), hi)
    reach = (
        radius + 1.0e-4
    )  # a point on the ball's boundary must not be lost to rounding; the mask below decides
    cand = (gap.pow(2).sum(1) <= reach * reach).nonzero().squeeze(1)
    points = points[cand]
    segmentation = segmentation[cand]
    # |p - t|^2 = |p|^2 - 2 p.t + |t|^2, clamped against rounding below 0.
    dist = (points.pow(2).sum(1).unsqueeze(0) - 2.0 * (t @ points.t()) + t.pow(2).sum(1, keepdim=True)).clamp(
        min=0.0
    )
    kk = min(k, points.shape[0])
    _, idx = torch.topk(dist, kk, dim=1, largest=False, sorted=True)
    near = points[idx]  # [B, kk, 3]
    sel = torch.bmm(near - t.unsqueeze(1), r)  # R^T (p - t), row-vector form
    oh = one_hot_segmentation(segmentation)[idx]  # [B, kk, 3]
    mask = sel.pow(2).sum(2) <= radius * radius
    feats = torch.cat([sel / radius, oh], dim=2) * mask.unsqueeze(2).to(sel.dtype)
    if kk < k:
        pad = k - kk
        feats = F.pad(feats, [0, 0, 0, pad])
        mask = F.pad(mask, [0, pad], value=False)
    return [feats, mask]


def rotated_crop(points: Tensor, segmentation: Tensor, grasps: Tensor, size: int, extent: float) -> Tensor:
    """Per-grasp binary grid ``[B, 4, size, size, size]`` over a cube of edge ``extent`` in the grasp frame.

    The cube is centred on the grasp point; axes are the grasp frame's (x approach, y closing, z).
    """
    local = to_grasp_frame(points, grasps)  # [B, N, 3]
    b = local.shape[0]
    n = local.shape[1]
    ijk = torch.floor((local + 0.5 * extent) / (extent / size)).long()
    inside = ((ijk >= 0) & (ijk < size)).all(2)
    seg = segmentation.long().unsqueeze(0).expand(b, n)
    bidx = torch.arange(b, device=points.device).unsqueeze(1).expand(b, n)
    ijk = ijk[inside]
    seg = seg[inside]
    bidx = bidx[inside]
    vol = size * size * size
    flat = (ijk[:, 0] * size + ijk[:, 1]) * size + ijk[:, 2]
    base = bidx * (4 * vol)
    grid = torch.zeros(b * 4 * vol, dtype=points.dtype, device=points.device)
    ones = torch.ones(flat.shape[0], dtype=points.dtype, device=points.device)
    grid.index_put_((base + flat,), ones)
    grid.index_put_((base + (seg + 1) * vol + flat,), ones)
    return grid.reshape(b, 4, size, size, size)
