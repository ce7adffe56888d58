# SPDX-License-Identifier: Apache-2.0
"""GraspFC-PTX: a pure-PyTorch Point Transformer V3 encoder with CLS-token pose injection.

PTv3 ingredients, re-implemented without spconv, flash-attn or torch_scatter:
    * Serialization: each point's grid cell gets a z-order and a Hilbert code, plus the "transposed" variants
      (x and y swapped). Blocks cycle through the orders; the order list is shuffled per forward pass only in
      training, so inference is deterministic.
    * Patch attention: tokens sorted by the block's order are cut into patches of ``patch_size`` and attend
      within a patch (padding masked).
    * Conditional positional encoding without sparse convolution: a continuous depthwise convolution over the
      token's neighbours in Hilbert order (a window of ``cpe_neighbors``), weights generated from relative
      positions, followed by a linear layer and LayerNorm.
    * Serialized pooling: tokens sharing the parent cell (code >> 3, i.e. grid stride 2) are merged with
      ``scatter_reduce`` (max for features, mean for positions).
The pose enters through a CLS token (128-unit pose MLP output projected and added to a learned init) that,
with 8 learned register tokens, cross-attends to the encoder tokens; the cross-attention logits get a learned
per-head bias proportional to each token's target-point fraction (target-aware attention). The CLS output is
concatenated with the pose embedding before the BCE head.

Scenes are batched densely: ``[S, M, C]`` token tensors with a ``valid [S, M]`` mask.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from mofeas.models.common import MLP, PoseMLP, clearance_mlp, gather_scene

INVALID_CODE = 1 << 62
SCENE_SHIFT = 40


@dataclass
class PTXConfig:
    num_points: int = 2048
    grid_size: float = 0.02  # stage-0 serialization cell (m), doubled by each pooling
    channels: tuple = (32, 64, 128, 256, 384)
    depths: tuple = (2, 2, 2, 3, 2)
    heads: tuple = (2, 4, 8, 16, 24)
    patch_size: int = 128
    mlp_ratio: int = 4
    cpe_neighbors: int = 16
    shuffle_orders: bool = True
    decoder_dim: int = 256
    decoder_layers: int = 2
    decoder_heads: int = 8
    registers: int = 8
    target_bias: bool = True
    swept: bool = False
    pose_width: int = 128
    head: tuple = (256,)
    #: the gripper-clearance stream (preprocess.clearance.gripper_clearance); not in the paper
    use_clearance: bool = True
    #: the labeller rule the clearance stream mirrors ("jaw", the default; "ball" for model files from before it)
    clearance_rule: str = "jaw"
    clearance_width: int = 64
    code_bits: int = 10


# ------------------------------------------------------------------------------------------------------------
# Serialization


def zorder_encode(grid: Tensor, bits: int) -> Tensor:
    """Morton code of integer cells ``grid [..., 3]`` (x the most significant of each bit triple)."""
    x = grid[..., 0]
    y = grid[..., 1]
    z = grid[..., 2]
    code = torch.zeros_like(x)
    for b in range(bits):
        code = (
            code
            | (((x >> b) & 1) << (3 * b + 2))
            | (((y >> b) & 1) << (3 * b + 1))
            | (((z >> b) & 1) << (3 * b))
        )
    return code


def hilbert_encode(grid: Tensor, bits: int) -> Tensor:
    """3-D Hilbert index of integer cells ``grid [..., 3]`` (Skilling's transpose algorithm, vectorised)."""
    xs: list[Tensor] = [grid[..., 0].clone(), grid[..., 1].clone(), grid[..., 2].clone()]
    n = 3
    q = 1 << (bits - 1)
    # Inverse undo excess work.
    while q > 1:
        p = q - 1
        for i in range(n):
            bit = (xs[i] & q) != 0
            if i == 0:
                xs[0] = torch.where(bit, xs[0] ^ p, xs[0])
            else:
                t = (xs[0] ^ xs[i]) & p
                x0 = torch.where(bit, xs[0] ^ p, xs[0] ^ t)
                xi = torch.where(bit, xs[i], xs[i] ^ t)
                xs[0] = x0
                xs[i] = xi
        q = q >> 1
    # Gray encode.
    for i in range(1, n):
        xs[i] = xs[i] ^ xs[i - 1]
    t = torch.zeros_like(xs[0])
    q = 1 << (bits - 1)
    while q > 1:
        t = torch.where((xs[n - 1] & q) != 0, t ^ (q - 1), t)
        q = q >> 1
    for i in range(n):
        xs[i] = xs[i] ^ t
    # Interleave the transposed form: X[0] holds the most significant bit of each triple.
    code = torch.zeros_like(xs[0])
    for b in range(bits - 1, -1, -1):
        for i in range(n):
            code = (code << 1) | ((xs[i] >> b) & 1)
    return code


def serialize(grid: Tensor, valid: Tensor, bits: int) -> Tensor:
    """Codes of the orders ``[4, S, M]``: z, z-trans, hilbert, hilbert-trans; padding gets a huge code."""
    trans = torch.stack([grid[..., 1], grid[..., 0], grid[..., 2]], dim=-1)
    codes = torch.stack(
        [
            zorder_encode(grid, bits),
            zorder_encode(trans, bits),
            hilbert_encode(grid, bits),
            hilbert_encode(trans, bits),
        ]
    )
    return torch.where(valid.unsqueeze(0), codes, torch.full_like(codes, 4611686018427387904))


def gather_tokens(x: Tensor, index: Tensor) -> Tensor:
    """``x [S, M, C]`` gathered along M by ``index [S, K]`` -> ``[S, K, C]``."""
    return torch.gather(x, 1, index.unsqueeze(2).expand(-1, -1, x.shape[2]))


# ------------------------------------------------------------------------------------------------------------
# Encoder blocks


class PointCPE(nn.Module):
    """Conditional positional encoding: continuous depthwise conv over serialized neighbours + Linear + LN."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.weight = nn.Linear(3, channels)
        self.linear = nn.Linear(channels, channels)
        self.norm = nn.LayerNorm(channels)

    def forward(self, x: Tensor, xyz: Tensor, valid: Tensor, neighbors: Tensor, scale: float) -> Tensor:
        s, m, k = neighbors.shape
        c = x.shape[2]
        flat = neighbors.reshape(s, m * k)
        nx = gather_tokens(x, flat).reshape(s, m, k, c)
        nxyz = gather_tokens(xyz, flat).reshape(s, m, k, 3)
        nvalid = torch.gather(valid, 1, flat).reshape(s, m, k, 1).to(x.dtype)
        rel = (nxyz - xyz.unsqueeze(2)) / scale * nvalid
        # sum_k (W rel_k + b) * x_k = W-contraction of sum_k rel_k x_k^T, plus b * sum_k x_k: one small batched
        # matmul per token instead of three elementwise products over [S, M, k, C].
        nxv = nx * nvalid
        moment = torch.matmul(rel.to(x.dtype).transpose(2, 3), nxv)  # [S, M, 3, C]
        h = (moment * self.weight.weight.t().reshape(1, 1, 3, c)).sum(2)
        h = h + self.weight.bias * nxv.sum(2)
        h = h / nvalid.sum(2).clamp(min=1.0)
        return self.norm(self.linear(h))


class SerializedAttention(nn.Module):
    """Multi-head self-attention inside patches of tokens sorted by one serialization order."""

    def __init__(self, channels: int, heads: int, patch_size: int) -> None:
        super().__init__()
        self.heads = heads
        self.patch_size = patch_size
        self.qkv = nn.Linear(channels, 3 * channels)
        self.proj = nn.Linear(channels, channels)

    def forward(self, x: Tensor, valid: Tensor, order: Tensor, inverse: Tensor) -> Tensor:
        s, m, c = x.shape
        p = min(self.patch_size, m)
        xs = gather_tokens(x, order)
        vs = torch.gather(valid, 1, order)
        pad = (p - m % p) % p
        if pad > 0:
            xs = F.pad(xs, [0, 0, 0, pad])
            vs = F.pad(vs, [0, pad], value=False)
        n = (m + pad) // p
        d = c // self.heads
        qkv = self.qkv(xs).reshape(s * n, p, 3, self.heads, d).permute(2, 0, 3, 1, 4)
        eye = torch.eye(p, dtype=torch.bool, device=x.device).reshape(1, 1, p, p)
        mask = vs.reshape(s * n, 1, 1, p) | eye  # padding queries attend to themselves only
        o = F.scaled_dot_product_attention(qkv[0], qkv[1], qkv[2], attn_mask=mask)
        o = o.transpose(1, 2).reshape(s, n * p, c)[:, :m]
        return gather_tokens(self.proj(o), inverse)


class Block(nn.Module):
    def __init__(self, channels: int, heads: int, patch_size: int, mlp_ratio: int) -> None:
        super().__init__()
        self.cpe = PointCPE(channels)
        self.norm1 = nn.LayerNorm(channels)
        self.attn = SerializedAttention(channels, heads, patch_size)
        self.norm2 = nn.LayerNorm(channels)
        self.mlp = nn.Sequential(
            nn.Linear(channels, channels * mlp_ratio), nn.GELU(), nn.Linear(channels * mlp_ratio, channels)
        )

    def forward(
        self,
        x: Tensor,
        xyz: Tensor,
        valid: Tensor,
        order: Tensor,
        inverse: Tensor,
        neighbors: Tensor,
        scale: float,
    ) -> Tensor:
        x = x + self.cpe(x, xyz, valid, neighbors, scale)
        x = x + self.attn(self.norm1(x), valid, order, inverse)
        x = x + self.mlp(self.norm2(x))
        return x * valid.unsqueeze(2).to(x.dtype)


class SerializedPooling(nn.Module):
    """Merge tokens of the same parent cell (grid stride 2) with ``scatter_reduce``."""

    def __init__(self, c_in: int, c_out: int, bits: int) -> None:
        super().__init__()
        self.bits = bits
        self.proj = nn.Linear(c_in, c_out)
        self.norm = nn.LayerNorm(c_out)
        self.act = nn.GELU()

    def forward(self, x: Tensor, xyz: Tensor, grid: Tensor, valid: Tensor, tfrac: Tensor) -> list[Tensor]:
        s = x.shape[0]
        nz = torch.nonzero(valid)
        si = nz[:, 0]
        mi = nz[:, 1]
        g = grid[si, mi] >> 1
        key = (si << 40) + zorder_encode(g, self.bits)
        uniq, inverse = torch.unique(key, sorted=True, return_inverse=True)
        u = uniq.shape[0]
        f = self.proj(x[si, mi])
        c = f.shape[1]
        pooled = torch.zeros(u, c, dtype=f.dtype, device=f.device).scatter_reduce(
            0, inverse.unsqueeze(1).expand(-1, c), f, reduce="amax", include_self=False
        )
        idx3 = inverse.unsqueeze(1).expand(-1, 3)
        pxyz = torch.zeros(u, 3, dtype=xyz.dtype, device=xyz.device).scatter_reduce(
            0, idx3, xyz[si, mi], reduce="mean", include_self=False
        )
        pgrid = torch.zeros(u, 3, dtype=grid.dtype, device=grid.device).scatter_reduce(
            0, idx3, g, reduce="amin", include_self=False
        )
        ptf = torch.zeros(u, dtype=tfrac.dtype, device=tfrac.device).scatter_reduce(
            0, inverse, tfrac[si, mi], reduce="mean", include_self=False
        )
        cluster_scene = uniq >> 40
        counts = torch.bincount(cluster_scene, minlength=s)
        start = torch.cumsum(counts, 0) - counts
        pos = torch.arange(u, device=x.device) - start[cluster_scene]
        m2 = int(counts.max())
        pooled = self.act(self.norm(pooled))
        new_x = torch.zeros(s, m2, c, dtype=pooled.dtype, device=x.device)
        new_x[cluster_scene, pos] = pooled
        new_xyz = torch.zeros(s, m2, 3, dtype=xyz.dtype, device=x.device)
        new_xyz[cluster_scene, pos] = pxyz
        new_grid = torch.zeros(s, m2, 3, dtype=grid.dtype, device=x.device)
        new_grid[cluster_scene, pos] = pgrid
        new_valid = torch.zeros(s, m2, dtype=torch.bool, device=x.device)
        new_valid[cluster_scene, pos] = torch.ones(u, dtype=torch.bool, device=x.device)
        new_tf = torch.zeros(s, m2, dtype=tfrac.dtype, device=x.device)
        new_tf[cluster_scene, pos] = ptf
        return [new_x, new_xyz, new_grid, new_valid.to(x.dtype), new_tf]


class Stage(nn.Module):
    def __init__(self, channels: int, depth: int, heads: int, patch_size: int, mlp_ratio: int) -> None:
        super().__init__()
        self.blocks = nn.ModuleList([Block(channels, heads, patch_size, mlp_ratio) for _ in range(depth)])
        self.neighbors = 16
        self.bits = 10

    def forward(
        self, x: Tensor, xyz: Tensor, grid: Tensor, valid: Tensor, order_perm: Tensor, scale: float
    ) -> Tensor:
        vb = valid > 0.5
        codes = serialize(grid, vb, self.bits)
        orders = torch.argsort(codes, dim=2, stable=True)  # [4, S, M]
        inverses = torch.argsort(orders, dim=2)
        neighbors = window_neighbors(orders[2], inverses[2], vb, self.neighbors)
        for j, block in enumerate(self.blocks):
            o = int(order_perm[j % 4])
            x = block(x, xyz, vb, orders[o], inverses[o], neighbors, scale)
        return x


def window_neighbors(order: Tensor, inverse: Tensor, valid: Tensor, k: int) -> Tensor:
    """Neighbours of each token in one serialization order: ``k`` tokens around it, ``[S, M, k]``."""
    s, m = order.shape
    count = valid.sum(1, keepdim=True).long()  # valid tokens sort first
    half = k // 2
    offsets = torch.arange(k, device=order.device) - half
    rank = inverse.unsqueeze(2) + offsets.reshape(1, 1, k)
    hi = (count - 1).clamp(min=0).unsqueeze(2)
    rank = torch.minimum(torch.maximum(rank, torch.zeros_like(rank)), hi.expand(s, m, k))
    return torch.gather(order, 1, rank.reshape(s, m * k)).reshape(s, m, k)


class PTv3Encoder(nn.Module):
    def __init__(self, config: PTXConfig, in_channels: int) -> None:
        super().__init__()
        self.grid_size = config.grid_size
        self.bits = config.code_bits
        self.cpe_neighbors = config.cpe_neighbors
        self.shuffle_orders = config.shuffle_orders
        c0 = config.channels[0]
        self.embed = nn.Sequential(nn.Linear(in_channels, c0), nn.LayerNorm(c0), nn.GELU())
        pools: list[nn.Module] = []
        stages: list[nn.Module] = []
        for i, (c, d, h) in enumerate(zip(config.channels, config.depths, config.heads)):
            if i > 0:
                pools.append(SerializedPooling(config.channels[i - 1], c, config.code_bits))
            stage = Stage(c, d, h, config.patch_size, config.mlp_ratio)
            stage.neighbors = config.cpe_neighbors
            stage.bits = config.code_bits
            stages.append(stage)
        self.pools = nn.ModuleList(pools)
        self.stages = nn.ModuleList(stages)
        self.out_channels = config.channels[-1]

    def forward(self, xyz: Tensor, feat: Tensor) -> list[Tensor]:
        """``xyz [S, M, 3]``, ``feat [S, M, F]`` -> tokens, valid mask, target fraction of the last stage."""
        x = self.embed(feat)
        lo = xyz.amin(1, keepdim=True)
        grid = torch.floor((xyz - lo) / self.grid_size).long().clamp(0, (1 << self.bits) - 1)
        valid = torch.ones(xyz.shape[0], xyz.shape[1], dtype=x.dtype, device=xyz.device)
        tfrac = feat[:, :, 4].float()  # one-hot target channel (features: rel xyz 3, one-hot 3, ...)
        if self.training and self.shuffle_orders:
            order_perm = torch.randperm(4, device=xyz.device)
        else:
            order_perm = torch.arange(4, device=xyz.device)
        scale = self.grid_size
        for i, stage in enumerate(self.stages):
            if i > 0:
                for k, pool in enumerate(self.pools):
                    if k == i - 1:
                        pooled = pool(x, xyz, grid, valid > 0.5, tfrac)
                        x = pooled[0]
                        xyz = pooled[1]
                        grid = pooled[2]
                        valid = pooled[3]
                        tfrac = pooled[4]
                scale = scale * 2.0
            x = stage(x, xyz, grid, valid, order_perm, scale)
        return [x, valid > 0.5, tfrac]


# ------------------------------------------------------------------------------------------------------------
# Pose injection


class CrossAttention(nn.Module):
    def __init__(self, dim: int, heads: int, target_bias: bool) -> None:
        super().__init__()
        self.heads = heads
        self.q = nn.Linear(dim, dim)
        self.kv = nn.Linear(dim, 2 * dim)
        self.proj = nn.Linear(dim, dim)
        self.use_target_bias = target_bias
        self.target_bias = nn.Parameter(torch.ones(heads) if target_bias else torch.zeros(heads))
        self.target_bias.requires_grad_(target_bias)

    def forward(
        self, query: Tensor, memory: Tensor, valid: Tensor, tfrac: Tensor, scene_index: Tensor
    ) -> Tensor:
        b, nq, dim = query.shape
        s, m, _ = memory.shape
        d = dim // self.heads
        q = self.q(query).reshape(b, nq, self.heads, d).transpose(1, 2)  # [B, H, Q, d]
        kv = self.kv(memory).reshape(s, m, 2, self.heads, d).permute(2, 0, 3, 1, 4)  # [2, S, H, M, d]
        if s == 1:
            k = kv[0].expand(b, -1, -1, -1)
            v = kv[1].expand(b, -1, -1, -1)
            vm = valid.expand(b, -1)
            tf = tfrac.expand(b, -1)
        else:
            k = kv[0].index_select(0, scene_index)
            v = kv[1].index_select(0, scene_index)
            vm = valid.index_select(0, scene_index)
            tf = tfrac.index_select(0, scene_index)
        bias = self.target_bias.to(q.dtype).reshape(1, self.heads, 1, 1) * tf.to(q.dtype).reshape(b, 1, 1, m)
        bias = bias.masked_fill(~vm.reshape(b, 1, 1, m), float("-inf"))
        o = F.scaled_dot_product_attention(q, k, v, attn_mask=bias)
        return self.proj(o.transpose(1, 2).reshape(b, nq, dim))


class DecoderLayer(nn.Module):
    def __init__(self, dim: int, heads: int, target_bias: bool) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(dim)
        self.self_attn = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.norm2 = nn.LayerNorm(dim)
        self.cross = CrossAttention(dim, heads, target_bias)
        self.norm3 = nn.LayerNorm(dim)
        self.mlp = nn.Sequential(nn.Linear(dim, 4 * dim), nn.GELU(), nn.Linear(4 * dim, dim))

    def forward(self, q: Tensor, memory: Tensor, valid: Tensor, tfrac: Tensor, scene_index: Tensor) -> Tensor:
        h = self.norm1(q)
        q = q + self.self_attn(h, h, h, need_weights=False)[0]
        q = q + self.cross(self.norm2(q), memory, valid, tfrac, scene_index)
        q = q + self.mlp(self.norm3(q))
        return q


class GraspFCPTX(nn.Module):
    family: str = "ptx"
    # TorchScript constants: switched-off branches are not compiled.
    __constants__ = ["swept", "use_clearance"]

    def __init__(self, config: PTXConfig) -> None:
        super().__init__()
        self.swept = config.swept
        in_channels = 6 + (1 if config.swept else 0)
        self.encoder = PTv3Encoder(config, in_channels)
        dim = config.decoder_dim
        self.memory_proj = nn.Sequential(
            nn.LayerNorm(self.encoder.out_channels), nn.Linear(self.encoder.out_channels, dim)
        )
        self.pose = PoseMLP(config.pose_width)
        self.cls_init = nn.Parameter(torch.zeros(1, 1, dim))
        self.cls_proj = nn.Linear(config.pose_width, dim)
        self.registers = nn.Parameter(torch.randn(1, max(config.registers, 0), dim) * 0.02)
        self.layers = nn.ModuleList(
            [
                DecoderLayer(dim, config.decoder_heads, config.target_bias)
                for _ in range(config.decoder_layers)
            ]
        )
        self.out_norm = nn.LayerNorm(dim)
        self.use_clearance = config.use_clearance
        self.clearance = clearance_mlp(config.clearance_width) if config.use_clearance else nn.Identity()
        extra = config.clearance_width if config.use_clearance else 0
        self.head = MLP([dim + config.pose_width + extra] + list(config.head) + [1])

    def forward(self, batch: dict[str, Tensor]) -> Tensor:
        return self.forward_cached(batch, self.scene_cache(batch))

    def scene_cache(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        """The encoder's tokens (grasp independent unless ``swept``), reusable across grasp batches."""
        out: dict[str, Tensor] = {}
        if not self.swept:
            xyz = batch["cloud_xyz"]
            feat = torch.cat([xyz - batch["centroid"].unsqueeze(1), batch["cloud_feat"]], dim=2)
            enc = self.encoder(xyz, feat)
            out["ptx_memory"] = self.memory_proj(enc[0])
            out["ptx_valid"] = enc[1]
            out["ptx_tfrac"] = enc[2]
        return out

    def forward_cached(self, batch: dict[str, Tensor], cache: dict[str, Tensor]) -> Tensor:
        """Logits ``[B]`` from a batch and its scenes' :meth:`scene_cache`."""
        scene_index = batch["scene_index"]
        if self.swept:
            xyz = batch["cloud_xyz"]
            feat = torch.cat([xyz - batch["centroid"].unsqueeze(1), batch["cloud_feat"]], dim=2)
            xyz = gather_scene(xyz, scene_index)
            feat = torch.cat([gather_scene(feat, scene_index), batch["swept_points"].unsqueeze(2)], dim=2)
            scene_index = torch.arange(xyz.shape[0], device=xyz.device)
            enc = self.encoder(xyz, feat)
            memory = self.memory_proj(enc[0])
            valid = enc[1]
            tfrac = enc[2]
        else:
            memory = cache["ptx_memory"]
            valid = cache["ptx_valid"]
            tfrac = cache["ptx_tfrac"]
        pose = self.pose(batch["pose"])
        b = pose.shape[0]
        cls = self.cls_init + self.cls_proj(pose).unsqueeze(1)
        q = torch.cat([cls, self.registers.expand(b, -1, -1)], dim=1)
        for layer in self.layers:
            q = layer(q, memory, valid, tfrac, scene_index)
        out = self.out_norm(q[:, 0])
        feats = [out, pose]
        if self.use_clearance:
            feats.append(self.clearance(batch["clearance"]))
        return self.head(torch.cat(feats, dim=1)).squeeze(1)
