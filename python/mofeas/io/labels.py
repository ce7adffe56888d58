# SPDX-License-Identifier: Apache-2.0
"""Reader and writer for label files and their timings files (``docs/shard-format.md``, schema v1).

The real label files are written by ``mofeas-label`` (C++, ``cpp/src/io/shard_io.cpp``): one row per grasp
per scene, in shard order; wall-clock timings live apart in ``<stem>.timings.h5`` so label files compare
byte for byte. :func:`write_labels` mirrors the C++ writer (HDF5 1.10 format, Fletcher-32 chunks, no time
tracking, ``complete = 1`` written last), so ``mofeas-label`` accepts its files as finished work; it serves
tests, fixtures and tools. Every problem found on read raises :class:`~mofeas.io.shards.ShardError` naming
the file, the dataset or attribute and the value.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import pathlib

import h5py
import numpy as np

from mofeas.io.shards import (
    LIBVER,
    SCHEMA_VERSION,
    ShardError,
    _attr_int,
    _attr_str,
    _fail,
    _guard,
    _open,
    _scenes_group,
    _str_attr,
    atomic_output,
    check_root,
)

LABELS_FORMAT = "mofeas-labels"
TIMINGS_FORMAT = "mofeas-timings"
#: ``failure_stage`` codes: ``FAILURE_STAGES[code]`` is the stage's name.
FAILURE_STAGES = ("none", "ik", "pregrasp_ik", "path", "approach_collision", "invalid_input")
#: Labeller stages timed per grasp in ``stage_seconds`` (columns).
NUM_TIMED_STAGES = 4
_COLUMNS = {"feasible": np.uint8, "failure_stage": np.uint8, "iterations": np.int32, "seed": np.uint64}
#: Rows per chunk at most, as in the C++ writer.
_MAX_CHUNK_ROWS = 1 << 16


@dataclasses.dataclass
class SceneLabels:
    """Labels of one scene, one row per grasp. ``trajectory(i)`` gives grasp i's joint path if kept."""

    feasible: np.ndarray  # uint8 [G]
    failure_stage: np.ndarray  # uint8 [G]
    iterations: np.ndarray  # int32 [G]
    seed: np.ndarray  # uint64 [G]
    trajectory_offsets: np.ndarray | None = None  # int64 [G+1]
    trajectories: np.ndarray | None = None  # float32 [T, 7]
    stage_seconds: np.ndarray | None = None  # float64 [G, 4], from the timings file

    def __post_init__(self) -> None:
        for name, dtype in _COLUMNS.items():
            setattr(self, name, np.ascontiguousarray(getattr(self, name), dtype=dtype).reshape(-1))
        if (self.trajectory_offsets is None) != (self.trajectories is None):
            raise ValueError("trajectory_offsets and trajectories go together")
        if self.trajectory_offsets is not None:
            offsets = np.ascontiguousarray(self.trajectory_offsets, dtype=np.int64)
            self.trajectory_offsets = offsets.reshape(-1)
            self.trajectories = np.ascontiguousarray(self.trajectories, dtype=np.float32).reshape(-1, 7)
        if self.stage_seconds is not None:
            self.stage_seconds = np.ascontiguousarray(self.stage_seconds, dtype=np.float64)

    def __len__(self) -> int:
        return int(self.feasible.shape[0])

    def trajectory(self, index: int) -> np.ndarray:
        if self.trajectory_offsets is None or self.trajectories is None:
            raise ValueError("this label file holds no trajectories")
        lo, hi = self.trajectory_offsets[index], self.trajectory_offsets[index + 1]
        return self.trajectories[lo:hi]

    def problem(self) -> str | None:
        """What breaks the schema in these columns, or None."""
        g = len(self)
        for name in _COLUMNS:
            if getattr(self, name).shape != (g,):
                return f"{name}: length {getattr(self, name).shape[0]}, expected {g}"
        if (self.feasible > 1).any():
            return f"feasible: value {self.feasible.max()} is not 0/1"
        if (self.failure_stage >= len(FAILURE_STAGES)).any():
            return f"failure_stage: value {self.failure_stage.max()} is not a stage code (0-5)"
        if self.trajectory_offsets is not None:
            off = self.trajectory_offsets
            if off.shape != (g + 1,):
                return f"trajectory_offsets: {off.shape[0]} entries, expected {g + 1}"
            if off[0] != 0 or (np.diff(off) < 0).any() or off[-1] != len(self.trajectories):
                return f"trajectory_offsets: not increasing from 0 to the {len(self.trajectories)} rows"
        if self.stage_seconds is not None and self.stage_seconds.shape != (g, NUM_TIMED_STAGES):
            return f"stage_seconds: shape {self.stage_seconds.shape}, expected ({g}, {NUM_TIMED_STAGES})"
        return None


