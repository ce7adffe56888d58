# SPDX-License-Identifier: Apache-2.0
"""Input validation: the raw inputs' contract (shapes, dtypes, finiteness, segmentation values, rotations).

These checks run inside the exported module too; their messages start with ``mofeas:`` (a ``torch.jit.Error``
there, a ``ValueError`` in eager Python).
"""

from __future__ import annotations

import torch
from torch import Tensor

GRASP_WIDTH = 17
NUM_CLASSES = 3  # table, target, distractor


def validate_inputs(points: Tensor, segmentation: Tensor, grasps: Tensor) -> None:
    """Raise a clear error for malformed raw inputs (runs inside the exported module too)."""
    validate_scene(points, segmentation)
    validate_grasps(grasps)


def validate_scene(points: Tensor, segmentation: Tensor) -> None:
    """The scene half of :func:`validate_inputs`: cloud and segmentation."""
    if points.dim() != 2 or points.shape[1] != 3:
        raise ValueError("mofeas: points must have shape [N, 3], got " + str(list(points.shape)))
    if points.shape[0] == 0:
        raise ValueError("mofeas: points is empty (N = 0): the scene cloud must contain at least one point")
    if not points.is_floating_point():
        raise ValueError("mofeas: points must be a floating-point tensor, got " + str(points.dtype))
    if not bool(torch.isfinite(points).all()):
        raise ValueError("mofeas: points contains NaN or Inf values")
    if segmentation.dim() != 1 or segmentation.shape[0] != points.shape[0]:
        raise ValueError(
            "mofeas: segmentation must have shape [N] = ["
            + str(points.shape[0])
            + "], got "
            + str(list(segmentation.shape))
        )
    if segmentation.is_floating_point() or segmentation.dtype == torch.bool:
        raise ValueError("mofeas: segmentation must be an integer tensor, got " + str(segmentation.dtype))
    seg = segmentation.long()
    if bool((seg < 0).any()) or bool((seg > 2).any()):
        raise ValueError("mofeas: segmentation values must be 0 (table), 1 (target) or 2 (distractor)")
    if not bool((seg == 1).any()):
        raise ValueError("mofeas: segmentation has no target points (label 1); the target object is missing")


def validate_grasps(grasps: Tensor) -> None:
    """The grasp half of :func:`validate_inputs`: shape, finiteness and rotation of ``grasps [B, 17]``."""
    if grasps.dim() != 2 or grasps.shape[1] != 17:
        raise ValueError(
            "mofeas: grasps must have shape [B, 17] (GraspNet layout), got " + str(list(grasps.shape))
        )
    if grasps.shape[0] == 0:
        raise ValueError("mofeas: grasps is empty (B = 0)")
    if not grasps.is_floating_point():
        raise ValueError("mofeas: grasps must be a floating-point tensor, got " + str(grasps.dtype))
    if not bool(torch.isfinite(grasps).all()):
        raise ValueError("mofeas: grasps contains NaN or Inf values")
    rot = grasps[:, 4:13].reshape(-1, 3, 3).float()
    eye = torch.eye(3, dtype=rot.dtype, device=rot.device)
    err = (rot.transpose(1, 2) @ rot - eye).abs().amax()
    if float(err) > 1e-3:
        raise ValueError(
            "mofeas: grasps[:, 4:13] is not a rotation matrix (|R^T R - I| = " + str(float(err)) + ")"
        )
