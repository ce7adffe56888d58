# SPDX-License-Identifier: Apache-2.0
"""The native farthest-point sampling (mofeas._core, the C++ cascade's) against the exported models' own
TorchScript sampling: the same indices, index for index, including the clouds where ties decide."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from mofeas import _core
from mofeas.models import preprocess as pp

scripted_fps = torch.jit.script(pp.farthest_point_sample)


def scene_like(seed: int, n: int) -> np.ndarray:
    """A table plane with two object blobs, the shape of a benchmark cloud."""
    rng = np.random.default_rng(seed)
    n_obj = n // 6
    table = np.c_[
        rng.uniform(0.2, 0.9, n - 2 * n_obj),
        rng.uniform(-0.4, 0.4, n - 2 * n_obj),
        rng.normal(0.0, 1e-3, n - 2 * n_obj),
    ]
    a = np.array([0.5, 0.1, 0.05]) + rng.normal(0, 0.02, (n_obj, 3))
    b = np.array([0.6, -0.1, 0.04]) + rng.normal(0, 0.03, (n_obj, 3))
    return np.r_[table, a, b].astype(np.float32)


def clouds():
    rng = np.random.default_rng(7)
    yield "scene_12000", scene_like(0, 12000), 2048
    yield "scene_3000", scene_like(1, 3000), 1024
    yield "uniform", rng.uniform(-1, 1, (4000, 3)).astype(np.float32), 512
    # exact distance ties everywhere: an integer lattice (lowest index must win, as in torch.argmax)
    g = (
        np.stack(np.meshgrid(*[np.arange(12)] * 3, indexing="ij"), -1).reshape(-1, 3).astype(np.float32)
        * 0.01
    )
    yield "lattice", g, 700
    yield "lattice_shuffled", g[rng.permutation(len(g))], 700
    # duplicated points (zero distances, repeated maxima)
    base = rng.uniform(0, 0.1, (50, 3)).astype(np.float32)
    yield "duplicates", np.repeat(base, 40, axis=0), 80
    yield "all_same", np.ones((300, 3), np.float32), 10
    # far from the origin (rounding of large coordinates) and very small extents
    yield "offset", (rng.uniform(0, 0.5, (3000, 3)) + 1000.0).astype(np.float32), 300
    yield "tiny", rng.uniform(0, 1e-5, (2000, 3)).astype(np.float32), 400
    # squared differences that underflow float32 (subnormal and zero distances)
    yield "underflow", rng.uniform(0, 1e-19, (600, 3)).astype(np.float32), 100
    yield "fewer_than_k", rng.uniform(0, 1, (7, 3)).astype(np.float32), 20
    yield "one_point", np.zeros((1, 3), np.float32), 5
    yield "k_zero", rng.uniform(0, 1, (10, 3)).astype(np.float32), 0


@pytest.mark.parametrize("name,points,k", list(clouds()), ids=[c[0] for c in clouds()])
def test_native_fps_equals_the_exported_sampling(name, points, k):
    expected = scripted_fps(torch.from_numpy(points), k).numpy()
    got = _core.farthest_point_sample(points, k)
    assert got.dtype == np.int64 and got.shape == (k,)
    assert got.tolist() == expected.tolist()
    # eager Python agrees too (the scripted and the eager function are the training and export paths)
    if len(points) <= 4000:
        assert got.tolist() == pp.farthest_point_sample(torch.from_numpy(points), k).tolist()


def test_native_fps_converts_float64_like_torch_float():
    p64 = scene_like(3, 2000).astype(np.float64) + 1e-9  # not representable in float32
    expected = scripted_fps(torch.from_numpy(p64).float(), 256).numpy()
    assert _core.farthest_point_sample(p64, 256).tolist() == expected.tolist()


@pytest.mark.parametrize(
    "points,k,match",
    [
        (np.zeros((0, 3), np.float32), 4, "no points"),
        (np.array([[0, 0, 0], [1, np.nan, 0]], np.float32), 2, "point 1 coordinate 1"),
        (np.array([[0, 0, np.inf]], np.float32), 1, "point 0 coordinate 2"),
        (np.zeros((5, 2), np.float32), 2, r"shape \[N, 3\]"),
        (np.zeros((5, 3), np.float32), -1, "k must be >= 0"),
        (np.array([["a", "b", "c"]]), 1, "do not convert to float32"),
    ],
)
def test_native_fps_bad_input(points, k, match):
    with pytest.raises(ValueError, match=match):
        _core.farthest_point_sample(points, k)