@dataclasses.dataclass
class LabelFile:
    """A whole label file: root attributes and per-scene labels (sorted by key)."""

    path: pathlib.Path
    shard: str
    shard_sha256: str
    seed: int
    max_iterations: int
    settings_json: str  # verbatim, as mofeas-label compares it
    scenes: dict[str, SceneLabels]

    @property
    def settings(self) -> dict:
        return json.loads(self.settings_json)

    @property
    def num_labels(self) -> int:
        return sum(len(s) for s in self.scenes.values())

    def concatenated(self, column: str) -> np.ndarray:
        """One column over all scenes, in scene-key order."""
        return np.concatenate([getattr(self.scenes[k], column) for k in sorted(self.scenes)] or [np.zeros(0)])


def label_file_path(shard: os.PathLike | str, labels_dir: os.PathLike | str | None = None) -> pathlib.Path:
    """``<labels_dir>/<shard stem>.labels.h5`` (``labels_dir`` defaults to the shard's folder)."""
    shard = pathlib.Path(shard)
    return (shard.parent if labels_dir is None else pathlib.Path(labels_dir)) / f"{shard.stem}.labels.h5"


def timings_file_path(label_file: os.PathLike | str) -> pathlib.Path:
    """``<stem>.timings.h5`` next to ``<stem>.labels.h5``."""
    label_file = pathlib.Path(label_file)
    return label_file.with_name(label_file.name.removesuffix(".labels.h5") + ".timings.h5")


def find_label_file(
    shard: os.PathLike | str, labels_dir: os.PathLike | str | None = None
) -> pathlib.Path | None:
    """The label file of ``shard`` if one exists: in ``labels_dir`` first, else next to the shard."""
    candidates = [label_file_path(shard, labels_dir)] if labels_dir is not None else []
    candidates.append(label_file_path(shard))
    return next((c for c in candidates if c.is_file()), None)


def _read_column(path, grp: h5py.Group, name: str, dtype, ndim: int) -> np.ndarray:
    where = f"{grp.name}/{name}"
    if name not in grp or not isinstance(grp[name], h5py.Dataset):
        raise _fail(path, where, "missing dataset")
    ds = grp[name]
    if ds.dtype != np.dtype(dtype) or len(ds.shape) != ndim:
        expected = f"expected {np.dtype(dtype)} of rank {ndim}"
        raise _fail(path, where, f"dtype {ds.dtype} shape {ds.shape}, {expected}")
    return ds[()]


def _read_scene(path, grp: h5py.Group) -> SceneLabels:
    if not isinstance(grp, h5py.Group):
        raise _fail(path, grp.name, "not a group")
    columns = {name: _read_column(path, grp, name, dtype, 1) for name, dtype in _COLUMNS.items()}
    labels = SceneLabels(**columns)
    if "trajectory_offsets" in grp:
        labels.trajectory_offsets = _read_column(path, grp, "trajectory_offsets", np.int64, 1)
        labels.trajectories = _read_column(path, grp, "trajectory", np.float32, 2)
        if labels.trajectories.shape[1] != 7:
            raise _fail(path, f"{grp.name}/trajectory", f"shape {labels.trajectories.shape}, expected [T, 7]")
    problem = labels.problem()
    if problem:
        raise _fail(path, f"{grp.name}/{problem.split(':')[0]}", problem.split(": ", 1)[1])
    return labels


def _read_timings(path: pathlib.Path, scenes: dict[str, SceneLabels]) -> None:
    with _guard(path), _open(path) as t:
        check_root(path, t, TIMINGS_FORMAT)
        root = _scenes_group(path, t)
        for key, labels in scenes.items():
            if key in root and "stage_seconds" in root[key]:
                labels.stage_seconds = _read_column(path, root[key], "stage_seconds", np.float64, 2)
                if labels.stage_seconds.shape != (len(labels), NUM_TIMED_STAGES):
                    raise _fail(
                        path,
                        f"/scenes/{key}/stage_seconds",
                        f"shape {labels.stage_seconds.shape}, expected ({len(labels)}, {NUM_TIMED_STAGES})",
                    )


def read_labels(
    path: os.PathLike | str, shard_path: os.PathLike | str | None = None, *, timings: bool = True
) -> LabelFile:
    """Reads and validates a label file and, if ``timings`` and it exists, its ``<stem>.timings.h5``.

    Args:
        path: the ``<stem>.labels.h5`` file.
        shard_path: if given, the scenes and grasp counts must match this shard's.
        timings: also read ``stage_seconds`` from the timings file next to it.

    Raises:
        ShardError: a missing or unreadable file, another format or schema version, a file not marked
            complete (an interrupted write), missing or mistyped columns, columns of different lengths,
            values out of range, or (with ``shard_path``) scenes or grasp counts that differ from the shard.
    """
    path = pathlib.Path(path)
    with _guard(path), _open(path) as f:
        check_root(path, f, LABELS_FORMAT)
        if "complete" not in f.attrs or _attr_int(path, f, "complete") != 1:
            raise _fail(path, "attribute 'complete'", "label file is incomplete (an interrupted write?)")
        root = _scenes_group(path, f)
        scenes = {key: _read_scene(path, root[key]) for key in sorted(root.keys())}
        settings_json = _attr_str(path, f, "settings")
        try:
            json.loads(settings_json)
        except json.JSONDecodeError as e:
            raise _fail(path, "attribute 'settings'", f"not JSON ({e})") from e
        result = LabelFile(
            path=path,
            shard=_attr_str(path, f, "shard"),
            shard_sha256=_attr_str(path, f, "shard_sha256"),
            seed=_attr_int(path, f, "seed"),
            max_iterations=_attr_int(path, f, "max_iterations"),
            settings_json=settings_json,
            scenes=scenes,
        )
    if timings and timings_file_path(path).is_file():
        _read_timings(timings_file_path(path), scenes)
    if shard_path is not None:
        _check_against_shard(result, shard_path)
    return result


