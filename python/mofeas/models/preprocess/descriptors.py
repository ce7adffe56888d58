# SPDX-License-Identifier: Apache-2.0
"""Pose descriptors, grids and FPS: what the families read of the grasp and the scene besides the crops
(:mod:`mofeas.models.preprocess.frames`) and the clearance (:mod:`mofeas.models.preprocess.clearance`).

    * 17-D pose descriptor: rot6d (first two columns of R), translation, width, unit approach (R[:, 0]),
      target-object centroid, score.
    * FPS points (2048 or 4096), deterministic: start index 0, ties broken by the lowest index.
    * 64^3 occupancy grid at 1 cm centred on the target centroid, channels (occupied, table, target,
      distractor).
    * Optional swept-volume channel: the box the hand sweeps from the pre-grasp standoff to the grasp.

``DESCRIPTOR_VERSION`` versions the whole preprocessing contract (the frame convention of
:mod:`mofeas.models.preprocess` and every derived representation); exported models record it and the C++
cascade refuses a file of another version.
"""

from __future__ import annotations

import torch
from torch import Tensor

from mofeas.models.preprocess.frames import grasp_rotation, grasp_translation, to_grasp_frame

DESCRIPTOR_VERSION = 1
POSE_DIM = 17
GRID_CHANNELS = 4  # occupied, table, target, distractor

# TorchScript cannot read module globals, so the scripted code below uses these values as literals
# (tests/python/test_models.py checks they agree).
# Approximate Panda hand envelope in the grasp frame, used for the swept-volume channel. The hand moves from
# the pre-grasp standoff (0.10 m back along -x) to the grasp; the fingertips end at x = depth.
SWEPT_STANDOFF_M = 0.10
SWEPT_HAND_LENGTH_M = 0.12  # fingertips to the back of the hand body
SWEPT_HALF_WIDTH_M = 0.105  # along the jaw-closing axis (hand is ~0.21 m wide)
SWEPT_HALF_THICKNESS_M = 0.035  # along the grasp z axis


def pose_descriptor(grasps: Tensor, centroid: Tensor) -> Tensor:
    """The 17-D pose descriptor ``[B, 17]``.

    Layout: rot6d (R[:, 0], R[:, 1]) 6, translation 3, width 1, unit approach 3, target centroid 3, score 1.
    """
    r = grasp_rotation(grasps)
    approach = r[:, :, 0]
    closing = r[:, :, 1]
    unit_approach = approach / approach.pow(2).sum(1, keepdim=True).sqrt().clamp(min=1e-9)
    b = grasps.shape[0]
    return torch.cat(
        [
            approach,
            closing,
            grasp_translation(grasps),
            grasps[:, 1:2],
            unit_approach,
            centroid.reshape(1, 3).expand(b, 3),
            grasps[:, 0:1],
        ],
        dim=1,
    )


def farthest_point_sample(points: Tensor, k: int) -> Tensor:
    """Deterministic farthest-point sampling: indices ``[k]`` into ``points [N, 3]``.

    Starts at index 0; each step takes the point farthest from the chosen set, lowest index on ties. Any
    prefix of the result is itself the FPS of that size (used by the PointNeXt branch). When ``N < k`` the
    ``N`` FPS indices are repeated cyclically.
    """
    n = points.shape[0]
    m = min(n, k)
    idx = torch.zeros(m, dtype=torch.long, device=points.device)
    dist = torch.full((n,), float("inf"), dtype=points.dtype, device=points.device)
    # Separate contiguous coordinate columns: ~2.5x faster per step than reducing an [N, 3] tensor.
    x = points[:, 0].contiguous()
    y = points[:, 1].contiguous()
    z = points[:, 2].contiguous()
    cur = 0
    for i in range(m):
        idx[i] = cur
        d = (x - x[cur]).square_() + (y - y[cur]).square_() + (z - z[cur]).square_()
        torch.minimum(dist, d, out=dist)
        cur = int(torch.argmax(dist))
    if m < k:
        idx = idx[torch.arange(k, device=points.device) % m]
    return idx


def occupancy_grid(
    points: Tensor, segmentation: Tensor, center: Tensor, size: int, resolution: float
) -> Tensor:
    """Binary grid ``[4, size, size, size]`` (occupied, table, target, distractor) centred on ``center``.

    Axis order is ``[x, y, z]`` of the base frame; voxel ``i`` covers ``origin + [i, i + 1) * resolution``
    with ``origin = center - size * resolution / 2``.
    """
    origin = center - 0.5 * size * resolution
    ijk = torch.floor((points - origin) / resolution).long()
    inside = ((ijk >= 0) & (ijk < size)).all(1)
    ijk = ijk[inside]
    seg = segmentation.long()[inside]
    flat = (ijk[:, 0] * size + ijk[:, 1]) * size + ijk[:, 2]
    vol = size * size * size
    grid = torch.zeros(4 * vol, dtype=points.dtype, device=points.device)
    ones = torch.ones(flat.shape[0], dtype=points.dtype, device=points.device)
    grid.index_put_((flat,), ones)
    grid.index_put_(((seg + 1) * vol + flat,), ones)
    return grid.reshape(4, size, size, size)


def inside_swept_volume(local: Tensor, grasps: Tensor) -> Tensor:
    """Which grasp-frame points ``local [B, M, 3]`` lie in the hand's swept box; ``[B, M]`` float."""
    depth = grasps[:, 3:4]
    x = local[:, :, 0]
    inside = (
        (x <= depth)
        & (x >= depth - 0.12 - 0.10)
        & (local[:, :, 1].abs() <= 0.105)
        & (local[:, :, 2].abs() <= 0.035)
    )
    return inside.to(local.dtype)


def swept_volume_points(points: Tensor, grasps: Tensor) -> Tensor:
    """Per-grasp swept-volume flag for each point: ``[B, N]``."""
    return inside_swept_volume(to_grasp_frame(points, grasps), grasps)


def swept_volume_grid(grasps: Tensor, center: Tensor, size: int, resolution: float) -> Tensor:
    """Per-grasp swept-volume channel ``[B, 1, size, size, size]`` on the occupancy grid's voxel centres."""
    origin = center - 0.5 * size * resolution
    ar = (torch.arange(size, device=grasps.device, dtype=grasps.dtype) + 0.5) * resolution
    gx, gy, gz = torch.meshgrid(ar, ar, ar, indexing="ij")
    centers = torch.stack([gx, gy, gz], dim=3).reshape(-1, 3) + origin
    flags = inside_swept_volume(to_grasp_frame(centers, grasps), grasps)
    return flags.reshape(-1, 1, size, size, size)
