# SPDX-License-Identifier: Apache-2.0
"""The shipped Franka Panda model."""

from __future__ import annotations

import functools
import pathlib

import numpy as np

from mofeas import _core

#: The Panda's home configuration, [0, -pi/4, 0, -3pi/4, 0, pi/2, pi/4].
HOME = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])


def asset_dir() -> pathlib.Path:
    """Folder of the shipped ``panda_description`` (urdf/, srdf/, meshes/collision/)."""
    return pathlib.Path(__file__).resolve().parent / "assets" / "panda_description"


@functools.cache
def load_panda() -> _core.RobotModel:
    """Loads the shipped Panda (URDF + SRDF, TCP ``panda_hand_tcp``). Cached; the model is immutable."""
    return _core.RobotModel.panda(str(asset_dir()))
