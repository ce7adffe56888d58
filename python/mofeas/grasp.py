# SPDX-License-Identifier: Apache-2.0
"""The grasp: the 17-float layout (graspnetAPI's: score, width, height, depth, R row-major, t, object id) and the
grasp -> TCP -> pre-grasp rule, whose one home is the C++ labeller's ``labelling::tcp_pose`` (bound as
``mofeas._core.grasp_tcp_poses`` and ``tcp_poses``). ``docs/shard-format.md`` describes both.

The robot facts of the rule come from the C++ core on first use: ``R_GRASP_TO_TCP`` (R_gt), ``TCP_TO_PAD_END_M``
(the Panda TCP to the end of its finger pads), ``PREGRASP_STANDOFF_M`` (the labeller's default standoff) and
``MAX_OPENING_M`` (the hand's opening limit).
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

#: Floats per grasp row.
GRASP_ARRAY_LEN = 17
#: Names of the 17 columns.
FIELDS = (
    "score", "width", "height", "depth",
    "R00", "R01", "R02", "R10", "R11", "R12", "R20", "R21", "R22",
    "tx", "ty", "tz", "object_id",
)  # fmt: skip


@functools.cache
def _constants() -> dict:
    from mofeas import _core

    return {
        "R_GRASP_TO_TCP": np.asarray(_core.grasp_to_tcp_rotation(), dtype=np.float64),
        "TCP_TO_PAD_END_M": float(_core.TCP_TO_PAD_END_M),
        "PREGRASP_STANDOFF_M": float(_core.LabelSettings().pregrasp_standoff_m),
        "MAX_OPENING_M": float(_core.SHARD_SCHEMA["max_opening_m"]),
    }


def __getattr__(name: str):
    constants = _constants()
    if name in constants:
        value = constants[name]
        return value.copy() if isinstance(value, np.ndarray) else value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@dataclasses.dataclass
class Grasps:
    """Decoded 17-float grasps (graspnetAPI layout): arrays with a leading grasp axis of length G."""

    score: np.ndarray  # [G]
    width: np.ndarray  # [G] jaw opening (m)
    height: np.ndarray  # [G] finger height (m)
    depth: np.ndarray  # [G] fingertip travel beyond t along the approach (m)
    rotation: np.ndarray  # [G, 3, 3] grasp frame -> table frame, columns: approach x, closing y, z
    translation: np.ndarray  # [G, 3] target point t
    object_id: np.ndarray  # [G] int

    def __len__(self) -> int:
        return int(self.score.shape[0])


def pack_grasps(
    rotation: np.ndarray,
    translation: np.ndarray,
    width: np.ndarray,
    depth: np.ndarray,
    score: np.ndarray,
    object_id: np.ndarray,
    height: np.ndarray | float = 0.02,
) -> np.ndarray:
    """Builds the ``[G, 17]`` float32 grasp array from its parts (all broadcast along G)."""
    rotation = np.asarray(rotation, dtype=np.float64).reshape(-1, 3, 3)
    g = rotation.shape[0]
    out = np.empty((g, GRASP_ARRAY_LEN), dtype=np.float64)
    out[:, 0] = np.broadcast_to(score, (g,))
    out[:, 1] = np.broadcast_to(width, (g,))
    out[:, 2] = np.broadcast_to(height, (g,))
    out[:, 3] = np.broadcast_to(depth, (g,))
    out[:, 4:13] = rotation.reshape(g, 9)
    out[:, 13:16] = np.asarray(translation, dtype=np.float64).reshape(g, 3)
    out[:, 16] = np.broadcast_to(object_id, (g,))
    return out.astype(np.float32)


def unpack_grasps(array: np.ndarray) -> Grasps:
    """Splits a ``[G, 17]`` grasp array into its named parts (float64, object ids int32)."""
    a = np.asarray(array, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != GRASP_ARRAY_LEN:
        raise ValueError(f"grasp array must have shape [G, 17], got {a.shape}")
    return Grasps(
        score=a[:, 0].copy(),
        width=a[:, 1].copy(),
        height=a[:, 2].copy(),
        depth=a[:, 3].copy(),
        rotation=a[:, 4:13].reshape(-1, 3, 3).copy(),
        translation=a[:, 13:16].copy(),
        object_id=np.rint(a[:, 16]).astype(np.int32),
    )


def approach_rotation(approach: np.ndarray, roll: float) -> np.ndarray:
    """Grasp rotation (columns x = approach, y = closing axis, z) for a unit approach direction, with the
    closing axis turned by ``roll`` (rad) about the approach from a fixed reference perpendicular to it."""
    x = np.asarray(approach, dtype=np.float64)
    x = x / np.linalg.norm(x)
    helper = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    y0 = np.cross(x, helper)
    y0 /= np.linalg.norm(y0)
    y = np.cos(roll) * y0 + np.sin(roll) * np.cross(x, y0)
    return np.stack([x, y, np.cross(x, y)], axis=1)


def grasp_to_tcp(array: np.ndarray, standoff_m: float = 0.0) -> np.ndarray:
    """Panda TCP poses ``[G, 4, 4]`` (the grasps' frame) of 17-float grasps, as the labeller computes them
    (``labelling::tcp_pose``: ``[R R_gt, t + (depth - 0.0095) x]`` with R re-orthonormalised, rows read as float32),
    moved back by ``standoff_m`` along the approach."""
    from mofeas import _core

    a = np.asarray(array, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != GRASP_ARRAY_LEN:
        raise ValueError(f"grasp array must have shape [G, 17], got {a.shape}")
    return _core.grasp_tcp_poses(a, float(standoff_m))


def grasp_to_pregrasp(array: np.ndarray, standoff_m: float | None = None) -> np.ndarray:
    """Pre-grasp TCP poses ``[G, 4, 4]``: the grasp TCP moved back by ``standoff_m`` (default: the labeller's
    ``pregrasp_standoff_m``) along the approach."""
    return grasp_to_tcp(array, _constants()["PREGRASP_STANDOFF_M"] if standoff_m is None else standoff_m)


def tcp_poses(
    rotation: np.ndarray, translation: np.ndarray, depth: np.ndarray, standoff_m: float = 0.0
) -> np.ndarray:
    """The same rule on grasp parts in float64 (rotation ``[G, 3, 3]``, translation ``[G, 3]``, depth ``[G]``):
    what a grasp proposer uses before its grasps are stored."""
    from mofeas import _core

    rotation = np.asarray(rotation, dtype=np.float64).reshape(-1, 3, 3)
    g = rotation.shape[0]
    translation = np.asarray(translation, dtype=np.float64).reshape(g, 3)
    depth = np.broadcast_to(np.asarray(depth, dtype=np.float64), (g,))
    return _core.tcp_poses(rotation, translation, np.ascontiguousarray(depth), float(standoff_m))


def grasp_tcp_pose(grasp_row, standoff_m: float = 0.0) -> np.ndarray:
    """The TCP pose ``[4, 4]`` of one 17-float grasp row, moved back by ``standoff_m`` along the approach."""
    return grasp_to_tcp(np.asarray(grasp_row, dtype=np.float64).reshape(1, GRASP_ARRAY_LEN), standoff_m)[0]


def tcp_to_grasp(
    tcp: np.ndarray,
    width: np.ndarray,
    depth: np.ndarray,
    score: np.ndarray,
    object_id: np.ndarray,
    height: np.ndarray | float = 0.02,
) -> np.ndarray:
    """Inverse of :func:`grasp_to_tcp`: 17-float grasps from TCP poses ``[G, 4, 4]``."""
    tcp = np.asarray(tcp, dtype=np.float64).reshape(-1, 4, 4)
    c = _constants()
    rotation = tcp[:, :3, :3] @ c["R_GRASP_TO_TCP"].T
    depth = np.broadcast_to(np.asarray(depth, dtype=np.float64), (tcp.shape[0],))
    translation = tcp[:, :3, 3] - (depth - c["TCP_TO_PAD_END_M"])[:, None] * rotation[:, :, 0]
    return pack_grasps(rotation, translation, width, depth, score, object_id, height)
