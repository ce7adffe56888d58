# SPDX-License-Identifier: Apache-2.0
"""Reader and writer for label files and their timings files (``docs/shard-format.md``, schema v2; v1 reads).

The real label files are written by ``mofeas-label`` (C++, ``cpp/src/io/shard_io.cpp``): one row per grasp
per scene, in shard order; wall-clock timings live apart in ``<stem>.timings.h5`` so label files compare
byte for byte. :func:`write_labels` mirrors the C++ writer (HDF5 1.10 format, Fletcher-32 chunks, no time
tracking, ``complete = 1`` written last), so ``mofeas-label`` accepts its files as finished work; it serves
tests, fixtures and tools. Every problem found on read raises :class:`~mofeas.io.shards.ShardError` naming
the file, the dataset or attribute and the value.

Schema v2 adds, per grasp, the label's **deciding cause** (:class:`Cause`, the robot link, the obstacle's
object id, the approach step and the joint configuration of the deciding contact) and, at the root, the
robot's ``link_names`` that ``cause_link`` indexes. Version 1 files still read, with those columns None.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import json
import os
import pathlib

import h5py
import numpy as np

from mofeas.io.shards import (
    LIBVER,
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
#: Label-file schema version :func:`write_labels` writes by default (v2 added the deciding causes).
LABELS_SCHEMA_VERSION = 2
#: Label-file schema versions the reader accepts.
LABELS_SCHEMA_VERSIONS = (1, 2)
#: Timings files did not change: version 1, no ``link_names`` (as the C++ writer).
TIMINGS_SCHEMA_VERSION = 1
#: ``failure_stage`` codes: ``FAILURE_STAGES[code]`` is the stage's name. The one home is the C++
#: ``labelling::FailureStage`` (bound as ``mofeas._core.FailureStage``); the names are repeated here so that
#: ``mofeas.io`` imports without the extension, and tests/python/test_labels.py checks they agree.
FAILURE_STAGES = ("none", "ik", "pregrasp_ik", "path", "approach_collision", "invalid_input")
#: ``failure_stage`` of a grasp row the labeller refused (NaN, not a rotation, too wide).
INVALID_INPUT_STAGE = FAILURE_STAGES.index("invalid_input")
#: Labeller stages timed per grasp in ``stage_seconds`` (columns).
NUM_TIMED_STAGES = 4
#: Joints of a ``cause_q`` row.
CAUSE_Q_DOF = 7


class Cause(enum.IntEnum):
    """``cause_class`` codes of schema v2: what decided a label (the one home of these numbers)."""

    NONE = 0  #: feasible
    TARGET = 1  #: the robot meets the grasp's own target object
    DISTRACTOR = 2  #: another object of the cloud
    FIXTURE = 3  #: a fixture (shelf, box walls, ...)
    TABLE = 4  #: the table (half-space or table points)
    SELF = 5  #: self-collision
    KINEMATICS = 6  #: IK failed, or IK continuity along the approach was lost
    BUDGET = 7  #: path stage: no path within the iteration budget (or the time cap)
    INVALID_INPUT = 8  #: the grasp row was refused (``failure_stage`` 5)

    @property
    def label(self) -> str:
        """Lower-case name as used in reports and JSON (``"target"``, ``"invalid_input"``, ...)."""
        return self.name.lower()


#: ``CAUSE_CLASSES[code]`` is the cause class's name (``Cause(code).label``).
CAUSE_CLASSES = tuple(c.label for c in Cause)
_COLUMNS = {"feasible": np.uint8, "failure_stage": np.uint8, "iterations": np.int32, "seed": np.uint64}
#: The v2 cause columns: dtype and row shape after the grasp axis.
_CAUSE_COLUMNS = {
    "cause_class": (np.uint8, ()),
    "cause_link": (np.int16, ()),
    "cause_object": (np.int32, ()),
    "cause_step": (np.int16, ()),
    "cause_q": (np.float32, (CAUSE_Q_DOF,)),
}
#: Rows per chunk at most, as in the C++ writer.
_MAX_CHUNK_ROWS = 1 << 16


@dataclasses.dataclass
class SceneLabels:
    """Labels of one scene, one row per grasp. ``trajectory(i)`` gives grasp i's joint path if kept.

    The five ``cause_*`` columns (schema v2) come together or not at all (None: a v1 file)."""

    feasible: np.ndarray  # uint8 [G]
    failure_stage: np.ndarray  # uint8 [G]
    iterations: np.ndarray  # int32 [G]
    seed: np.ndarray  # uint64 [G]
    trajectory_offsets: np.ndarray | None = None  # int64 [G+1]
    trajectories: np.ndarray | None = None  # float32 [T, 7]
    stage_seconds: np.ndarray | None = None  # float64 [G, 4], from the timings file
    cause_class: np.ndarray | None = None  # uint8 [G], a Cause
    cause_link: np.ndarray | None = None  # int16 [G], index into the file's link_names, -1 none
    cause_object: np.ndarray | None = None  # int32 [G], object id of the obstacle (target/distractor), -1
    cause_step: np.ndarray | None = None  # int16 [G], approach step (0 = pre-grasp), -1 otherwise
    cause_q: np.ndarray | None = None  # float32 [G, 7], configuration of the deciding contact, NaN rows none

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
        given = [name for name in _CAUSE_COLUMNS if getattr(self, name) is not None]
        if given and len(given) != len(_CAUSE_COLUMNS):
            missing = [name for name in _CAUSE_COLUMNS if name not in given]
            raise ValueError(f"the cause columns go together: {', '.join(missing)} missing")
        for name, (dtype, tail) in _CAUSE_COLUMNS.items():
            value = getattr(self, name)
            if value is not None:
                value = np.ascontiguousarray(value, dtype=dtype)
                if not tail:
                    value = value.reshape(-1)
                elif value.size == 0:
                    value = value.reshape(0, *tail)
                setattr(self, name, value)  # a wrong row shape is left for problem() to name

    def __len__(self) -> int:
        return int(self.feasible.shape[0])

    @property
    def has_causes(self) -> bool:
        """Whether the schema v2 cause columns are present."""
        return self.cause_class is not None

    def trajectory(self, index: int) -> np.ndarray:
        if self.trajectory_offsets is None or self.trajectories is None:
            raise ValueError("this label file holds no trajectories")
        lo, hi = self.trajectory_offsets[index], self.trajectory_offsets[index + 1]
        return self.trajectories[lo:hi]

    def problem(self, num_links: int | None = None, approach_steps: int | None = None) -> str | None:
        """What breaks the schema in these columns, or None. ``num_links`` (the file's ``link_names``) and
        ``approach_steps`` (its settings) bound ``cause_link`` and ``cause_step`` when given."""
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
        if self.has_causes:
            return self._cause_problem(num_links, approach_steps)
        return None

    def _cause_problem(self, num_links: int | None, approach_steps: int | None) -> str | None:
        g = len(self)
        for name, (_, tail) in _CAUSE_COLUMNS.items():
            shape = getattr(self, name).shape
            if shape != (g, *tail):
                return f"{name}: shape {shape}, expected {(g, *tail)}"

        def first(mask) -> int:
            return int(np.argmax(mask))

        cls, link, obj, step = self.cause_class, self.cause_link, self.cause_object, self.cause_step
        bad = cls > max(Cause)
        if bad.any():
            i = first(bad)
            return f"cause_class: value {cls[i]} of row {i} is not a cause code (0-{int(max(Cause))})"
        bad = (self.feasible == 1) != (cls == Cause.NONE)
        if bad.any():
            i = first(bad)
            return f"cause_class: row {i} has cause {CAUSE_CLASSES[cls[i]]} but feasible {self.feasible[i]}"
        bad = (self.failure_stage == INVALID_INPUT_STAGE) != (cls == Cause.INVALID_INPUT)
        if bad.any():
            i = first(bad)
            return (
                f"cause_class: row {i} has cause {CAUSE_CLASSES[cls[i]]} but failure_stage "
                f"{FAILURE_STAGES[self.failure_stage[i]]}"
            )
        bad = (link < -1) | (link >= num_links if num_links is not None else False)
        if bad.any():
            i = first(bad)
            bound = f"[-1, {num_links})" if num_links is not None else ">= -1"
            return f"cause_link: value {link[i]} of row {i} outside {bound}"
        bad = obj < -1
        if bad.any():
            i = first(bad)
            return f"cause_object: value {obj[i]} of row {i} is below -1"
        bad = (step < -1) | (step >= approach_steps if approach_steps is not None else False)
        if bad.any():
            i = first(bad)
            bound = f"[-1, {approach_steps})" if approach_steps is not None else ">= -1"
            return f"cause_step: value {step[i]} of row {i} outside {bound}"
        bad = (step >= 0) & (self.failure_stage != FAILURE_STAGES.index("approach_collision"))
        if bad.any():
            i = first(bad)
            return f"cause_step: row {i} has step {step[i]} but failure_stage {FAILURE_STAGES[self.failure_stage[i]]}"
        bad = ~(np.isfinite(self.cause_q).all(axis=1) | np.isnan(self.cause_q).all(axis=1))
        if bad.any():
            i = first(bad)
            return f"cause_q: row {i} is neither finite nor all NaN ({self.cause_q[i].tolist()})"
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
    schema_version: int = LABELS_SCHEMA_VERSION
    link_names: list[str] | None = None  # v2: the robot links ``cause_link`` indexes; None in v1

    @property
    def settings(self) -> dict:
        return json.loads(self.settings_json)

    @property
    def has_causes(self) -> bool:
        """Whether this file names deciding causes (schema v2)."""
        return self.schema_version >= 2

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


def _check_root(path, f: h5py.File, expected_format: str) -> int:
    """Checks ``format`` and ``schema_version`` of a label or timings file; returns the version."""
    fmt = _attr_str(path, f, "format")
    if fmt != expected_format:
        raise _fail(path, "attribute 'format'", f"{fmt!r}, expected {expected_format!r}")
    version = _attr_int(path, f, "schema_version")
    versions = LABELS_SCHEMA_VERSIONS if expected_format == LABELS_FORMAT else (TIMINGS_SCHEMA_VERSION,)
    if version not in versions:
        supported = " and ".join(str(v) for v in versions)
        raise _fail(path, "attribute 'schema_version'", f"{version}, this reader supports {supported}")
    return version


def _read_scene(
    path, grp: h5py.Group, version: int, num_links: int | None, approach_steps: int | None
) -> SceneLabels:
    if not isinstance(grp, h5py.Group):
        raise _fail(path, grp.name, "not a group")
    columns = {name: _read_column(path, grp, name, dtype, 1) for name, dtype in _COLUMNS.items()}
    if version >= 2:
        for name, (dtype, tail) in _CAUSE_COLUMNS.items():
            columns[name] = _read_column(path, grp, name, dtype, 1 + len(tail))
    else:
        present = [name for name in _CAUSE_COLUMNS if name in grp]
        if present:
            raise _fail(path, f"{grp.name}/{present[0]}", "a cause column in a schema v1 file")
    labels = SceneLabels(**columns)
    if "trajectory_offsets" in grp:
        labels.trajectory_offsets = _read_column(path, grp, "trajectory_offsets", np.int64, 1)
        labels.trajectories = _read_column(path, grp, "trajectory", np.float32, 2)
        if labels.trajectories.shape[1] != 7:
            raise _fail(path, f"{grp.name}/trajectory", f"shape {labels.trajectories.shape}, expected [T, 7]")
    problem = labels.problem(num_links, approach_steps)
    if problem:
        raise _fail(path, f"{grp.name}/{problem.split(':')[0]}", problem.split(": ", 1)[1])
    return labels


def _read_link_names(path, f: h5py.File) -> list[str]:
    raw = _attr_str(path, f, "link_names")
    try:
        names = json.loads(raw)
    except json.JSONDecodeError as e:
        raise _fail(path, "attribute 'link_names'", f"not JSON ({e})") from e
    if not isinstance(names, list) or not names or not all(isinstance(n, str) and n for n in names):
        raise _fail(
            path, "attribute 'link_names'", f"expected a non-empty JSON list of link names, got {raw!r}"
        )
    if len(set(names)) != len(names):
        raise _fail(path, "attribute 'link_names'", f"repeated link names in {names}")
    return names


def _approach_steps(settings: dict) -> int | None:
    value = settings.get("approach_steps") if isinstance(settings, dict) else None
    return value if isinstance(value, int) and not isinstance(value, bool) and value > 0 else None


def _read_timings(path: pathlib.Path, scenes: dict[str, SceneLabels]) -> None:
    with _guard(path), _open(path) as t:
        _check_root(path, t, TIMINGS_FORMAT)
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
    """Reads and validates a label file (schema v1 or v2) and, if ``timings`` and it exists, its
    ``<stem>.timings.h5``. A v1 file reads with ``link_names`` and the ``cause_*`` columns None.

    Args:
        path: the ``<stem>.labels.h5`` file.
        shard_path: if given, the scenes and grasp counts must match this shard's.
        timings: also read ``stage_seconds`` from the timings file next to it.

    Raises:
        ShardError: a missing or unreadable file, another format or schema version, a file not marked
            complete (an interrupted write), missing or mistyped columns, columns of different lengths,
            values out of range (v2: a cause code above 8, a link index outside ``link_names``, an approach
            step outside the settings' ``approach_steps``, cause and verdict that disagree), or (with
            ``shard_path``) scenes or grasp counts that differ from the shard.
    """
    path = pathlib.Path(path)
    with _guard(path), _open(path) as f:
        version = _check_root(path, f, LABELS_FORMAT)
        if "complete" not in f.attrs or _attr_int(path, f, "complete") != 1:
            raise _fail(path, "attribute 'complete'", "label file is incomplete (an interrupted write?)")
        settings_json = _attr_str(path, f, "settings")
        try:
            settings = json.loads(settings_json)
        except json.JSONDecodeError as e:
            raise _fail(path, "attribute 'settings'", f"not JSON ({e})") from e
        link_names = _read_link_names(path, f) if version >= 2 else None
        num_links = None if link_names is None else len(link_names)
        steps = _approach_steps(settings)
        root = _scenes_group(path, f)
        scenes = {key: _read_scene(path, root[key], version, num_links, steps) for key in sorted(root.keys())}
        result = LabelFile(
            path=path,
            shard=_attr_str(path, f, "shard"),
            shard_sha256=_attr_str(path, f, "shard_sha256"),
            seed=_attr_int(path, f, "seed"),
            max_iterations=_attr_int(path, f, "max_iterations"),
            settings_json=settings_json,
            scenes=scenes,
            schema_version=version,
            link_names=link_names,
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


def _write_header(
    f: h5py.File,
    file_format: str,
    version: int,
    shard: str,
    digest: str,
    seed: int,
    max_iterations: int,
    settings_json: str,
    link_names: list[str] | None,
) -> None:
    _str_attr(f, "format", file_format)
    f.attrs["schema_version"] = np.int64(version)
    _str_attr(f, "shard", shard)
    _str_attr(f, "shard_sha256", digest)
    f.attrs["seed"] = np.uint64(seed)
    f.attrs["max_iterations"] = np.int64(max_iterations)
    _str_attr(f, "settings", settings_json)
    if link_names is not None:
        # as the C++ writer (nlohmann::json): no spaces
        _str_attr(f, "link_names", json.dumps(list(link_names), separators=(",", ":")))


def _default_link_names() -> list[str]:
    from mofeas.robot import load_panda

    return list(load_panda().link_names)


def write_labels(
    path: os.PathLike | str,
    shard_path: os.PathLike | str,
    scenes: dict[str, SceneLabels],
    *,
    seed: int = 0,
    max_iterations: int = 10000,
    settings: str | dict = "{}",
    schema_version: int | None = None,
    link_names: list[str] | None = None,
) -> pathlib.Path:
    """Writes a label file for ``shard_path`` (temporary name, then renamed), as ``mofeas-label`` does.

    ``settings`` is written verbatim if a string (``mofeas-label`` skips a shard whose label file carries
    exactly its own settings JSON, seed, max_iterations, shard name and SHA-256), else as sorted JSON. If
    every scene has ``stage_seconds``, ``<stem>.timings.h5`` is written next to it too.

    ``schema_version`` 2 needs the ``cause_*`` columns in every scene and writes ``link_names`` (default:
    the shipped Panda's links, ``load_panda().link_names``); 1 writes the old layout and refuses cause
    columns. None picks 2 when the scenes carry causes and 1 when none does.

    Raises:
        ValueError: columns that break the schema, an unknown schema version, cause columns in some scenes
            only or in a v1 file, missing cause columns in a v2 file (nothing is written then).
    """
    path = pathlib.Path(path)
    with_causes = [key for key, labels in scenes.items() if labels.has_causes]
    if schema_version is None:
        schema_version = LABELS_SCHEMA_VERSION if with_causes else 1
    if schema_version not in LABELS_SCHEMA_VERSIONS:
        raise ValueError(f"{path}: schema_version {schema_version} is not one of {LABELS_SCHEMA_VERSIONS}")
    if schema_version == 1 and with_causes:
        raise ValueError(f"{path}: scene {with_causes[0]} has cause columns, which schema v1 does not hold")
    if schema_version >= 2:
        lacking = [key for key in scenes if key not in with_causes]
        if lacking:
            raise ValueError(f"{path}: scene {lacking[0]} has no cause columns, which schema v2 requires")
        link_names = _default_link_names() if link_names is None else [str(n) for n in link_names]
        if not link_names or len(set(link_names)) != len(link_names):
            raise ValueError(f"{path}: link_names must be non-empty and distinct, got {link_names}")
    elif link_names is not None:
        raise ValueError(f"{path}: schema v1 has no link_names")
    settings_json = settings if isinstance(settings, str) else json.dumps(settings, sort_keys=True)
    try:
        steps = _approach_steps(json.loads(settings_json))
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: settings are not JSON ({e})") from e
    num_links = None if link_names is None else len(link_names)
    for key, labels in scenes.items():
        problem = labels.problem(num_links, steps)
        if problem:
            raise ValueError(f"{path}: scene {key}: {problem}")
    shard_path = pathlib.Path(shard_path)
    header = (
        shard_path.name,
        hashlib.sha256(shard_path.read_bytes()).hexdigest(),
        seed,
        max_iterations,
        settings_json,
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_output(path) as tmp, h5py.File(tmp, "w", libver=LIBVER, track_times=False) as f:
        _write_header(f, LABELS_FORMAT, schema_version, *header, link_names)
        root = f.create_group("scenes", track_times=False)
        for key in sorted(scenes):
            labels = scenes[key]
            grp = root.create_group(key, track_times=False)
            for name in _COLUMNS:
                _dataset(grp, name, getattr(labels, name))
            if labels.trajectory_offsets is not None:
                _dataset(grp, "trajectory_offsets", labels.trajectory_offsets)
                _dataset(grp, "trajectory", labels.trajectories)
            if schema_version >= 2:  # after the v1 columns, as the C++ writer orders them
                for name in _CAUSE_COLUMNS:
                    _dataset(grp, name, getattr(labels, name))
        f.attrs["complete"] = np.int64(1)  # last: a file without it was cut short
    if scenes and all(s.stage_seconds is not None for s in scenes.values()):
        with (
            atomic_output(timings_file_path(path)) as tmp,
            h5py.File(tmp, "w", libver=LIBVER, track_times=False) as f,
        ):
            _write_header(f, TIMINGS_FORMAT, TIMINGS_SCHEMA_VERSION, *header, None)
            root = f.create_group("scenes", track_times=False)
            for key in sorted(scenes):
                grp = root.create_group(key, track_times=False)
                _dataset(grp, "stage_seconds", scenes[key].stage_seconds)
            f.attrs["complete"] = np.int64(1)
    return path