def _check_against_shard(labels: LabelFile, shard_path: os.PathLike | str) -> None:
    with _guard(shard_path), _open(shard_path) as f:
        check_root(shard_path, f)
        root = _scenes_group(shard_path, f)
        if sorted(root.keys()) != list(labels.scenes):
            raise ShardError(
                f"{labels.path}: scenes {list(labels.scenes)[:5]}... do not match shard {shard_path}"
            )
        for key, lab in labels.scenes.items():
            g = root[key]["grasps"].shape[0]
            if len(lab) != g:
                raise ShardError(
                    f"{labels.path}: /scenes/{key}/feasible has {len(lab)} rows, "
                    f"shard {shard_path} has {g} grasps"
                )


def _dataset(group: h5py.Group, name: str, data: np.ndarray) -> None:
    """As the C++ writer: chunked (at most 64k rows) with Fletcher-32 when non-empty, no timestamps."""
    kwargs = {}
    if data.size:
        kwargs = {"chunks": (min(data.shape[0], _MAX_CHUNK_ROWS), *data.shape[1:]), "fletcher32": True}
    group.create_dataset(name, data=data, track_times=False, **kwargs)


def _write_header(f: h5py.File, file_format: str, shard: str, digest: str, seed: int, max_iterations: int,
                  settings_json: str) -> None:
    _str_attr(f, "format", file_format)
    f.attrs["schema_version"] = np.int64(SCHEMA_VERSION)
    _str_attr(f, "shard", shard)
    _str_attr(f, "shard_sha256", digest)
    f.attrs["seed"] = np.uint64(seed)
    f.attrs["max_iterations"] = np.int64(max_iterations)
    _str_attr(f, "settings", settings_json)


def write_labels(
    path: os.PathLike | str,
    shard_path: os.PathLike | str,
    scenes: dict[str, SceneLabels],
    *,
    seed: int = 0,
    max_iterations: int = 10000,
    settings: str | dict = "{}",
) -> pathlib.Path:
    """Writes a label file for ``shard_path`` (temporary name, then renamed), as ``mofeas-label`` does.

    ``settings`` is written verbatim if a string (``mofeas-label`` skips a shard whose label file carries
    exactly its own settings JSON, seed, max_iterations, shard name and SHA-256), else as sorted JSON. If
    every scene has ``stage_seconds``, ``<stem>.timings.h5`` is written next to it too.

    Raises:
        ValueError: columns that break the schema (nothing is written then).
    """
    path = pathlib.Path(path)
    for key, labels in scenes.items():
        problem = labels.problem()
        if problem:
            raise ValueError(f"{path}: scene {key}: {problem}")
    settings_json = settings if isinstance(settings, str) else json.dumps(settings, sort_keys=True)
    shard_path = pathlib.Path(shard_path)
    header = (shard_path.name, hashlib.sha256(shard_path.read_bytes()).hexdigest(), seed, max_iterations,
              settings_json)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_output(path) as tmp, h5py.File(tmp, "w", libver=LIBVER, track_times=False) as f:
        _write_header(f, LABELS_FORMAT, *header)
        root = f.create_group("scenes", track_times=False)
        for key in sorted(scenes):
            labels = scenes[key]
            grp = root.create_group(key, track_times=False)
            for name in _COLUMNS:
                _dataset(grp, name, getattr(labels, name))
            if labels.trajectory_offsets is not None:
                _dataset(grp, "trajectory_offsets", labels.trajectory_offsets)
                _dataset(grp, "trajectory", labels.trajectories)
        f.attrs["complete"] = np.int64(1)  # last: a file without it was cut short
    if scenes and all(s.stage_seconds is not None for s in scenes.values()):
        with atomic_output(timings_file_path(path)) as tmp, h5py.File(
            tmp, "w", libver=LIBVER, track_times=False
        ) as f:
            _write_header(f, TIMINGS_FORMAT, *header)
            root = f.create_group("scenes", track_times=False)
            for key in sorted(scenes):
                grp = root.create_group(key, track_times=False)
                _dataset(grp, "stage_seconds", scenes[key].stage_seconds)
            f.attrs["complete"] = np.int64(1)
    return path
