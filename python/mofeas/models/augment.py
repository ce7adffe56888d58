# SPDX-License-Identifier: Apache-2.0
"""Raw-input perturbations in the robot base frame: yaw rotation, Gaussian jitter, random point dropout.

Each transform has the signature ``(points, segmentation, grasps, generator) -> (points, segmentation,
grasps)`` used by :class:`mofeas.models.dataset.GraspDataset`.
"""

from __future__ import annotations

import math

import torch

from mofeas.models.preprocess.frames import rotate_scene, yaw_rotation


def rotate_yaw(
    points: torch.Tensor, grasps: torch.Tensor, yaw_rad: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Rotate the scene and the grasps together about the base z axis."""
    rot = yaw_rotation(torch.tensor(yaw_rad, dtype=torch.float32))
    p, g = rotate_scene(points, grasps, rot)
    return p, g


class FixedYaw:
    """Rotation ablation: the same yaw for every sample."""

    def __init__(self, yaw_deg: float) -> None:
        self.yaw = math.radians(yaw_deg)

    def __call__(self, points, seg, grasps, gen):
        p, g = rotate_yaw(points, grasps, self.yaw)
        return p, seg, g


class RandomYaw:
    """Yaw augmentation: a uniform yaw in [-pi, pi) per sample."""

    def __call__(self, points, seg, grasps, gen):
        yaw = float((torch.rand((), generator=gen) * 2 - 1) * math.pi)
        p, g = rotate_yaw(points, grasps, yaw)
        return p, seg, g


class Jitter:
    """Independent Gaussian noise of ``sigma_m`` on every point coordinate."""

    def __init__(self, sigma_m: float) -> None:
        self.sigma = sigma_m

    def __call__(self, points, seg, grasps, gen):
        noise = torch.randn(points.shape, generator=gen) * self.sigma
        return points + noise, seg, grasps


class Dropout:
    """Drop a random ``fraction`` of the points (at least one target point is kept)."""

    def __init__(self, fraction: float) -> None:
        if not 0.0 <= fraction < 1.0:
            raise ValueError(f"dropout fraction must be in [0, 1), got {fraction}")
        self.fraction = fraction

    def __call__(self, points, seg, grasps, gen):
        keep = torch.rand(points.shape[0], generator=gen) >= self.fraction
        if not bool((keep & (seg == 1)).any()):
            keep[torch.nonzero(seg == 1)[0, 0]] = True
        return points[keep], seg[keep], grasps


class Compose:
    def __init__(self, *transforms) -> None:
        self.transforms = [t for t in transforms if t is not None]

    def __call__(self, points, seg, grasps, gen):
        for t in self.transforms:
            points, seg, grasps = t(points, seg, grasps, gen)
        return points, seg, grasps
