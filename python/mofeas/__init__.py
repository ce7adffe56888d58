# SPDX-License-Identifier: Apache-2.0
"""mofeas: motion-feasibility prediction for a Franka Panda.

The C++ core lives in the private extension ``mofeas._core``; this package re-exports its public API.
"""

import importlib as _importlib
import importlib.metadata as _metadata

from mofeas import io
from mofeas.errors import FileFormatError, InvalidInputError, MofeasError, OutputError

#: Names served from the modules that load the compiled extension, imported on first use (PEP 562), so that
#: ``import mofeas.io`` (and the error classes) work without it.
_LAZY = {
    "IkBatchResult": "mofeas._core",
    "IkResult": "mofeas._core",
    "IkSettings": "mofeas._core",
    "JointWall": "mofeas._core",
    "LabelSettings": "mofeas._core",
    "RobotModel": "mofeas._core",
    "RrtConnectSettings": "mofeas._core",
    "ScenePlanResult": "mofeas._core",
    "ScenePlanSettings": "mofeas._core",
    "farthest_point_sample": "mofeas._core",
    "plan": "mofeas._core",
    "CheckerSettings": "mofeas.collision",
    "CollisionChecker": "mofeas.collision",
    "GeometrySettings": "mofeas.collision",
    "RobotGeometry": "mofeas.collision",
    "Scene": "mofeas.collision",
    "SceneSettings": "mofeas.collision",
    "label": "mofeas.labelling",
    "HOME": "mofeas.robot",
    "asset_dir": "mofeas.robot",
    "load_panda": "mofeas.robot",
}
#: Submodules that ``import mofeas`` used to load eagerly; still reachable as attributes.
_SUBMODULES = ("_core", "collision", "labelling", "robot")


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(_importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    if name in _SUBMODULES:
        return _importlib.import_module(f"mofeas.{name}")
    raise AttributeError(f"module 'mofeas' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY) | set(_SUBMODULES))


#: The installed distribution's version (pyproject.toml; CMake reads the same file): one home.
__version__ = _metadata.version("mofeas")

__all__ = [
    "HOME",
    "CheckerSettings",
    "CollisionChecker",
    "FileFormatError",
    "GeometrySettings",
    "IkBatchResult",
    "IkResult",
    "IkSettings",
    "InvalidInputError",
    "JointWall",
    "LabelSettings",
    "MofeasError",
    "OutputError",
    "RobotGeometry",
    "RobotModel",
    "RrtConnectSettings",
    "Scene",
    "ScenePlanResult",
    "ScenePlanSettings",
    "SceneSettings",
    "asset_dir",
    "farthest_point_sample",
    "io",
    "label",
    "load_panda",
    "plan",
    "__version__",
]
