# SPDX-License-Identifier: Apache-2.0
"""GraspFC-NNet: pose MLP + PointNet over the local crop + PointNeXt-S over the global FPS cloud.

The three streams are concatenated and fused by a two-layer MLP. The local and global branches can be switched
off for the paper's branch ablation (Pose + local 0.42M, Pose + global 1.41M, full 1.65M). A fourth, small stream
(not in the paper, ~6K parameters, ``use_clearance``) embeds the gripper-clearance features of
:func:`mofeas.models.preprocess.clearance.gripper_clearance`; model files written before it load with it off.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from mofeas.models.common import MLP, PoseMLP, clearance_mlp, gather_scene


@dataclass
class NNetConfig:
    num_points: int = 2048  # the paper's main configuration (4096 is the other supported size)
    crop_points: int = 256
    crop_radius: float = 0.12
    use_local: bool = True
    use_global: bool = True
    #: the gripper-clearance branch (preprocess.clearance.gripper_clearance); not in the paper
    use_clearance: bool = True
    #: the labeller rule the clearance stream mirrors ("jaw", the default; "ball" for model files from before it)
    clearance_rule: str = "jaw"
    clearance_width: int = 64
    pose_width: int = 128
    local_widths: tuple = (64, 128, 256)  # shared per-point MLP
    local_post: tuple = (512,)  # MLP after the max-pool (once per grasp, not per point)
    local_out: int = 256
    width: int = 32  # PointNeXt-S stem width
    stages: int = 4  # set-abstraction stages, stride 4 each
    neighbors: int = 16  # ball-query neighbours per centre (PointNeXt uses 32; 16 halves the cost)
    radius: float = 0.05  # first-stage ball radius (m), doubled per stage
    sa_layers: int = 3  # linear layers per set-abstraction MLP
    global_out: int = 512
    fusion_width: int = 256


class PointNetLocal(nn.Module):
    """PointNet over the grasp-frame local crop: shared per-point MLP, masked max-pool, then an MLP.

    Most of the branch's parameters sit after the pool, where they run once per grasp instead of once per
    crop point (``B x 256``): that keeps the per-candidate cost of the cascade low at the same size.
    """

    def __init__(self, widths: tuple, post: tuple, out: int) -> None:
        super().__init__()
        self.mlp = MLP([6] + list(widths))
        layers: list[nn.Module] = []
        c = widths[-1]
        for w in list(post) + [out]:
            layers += [nn.LayerNorm(c), nn.GELU(), nn.Linear(c, w)]
            c = w
        self.out = nn.Sequential(*layers)

    def forward(self, feat: Tensor, mask: Tensor) -> Tensor:
        # Empty slots repeat the first valid point, so the max over all slots is
        # the max over the valid ones without masking the [B, k, C] activations (PointNet++ ball-query padding).
        first = mask.to(feat.dtype).argmax(1)  # the first valid slot (0 unless rounding says otherwise)
        fill = torch.gather(feat, 1, first.view(-1, 1, 1).expand(-1, 1, feat.shape[2]))
        feat = torch.where(mask.unsqueeze(2), feat, fill)
        h = self.mlp(feat)  # [B, k, C]
        pooled = h.amax(1)
        any_valid = mask.any(1, keepdim=True)
        pooled = torch.where(any_valid, pooled, torch.zeros_like(pooled))
        return self.out(pooled)


class SetAbstraction(nn.Module):
    """PointNeXt set abstraction: kNN grouping inside a ball, relative xyz, 2-layer MLP, max over neighbours.

    Centres are the first ``M / stride`` points: the input is FPS-ordered, so that prefix is itself an FPS.
    """

    def __init__(
        self, c_in: int, c_out: int, stride: int, neighbors: int, radius: float, layers: int
    ) -> None:
        super().__init__()
        self.stride = stride
        self.neighbors = neighbors
        self.radius = radius
        mods: list[nn.Module] = [nn.Linear(c_in + 3, c_out), nn.LayerNorm(c_out), nn.GELU()]
        for _ in range(layers - 1):
            mods += [nn.Linear(c_out, c_out), nn.LayerNorm(c_out), nn.GELU()]
        self.mlp = nn.Sequential(*mods)

    def forward(self, xyz: Tensor, feat: Tensor) -> list[Tensor]:
        s, m, c = feat.shape
        m_out = max(1, m // self.stride)
        centers = xyz[:, :m_out]
        dist = torch.cdist(centers, xyz)  # [S, m_out, m]
        k = min(self.neighbors, m)
        d, idx = torch.topk(dist, k, dim=2, largest=False, sorted=True)
        # Neighbours outside the ball are replaced by the nearest one (PointNeXt ball query semantics).
        idx = torch.where(d <= self.radius, idx, idx[:, :, :1].expand(-1, -1, k))
        flat = idx.reshape(s, -1)
        nxyz = torch.gather(xyz, 1, flat.unsqueeze(2).expand(-1, -1, 3)).reshape(s, m_out, k, 3)
        nfeat = torch.gather(feat, 1, flat.unsqueeze(2).expand(-1, -1, c)).reshape(s, m_out, k, c)
        rel = (nxyz - centers.unsqueeze(2)) / self.radius
        h = self.mlp(torch.cat([nfeat, rel], dim=3))
        return [centers, h.amax(2)]


class PointNeXtS(nn.Module):
    """PointNeXt-S encoder (no InvResMLP blocks) over the global FPS cloud with one-hot features."""

    def __init__(self, width: int, stages: int, neighbors: int, radius: float, out: int, layers: int) -> None:
        super().__init__()
        self.stem = nn.Sequential(nn.Linear(3 + 3, width), nn.LayerNorm(width), nn.GELU())
        blocks: list[nn.Module] = []
        c = width
        r = radius
        for _ in range(stages):
            blocks.append(SetAbstraction(c, c * 2, 4, neighbors, r, layers))
            c = c * 2
            r = r * 2.0
        self.stages = nn.ModuleList(blocks)
        self.head = nn.Sequential(nn.Linear(c, out), nn.LayerNorm(out), nn.GELU())

    def forward(self, xyz: Tensor, onehot: Tensor, centroid: Tensor) -> Tensor:
        rel = xyz - centroid.unsqueeze(1)
        h = self.stem(torch.cat([rel, onehot], dim=2))
        p = rel
        for stage in self.stages:
            out = stage(p, h)
            p = out[0]
            h = out[1]
        return self.head(h.amax(1))


class GraspFCNNet(nn.Module):
    family: str = "nnet"
    # TorchScript constants: switched-off branches are not compiled.
    __constants__ = ["use_local", "use_global", "use_clearance"]

    def __init__(self, config: NNetConfig) -> None:
        super().__init__()
        self.use_local = config.use_local
        self.use_global = config.use_global
        self.use_clearance = config.use_clearance
        self.pose = PoseMLP(config.pose_width)
        fused = config.pose_width
        self.local = PointNetLocal(config.local_widths, config.local_post, config.local_out)
        self.globl = PointNeXtS(
            config.width, config.stages, config.neighbors, config.radius, config.global_out, config.sa_layers
        )
        if not config.use_local:
            self.local = nn.Identity()  # type: ignore[assignment]
        else:
            fused += config.local_out
        if not config.use_global:
            self.globl = nn.Identity()  # type: ignore[assignment]
        else:
            fused += config.global_out
        # Built last, and only when on, so a use_clearance=False model initialises exactly as before it existed.
        self.clearance = clearance_mlp(config.clearance_width) if config.use_clearance else nn.Identity()
        fused += config.clearance_width if config.use_clearance else 0
        self.fusion = nn.Sequential(
            nn.Linear(fused, config.fusion_width),
            nn.LayerNorm(config.fusion_width),
            nn.GELU(),
            nn.Linear(config.fusion_width, 1),
        )

    def forward(self, batch: dict[str, Tensor]) -> Tensor:
        return self.forward_cached(batch, self.scene_cache(batch))

    def scene_cache(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        """The grasp-independent encodings (the PointNeXt feature ``[S, C]``), reusable across grasp batches."""
        out: dict[str, Tensor] = {}
        if self.use_global:
            out["nnet_global"] = self.globl(batch["cloud_xyz"], batch["cloud_feat"], batch["centroid"])
        return out

    def forward_cached(self, batch: dict[str, Tensor], cache: dict[str, Tensor]) -> Tensor:
        """Logits ``[B]`` from a batch and its scenes' :meth:`scene_cache`."""
        feats = [self.pose(batch["pose"])]
        if self.use_clearance:
            feats.append(self.clearance(batch["clearance"]))
        if self.use_local:
            feats.append(self.local(batch["crop_feat"], batch["crop_mask"]))
        if self.use_global:
            feats.append(gather_scene(cache["nnet_global"], batch["scene_index"]))
        return self.fusion(torch.cat(feats, dim=1)).squeeze(1)
