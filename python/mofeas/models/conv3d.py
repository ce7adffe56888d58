# SPDX-License-Identifier: Apache-2.0
"""GraspFC-Conv3D: a VGN-style volumetric CNN with a GIGA-style trilinear query and a rotated-crop CNN.

The 64^3 grid (1 cm, centred on the target centroid) goes through five strided 3D convolutions; the feature
volume of every level is sampled trilinearly (``grid_sample``) at the grasp point, so the head sees the scene
at 2, 4, 8, 16 and 32 cm context. A small auxiliary CNN encodes the 24^3 crop in the grasp frame. The queried
features, crop feature and pose embedding are fused by the classification head. ``pooling="global"`` replaces
the query by a global average pool (the paper's ablation).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from mofeas.models.common import MLP, PoseMLP, clearance_mlp, gather_scene
from mofeas.models.preprocess.descriptors import GRID_CHANNELS


@dataclass
class Conv3DConfig:
    grid_size: int = 64
    grid_resolution: float = 0.01
    rot_crop_size: int = 24
    rot_crop_extent: float = 0.08
    use_crop: bool = True
    swept: bool = False
    pooling: str = "query"  # "query" (GIGA trilinear) or "global"
    channels: tuple = (32, 64, 128, 256, 512)
    refine: tuple = (False, False, False, True, False)  # extra stride-1 conv after a strided one
    crop_channels: tuple = (16, 32, 64)
    crop_out: int = 128
    pose_width: int = 128
    head: tuple = (1536, 768)
    #: the gripper-clearance stream (preprocess.clearance.gripper_clearance); not in the paper
    use_clearance: bool = True
    #: the labeller rule the clearance stream mirrors ("jaw", the default; "ball" for model files from before it)
    clearance_rule: str = "jaw"
    clearance_width: int = 64


def conv_block(c_in: int, c_out: int, stride: int) -> nn.Module:
    return nn.Sequential(
        nn.Conv3d(c_in, c_out, 3, stride=stride, padding=1),
        nn.GroupNorm(min(8, c_out // 4), c_out),
        nn.GELU(),
    )


class CropCNN(nn.Module):
    """Lightweight CNN over the grasp-frame rotated crop: strided convs, global average pool, linear."""

    def __init__(self, c_in: int, channels: tuple, out: int) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        c = c_in
        for c_out in channels:
            layers.append(conv_block(c, c_out, 2))
            c = c_out
        self.net = nn.Sequential(*layers)
        self.out = nn.Sequential(nn.Linear(c, out), nn.LayerNorm(out), nn.GELU())

    def forward(self, crop: Tensor) -> Tensor:
        return self.out(self.net(crop).mean(dim=(2, 3, 4)))


def trilinear_query(volume: Tensor, q: Tensor, scene_index: Tensor) -> Tensor:
    """Sample ``volume [S, C, D, H, W]`` at normalised points ``q [B, 1, 1, 1, 3]`` of scenes ``scene_index``.

    Uses ``grid_sample`` (trilinear, zero padding) without copying the volume per grasp when every grasp
    shares one scene (inference) or each grasp has its own scene (training).
    """
    s = volume.shape[0]
    b = q.shape[0]
    if s == 1:
        out = F.grid_sample(
            volume, q.reshape(1, b, 1, 1, 3), mode="bilinear", padding_mode="zeros", align_corners=False
        )
        return out.reshape(volume.shape[1], b).t()
    if s == b and bool(torch.equal(scene_index, torch.arange(b, device=scene_index.device))):
        v = volume
    else:
        v = gather_scene(volume, scene_index)
    out = F.grid_sample(v, q, mode="bilinear", padding_mode="zeros", align_corners=False)
    return out.reshape(b, volume.shape[1])


class GraspFCConv3D(nn.Module):
    family: str = "conv3d"
    # TorchScript constants: switched-off branches are not compiled.
    __constants__ = ["use_crop", "swept", "query", "use_clearance"]

    def __init__(self, config: Conv3DConfig) -> None:
        super().__init__()
        self.use_crop = config.use_crop
        self.swept = config.swept
        self.query = config.pooling == "query"
        if config.pooling not in ("query", "global"):
            raise ValueError(f"Conv3DConfig.pooling must be 'query' or 'global', got {config.pooling!r}")
        self.grid_extent = config.grid_size * config.grid_resolution
        c_in = GRID_CHANNELS + (1 if config.swept else 0)
        levels: list[nn.Module] = []
        for c_out, refine in zip(config.channels, config.refine):
            block: list[nn.Module] = [conv_block(c_in, c_out, 2)]
            if refine:
                block.append(conv_block(c_out, c_out, 1))
            levels.append(nn.Sequential(*block))
            c_in = c_out
        self.levels = nn.ModuleList(levels)
        self.pose = PoseMLP(config.pose_width)
        self.crop = (
            CropCNN(GRID_CHANNELS, config.crop_channels, config.crop_out)
            if config.use_crop
            else nn.Identity()
        )
        fused = sum(config.channels) + config.pose_width + (config.crop_out if config.use_crop else 0)
        self.use_clearance = config.use_clearance
        self.clearance = clearance_mlp(config.clearance_width) if config.use_clearance else nn.Identity()
        fused += config.clearance_width if config.use_clearance else 0
        self.head = MLP([fused] + list(config.head) + [1])

    def forward(self, batch: dict[str, Tensor]) -> Tensor:
        return self.forward_cached(batch, self.scene_cache(batch))

    def scene_cache(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        """The trunk's feature volumes ``conv3d_level<i>`` (grasp independent unless ``swept``)."""
        out: dict[str, Tensor] = {}
        if not self.swept:
            h = batch["grid"]
            i = 0
            for level in self.levels:
                h = level(h)
                out["conv3d_level" + str(i)] = h
                i += 1
        return out

    def forward_cached(self, batch: dict[str, Tensor], cache: dict[str, Tensor]) -> Tensor:
        """Logits ``[B]`` from a batch and its scenes' :meth:`scene_cache`."""
        scene_index = batch["scene_index"]
        grid = batch["grid"]
        center = batch["grid_center"]
        if self.swept:
            # The swept channel is per grasp, so the trunk runs once per grasp.
            grid = torch.cat([gather_scene(grid, scene_index), batch["swept_grid"]], dim=1)
            center = gather_scene(center, scene_index)
            scene_index = torch.arange(grid.shape[0], device=grid.device)
        pose = batch["pose"]
        t = pose[:, 6:9]  # grasp point (translation slot of the descriptor)
        # grid_sample wants (x, y, z) = (W, H, D) = our (k, j, i) axes, normalised to [-1, 1].
        rel = (t - gather_scene(center, scene_index)) / (0.5 * self.grid_extent)
        q = rel.flip(1).reshape(-1, 1, 1, 1, 3)
        feats: list[Tensor] = [self.pose(pose)]
        h = grid
        i = 0
        for level in self.levels:
            if self.swept:
                h = level(h)
            else:
                h = cache["conv3d_level" + str(i)]
            i += 1
            if self.query:
                feats.append(trilinear_query(h, q.to(h.dtype), scene_index))
            else:
                feats.append(gather_scene(h.mean(dim=(2, 3, 4)), scene_index))
        if self.use_crop:
            feats.append(self.crop(batch["rot_crop"]))
        if self.use_clearance:
            feats.append(self.clearance(batch["clearance"]))
        return self.head(torch.cat(feats, dim=1)).squeeze(1)
