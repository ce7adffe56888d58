# SPDX-License-Identifier: Apache-2.0
"""Building blocks shared by the three GraspFC families."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from mofeas.models.preprocess.clearance import CLEARANCE_FEATURES
from mofeas.models.preprocess.descriptors import POSE_DIM


class PoseMLP(nn.Module):
    """The 128-unit pose MLP over the 17-D descriptor (Linear -> LayerNorm -> GELU, twice)."""

    def __init__(self, width: int = 128) -> None:
        super().__init__()
        self.net = embedding_mlp(POSE_DIM, width)
        # Fixed input normalisation: the descriptor mixes metres, unit vectors and scores of order 1.
        self.register_buffer("scale", torch.ones(POSE_DIM))

    def forward(self, pose: Tensor) -> Tensor:
        return self.net(pose * self.scale)


def embedding_mlp(c_in: int, width: int) -> nn.Sequential:
    """Linear -> LayerNorm -> GELU, twice: the pose and clearance embeddings."""
    return nn.Sequential(
        nn.Linear(c_in, width),
        nn.LayerNorm(width),
        nn.GELU(),
        nn.Linear(width, width),
        nn.LayerNorm(width),
        nn.GELU(),
    )


def clearance_mlp(width: int = 64) -> nn.Sequential:
    """Embeds the gripper-clearance features ``[B, 20]``
    (:func:`mofeas.models.preprocess.clearance.gripper_clearance`).

    Not in the paper: a small stream (~6K parameters) each family concatenates with its pose embedding."""
    return embedding_mlp(CLEARANCE_FEATURES, width)


class MLP(nn.Module):
    """Linear layers with LayerNorm + GELU between them (none after the last)."""

    def __init__(self, dims: list[int]) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        for i in range(len(dims) - 1):
            layers.append(nn.Linear(dims[i], dims[i + 1]))
            if i < len(dims) - 2:
                layers.append(nn.LayerNorm(dims[i + 1]))
                layers.append(nn.GELU())
        self.net = nn.Sequential(*layers)

    def forward(self, x: Tensor) -> Tensor:
        return self.net(x)


def gather_scene(x: Tensor, scene_index: Tensor) -> Tensor:
    """Per-grasp copy of a scene-level tensor ``[S, ...] -> [B, ...]``."""
    return x.index_select(0, scene_index)


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters() if p.requires_grad)


class FamilyBase(nn.Module):
    """Interface: ``forward(batch) -> logits [B]`` over a collated preprocessor batch."""

    def forward(self, batch: dict[str, Tensor]) -> Tensor:  # pragma: no cover - interface
        raise NotImplementedError
