# SPDX-License-Identifier: Apache-2.0
"""Exported GraspFC models with random weights (paper structure, tiny or full widths) for the cascade tests
(Python and ctest's fixture) and tools/bench_cascade.py. No training: the cascade's contract does not depend
on what the weights learned."""

from __future__ import annotations

import pathlib

import numpy as np
import torch
from mofeas.models import build_model, build_preprocessor, make_config
from mofeas.models.common import count_parameters
from mofeas.models.export import ExportedGraspFC, metadata_of, quiet_jit, save_exported

# Small widths (the tests' configurations too), so scripting and scoring take well under a second.
TINY = {
    "nnet": dict(num_points=128, crop_points=32),
    "conv3d": dict(
        grid_size=32, channels=(8, 16, 16, 32, 32), crop_channels=(8, 8, 8), head=(64,), rot_crop_size=12
    ),
    "ptx": dict(
        num_points=128,
        channels=(16, 16, 32, 32, 32),
        heads=(1, 2, 2, 4, 4),
        depths=(1, 1, 1, 1, 1),
        decoder_dim=32,
        decoder_heads=2,
        patch_size=32,
        cpe_neighbors=8,
    ),
}


def export_untrained(
    family: str,
    path: pathlib.Path,
    overrides: dict | None = None,
    seed: int = 0,
    canonicalize: bool = False,
    threshold: float = 0.0,
) -> pathlib.Path:
    """Script a randomly initialised model of ``family`` with mofeas metadata into ``path``."""
    torch.manual_seed(seed)
    cfg_over = TINY[family] if overrides is None else overrides
    cfg = make_config(family, cfg_over)
    model = build_model(family, cfg).eval()
    pre = build_preprocessor(family, cfg, canonicalize=canonicalize)
    module = ExportedGraspFC(pre, model, threshold).eval()
    meta = metadata_of(
        {
            "family": family,
            "threshold": threshold,
            "canonicalize": canonicalize,
            "data_hash": "untrained",
            "model_config": {k: list(v) if isinstance(v, tuple) else v for k, v in cfg_over.items()},
            "parameters": count_parameters(model),
        }
    )
    with quiet_jit():
        scripted = torch.jit.script(module)
    save_exported(scripted, path, meta)
    return pathlib.Path(path)


def load_scripted(path: pathlib.Path):
    with quiet_jit():
        return torch.jit.load(str(path), map_location="cpu")


def base_frame_inputs(seed: int, b: int, n_table: int = 300, n_obj: int = 80, n_distractor: int = 40):
    """A table patch with one target box and one distractor (robot base frame) and ``b`` grasps around it."""
    from toys.data import random_rotation

    rng = np.random.default_rng(seed)
    table = np.c_[rng.uniform(0.3, 0.8, n_table), rng.uniform(-0.3, 0.3, n_table), np.zeros(n_table)]
    tc = np.array([0.55, rng.uniform(-0.1, 0.1), 0.04])
    obj = tc + rng.uniform(-0.03, 0.03, (n_obj, 3))
    dc = np.array([0.65, rng.uniform(-0.2, 0.2), 0.03])
    dis = dc + rng.uniform(-0.03, 0.03, (n_distractor, 3))
    points = np.concatenate([table, obj, dis]).astype(np.float32)
    seg = np.r_[np.zeros(n_table), np.ones(n_obj), np.full(n_distractor, 2)].astype(np.int64)
    g = np.zeros((b, 17), np.float32)
    for i in range(b):
        g[i, 0] = rng.uniform(0.1, 1.1)
        g[i, 1] = rng.uniform(0.02, 0.08)
        g[i, 2] = 0.02
        g[i, 3] = rng.uniform(0.01, 0.04)
        g[i, 4:13] = random_rotation(rng).reshape(-1)
        g[i, 13:16] = tc + rng.uniform(-0.03, 0.03, 3)
        g[i, 16] = 7
    return points, seg, g
