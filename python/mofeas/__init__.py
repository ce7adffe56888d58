# SPDX-License-Identifier: Apache-2.0
"""mofeas: motion-feasibility prediction for a Franka Panda.

The C++ core lives in the private extension ``mofeas._core``; this package re-exports its public API.
"""

import importlib.metadata as _metadata

from mofeas import io
from mofeas._core import (
    FileFormatError,
    IkResult,
    IkSettings,
    InvalidInputError,
    LabelSettings,
    MofeasError,
    RobotModel,
    RrtConnectSettings,
)
from mofeas.collision import CollisionChecker, RobotGeometry, Scene
from mofeas.labelling import label
from mofeas.robot import HOME, asset_dir, load_panda

#: The installed distribution's version (pyproject.toml; CMake reads the same file): one home.
__version__ = _metadata.version("mofeas")

__all__ = [
    "HOME",
    "CollisionChecker",
    "FileFormatError",
    "IkResult",
    "IkSettings",
    "InvalidInputError",
    "LabelSettings",
    "MofeasError",
    "RobotGeometry",
    "RobotModel",
    "RrtConnectSettings",
    "Scene",
    "asset_dir",
    "io",
    "label",
    "load_panda",
    "__version__",
]
