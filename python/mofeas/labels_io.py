# SPDX-License-Identifier: Apache-2.0
"""Reader for the labeller's label and timings files (docs/shard-format.md, schema v1).

Label files are written by ``mofeas-label`` (C++). They hold one row per grasp per scene, in shard
order; wall-clock timings live apart in ``<stem>.timings.h5`` so label files compare byte for byte.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib

import h5py
import numpy as np

#: ``failure_stage`` codes.
FAILURE_STAGES = {0: "none", 1: "ik", 2: "pregrasp_ik", 3: "path", 4: "approach_collision", 5: "invalid_input"}

_LABEL_COLUMNS = {"feasible": np.uint8, "failure_stage": np.uint8, "iterations": np.int32, "seed": np.uint64}


class LabelFileError(ValueError):
    """A label file that is missing, incomplete or does not follow the schema."""


@dataclasses.dataclass
class SceneLabels:
    """Labels of one scene. ``trajectory(i)`` gives grasp i's joint path if trajectories were kept."""

    key: str
    feasible: np.ndarray
    failure_stage: np.ndarray
    iterations: np.ndarray
    seed: np.ndarray
    trajectory_offsets: np.ndarray | None = None
    trajectories: np.ndarray | None = None
    stage_seconds: np.ndarray | None = None

    def trajectory(self, index: int) -> np.ndarray:
        if self.trajectory_offsets is None or self.trajectories is None:
            raise LabelFileError(f"scene {self.key}: this label file holds no trajectories")
        lo, hi = self.trajectory_offsets[index], self.trajectory_offsets[index + 1]
        return self.trajectories[lo:hi]


@dataclasses.dataclass
class LabelFile:
    """A whole label file: root attributes and per-scene labels (sorted by key)."""

    path: pathlib.Path
    shard: str
    shard_sha256: str
    seed: int
    max_iterations: int
    settings: dict
    scenes: dict[str, SceneLabels]

    @property
    def num_labels(self) -> int:
        return sum(len(s.feasible) for s in self.scenes.values())

    def concatenated(self, column: str) -> np.ndarray:
        """One column over all scenes, in scene-key order."""
        return np.concatenate([getattr(self.scenes[k], column) for k in sorted(self.scenes)] or [np.zeros(0)])


def _text(value) -> str:
    return value.decode("utf-8") if isinstance(value, (bytes, np.bytes_)) else str(value)


def _attr(f: h5py.File, name: str, path: pathlib.Path):
    if name not in f.attrs:
        raise LabelFileError(f"{path}: missing root attribute '{name}'")
    return f.attrs[name]


def read_labels(path: str | pathlib.Path, *, timings: bool = True) -> LabelFile:
    """Reads ``<stem>.labels.h5`` and, if present and ``timings``, its ``<stem>.timings.h5``.

    Raises:
        LabelFileError: naming the file and field, if the file is unreadable, incomplete (no
            ``complete = 1``), of another format or schema version, or has inconsistent columns.
    """
    path = pathlib.Path(path)
    try:
        f = h5py.File(path, "r")
    except (OSError, ValueError) as exc:
        raise LabelFileError(f"{path}: cannot open as HDF5: {exc}") from exc
    with f:
        if _text(_attr(f, "format", path)) != "mofeas-labels":
            raise LabelFileError(f"{path}: attribute 'format' is not 'mofeas-labels'")
        if int(_attr(f, "schema_version", path)) != 1:
            raise LabelFileError(f"{path}: unsupported schema_version {int(f.attrs['schema_version'])}")
        if int(f.attrs.get("complete", 0)) != 1:
            raise LabelFileError(f"{path}: not marked complete (an interrupted write?)")
        scenes: dict[str, SceneLabels] = {}
        group = f.get("scenes")
        if not isinstance(group, h5py.Group):
            raise LabelFileError(f"{path}: missing group 'scenes'")
        for key in sorted(group):
            g = group[key]
            columns = {}
            for name, dtype in _LABEL_COLUMNS.items():
                if name not in g:
                    raise LabelFileError(f"{path}: /scenes/{key}/{name}: missing dataset")
                columns[name] = np.asarray(g[name][()], dtype=dtype)
            n = len(columns["feasible"])
            for name, column in columns.items():
                if column.shape != (n,):
                    raise LabelFileError(f"{path}: /scenes/{key}/{name}: shape {column.shape}, expected ({n},)")
            labels = SceneLabels(key=key, **columns)
            if "trajectory_offsets" in g:
                labels.trajectory_offsets = np.asarray(g["trajectory_offsets"][()], dtype=np.int64)
                labels.trajectories = np.asarray(g["trajectory"][()], dtype=np.float32)
                if labels.trajectory_offsets.shape != (n + 1,):
                    raise LabelFileError(f"{path}: /scenes/{key}/trajectory_offsets: expected {n + 1} entries")
            scenes[key] = labels
        result = LabelFile(
            path=path,
            shard=_text(f.attrs["shard"]),
            shard_sha256=_text(_attr(f, "shard_sha256", path)),
            seed=int(_attr(f, "seed", path)),
            max_iterations=int(_attr(f, "max_iterations", path)),
            settings=json.loads(_text(_attr(f, "settings", path))),
            scenes=scenes,
        )
    timings_path = path.with_name(path.name.replace(".labels.h5", ".timings.h5"))
    if timings and timings_path.exists():
        with h5py.File(timings_path, "r") as t:
            for key, labels in scenes.items():
                if f"scenes/{key}/stage_seconds" in t:
                    labels.stage_seconds = np.asarray(t[f"scenes/{key}/stage_seconds"][()], dtype=np.float64)
    return result


def label_file_path(out_dir: str | pathlib.Path, shard: str | pathlib.Path) -> pathlib.Path:
    """``<out_dir>/<shard stem>.labels.h5``."""
    return pathlib.Path(out_dir) / f"{pathlib.Path(shard).stem}.labels.h5"
