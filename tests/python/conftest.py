# SPDX-License-Identifier: Apache-2.0
"""Shared fixtures. Test data is found by path relative to this file, never the working directory."""

from __future__ import annotations

import pathlib

import numpy as np
import pytest

REPO_ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def panda():
    import mofeas

    return mofeas.load_panda()


@pytest.fixture(scope="session")
def urdf_path():
    import mofeas

    return mofeas.asset_dir() / "urdf" / "panda.urdf"


@pytest.fixture(autouse=True, scope="module")
def one_torch_thread(request):
    """One torch thread in modules that use torch (CI has 2 shared cores); module scope so it also covers
    module fixtures. Modules that never import torch are left alone (and do not pay for importing it)."""
    import sys

    torch = sys.modules.get("torch")
    if torch is None:
        yield
        return
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)


def random_configurations(robot, n: int, seed: int) -> np.ndarray:
    """Uniform in-limit configurations."""
    rng = np.random.default_rng(seed)
    lower, upper = np.asarray(robot.lower_limits), np.asarray(robot.upper_limits)
    return lower + rng.random((n, robot.dof)) * (upper - lower)
