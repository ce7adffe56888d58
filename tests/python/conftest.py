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


def random_configurations(robot, n: int, seed: int) -> np.ndarray:
    """Uniform in-limit configurations."""
    rng = np.random.default_rng(seed)
    lower, upper = np.asarray(robot.lower_limits), np.asarray(robot.upper_limits)
    return lower + rng.random((n, robot.dof)) * (upper - lower)
