# SPDX-License-Identifier: Apache-2.0
"""Writer and validating reader for mofeas shard files (``docs/shard-format.md``, schema v2; v1 still reads).

A shard holds scenes (one per (scene, camera, frame) cloud) with their candidate grasps in the table frame
and, for synthetic scenes, optionally what made the scene (:class:`SceneTruth`, the ``truth`` group of v2).
Files are written to a temporary name and renamed when complete, with HDF5 time tracking off, so the same
content always gives the same bytes. Every problem found on read raises :class:`ShardError`, which names the
file, the dataset or attribute and the offending value.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import os
import pathlib
from collections.abc import Iterable, Iterator

import h5py
import numpy as np

from mofeas.errors import FileFormatError

SHARD_FORMAT = "mofeas-shard"
#: Shard schema version :func:`write_shard` writes (v2 added the optional per-scene ``truth`` group).
SCHEMA_VERSION = 2
#: Shard schema versions the reader accepts (a v1 shard is a v2 shard without ``truth`` groups).
SCHEMA_VERSIONS = (1, 2)


@functools.cache
def _schema() -> dict:
    """The schema's constants, from the C++ reader (cpp/include/mofeas/io/shard_schema.hpp), their one home.
    Read on first use, so that ``mofeas.io`` imports without the compiled extension."""
    from mofeas import _core

    return dict(_core.SHARD_SCHEMA)


#: Module constants read from :func:`_schema` on first access (PEP 562):
#: ``MAX_OBJECT_ID``: largest library object id (``mofeas.data.objects.NUM_OBJECTS - 1``; GraspNet has the same
#: 88 objects); ``FIXTURE_ID_BEGIN``: cloud object ids from here on are fixtures (id ``FIXTURE_ID_BEGIN + j`` is
#: fixture ``j`` of the scene's ``truth`` group, j >= 1; fixture 0, the table top, keeps id -1; the C++
#: labeller's kFixtureObjectIdBegin); ``MAX_FIXTURE_ID``: the largest fixture id a scene may use (999
#: fixtures); ``SEG_TABLE``, ``SEG_OBJECT``, ``SEG_FIXTURE``: the ``segmentation`` classes;
#: ``PANDA_MAX_OPENING_M``: the jaw opening limit of the Panda hand (m).
_SCHEMA_CONSTANTS = {
    "MAX_OBJECT_ID": ("max_object_id", int),
    "FIXTURE_ID_BEGIN": ("fixture_id_begin", int),
    "MAX_FIXTURE_ID": ("max_fixture_id", int),
    "SEG_TABLE": ("seg_table", int),
    "SEG_OBJECT": ("seg_object", int),
    "SEG_FIXTURE": ("seg_fixture", int),
    "PANDA_MAX_OPENING_M": ("max_opening_m", float),
}


#: The grasp layout and the grasp -> TCP rule moved to :mod:`mofeas.grasp` (robot facts: io holds none); the old
#: names still resolve here, on first use.
_MOVED_TO_GRASP = (
    "Grasps",
    "pack_grasps",
    "unpack_grasps",
    "approach_rotation",
    "grasp_to_tcp",
    "grasp_to_pregrasp",
    "tcp_to_grasp",
    "R_GRASP_TO_TCP",
    "TCP_TO_PAD_END_M",
    "PREGRASP_STANDOFF_M",
)


def __getattr__(name: str):
    if name in _SCHEMA_CONSTANTS:
        key, kind = _SCHEMA_CONSTANTS[name]
        return kind(_schema()[key])
    if name in _MOVED_TO_GRASP:
        from mofeas import grasp

        return getattr(grasp, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


GRASP_ARRAY_LEN = 17


class ShardError(FileFormatError):
    """A shard, label or subset file that does not follow the schema.

    A ``ValueError`` (via ``FileFormatError``).
    """


# --------------------------------------------------------------------------------------------------------
# scenes


def _as_array(value, dtype, tail: tuple[int, ...]) -> np.ndarray:
    """``value`` as a C-contiguous array of ``dtype``; an empty one gets the shape ``(0, *tail)``."""
    arr = np.ascontiguousarray(value, dtype=dtype)
    return arr.reshape((0, *tail)) if arr.size == 0 else arr


@dataclasses.dataclass
class SceneTruth:
    """What made a synthetic scene (the ``truth`` group of a scene, schema v2), all in the table frame.

    Object ``k`` is library mesh ``mesh_ids[k]`` (``mofeas.data.objects.object_mesh``, in its own frame)
    scaled per axis by ``scales[k]`` and then moved by ``poses[k]``: a library vertex ``v`` lands at
    ``poses[k] @ [scales[k] * v, 1]``. Tiled copies of one object share its ``object_ids`` entry. Fixture
    ``j`` is a solid box of edge lengths ``fixture_extents[j]`` centred at ``fixture_poses[j]`` (box axes
    along the pose's axes); the table top is fixture 0, kind ``table``. :mod:`mofeas.data.truth` builds
    the meshes.
    """

    object_ids: np.ndarray  # int32 [O], in scene order
    mesh_ids: np.ndarray  # int32 [O], library mesh of each object
    scales: np.ndarray  # float64 [O, 3], applied to the library mesh before the pose
    poses: np.ndarray  # float64 [O, 4, 4], object frame -> table frame
    fixture_kinds: list[str]  # [F]
    fixture_poses: np.ndarray  # float64 [F, 4, 4], box centre frame -> table frame
    fixture_extents: np.ndarray  # float64 [F, 3], box edge lengths (m)

    def __post_init__(self) -> None:
        self.object_ids = _as_array(self.object_ids, np.int32, ())
        self.mesh_ids = _as_array(self.mesh_ids, np.int32, ())
        self.scales = _as_array(self.scales, np.float64, (3,))
        self.poses = _as_array(self.poses, np.float64, (4, 4))
        self.fixture_kinds = [str(k) for k in self.fixture_kinds]
        self.fixture_poses = _as_array(self.fixture_poses, np.float64, (4, 4))
        self.fixture_extents = _as_array(self.fixture_extents, np.float64, (3,))

    def __len__(self) -> int:
        return int(self.object_ids.shape[0])


@dataclasses.dataclass
class ShardScene:
    """One cloud with its candidate grasps, all in the table frame."""

    scene_id: int
    camera: str
    frame: int
    points: np.ndarray  # float32 [P, 3]
    object_ids: np.ndarray  # int32 [P]
    segmentation: np.ndarray  # uint8 [P]
    robot_base_pose: np.ndarray  # float64 [4, 4], T_table_base
    table_plane: np.ndarray  # float64 [4]
    grasps: np.ndarray  # float32 [G, 17]
    grasp_object_ids: np.ndarray | None = None  # int32 [G]; defaults to column 16
    truth: SceneTruth | None = None  # what made the scene (synthetic shards, schema v2); None if not stored

    def __post_init__(self) -> None:
        self.points = np.ascontiguousarray(self.points, dtype=np.float32).reshape(-1, 3)
        self.object_ids = np.ascontiguousarray(self.object_ids, dtype=np.int32).reshape(-1)
        self.segmentation = np.ascontiguousarray(self.segmentation, dtype=np.uint8).reshape(-1)
        self.robot_base_pose = np.ascontiguousarray(self.robot_base_pose, dtype=np.float64)
        self.table_plane = np.ascontiguousarray(self.table_plane, dtype=np.float64).reshape(-1)
        self.grasps = np.ascontiguousarray(self.grasps, dtype=np.float32).reshape(-1, GRASP_ARRAY_LEN)
        if self.grasp_object_ids is None:
            self.grasp_object_ids = np.rint(self.grasps[:, 16]).astype(np.int32)
        self.grasp_object_ids = np.ascontiguousarray(self.grasp_object_ids, dtype=np.int32).reshape(-1)


@dataclasses.dataclass
class Shard:
    """A whole shard: root attributes plus scenes keyed by their zero-padded key."""

    split: str
    source: str
    generator: str
    scenes: dict[str, ShardScene]
    path: pathlib.Path | None = None
    schema_version: int | None = None  # as read from the file (1 or 2); None for a shard not read from disk


def scene_key(index: int) -> str:
    """The group name of the ``index``-th scene of a shard (zero-padded, sorts in scene order)."""
    if index < 0:
        raise ValueError(f"scene index must be >= 0, got {index}")
    return f"{index:06d}"


def segmentation_of(object_ids: np.ndarray) -> np.ndarray:
    """The ``segmentation`` a scene's ``object_ids`` imply: 0 table (-1), 1 object, 2 fixture."""
    ids = np.asarray(object_ids)
    c = _schema()
    seg = np.where(
        ids >= c["fixture_id_begin"], c["seg_fixture"], np.where(ids >= 0, c["seg_object"], c["seg_table"])
    )
    return seg.astype(np.uint8)


def _fail(path: os.PathLike | str, where: str, message: str) -> ShardError:
    return ShardError(f"{path}: {where}: {message}")


def validate_scene(scene: ShardScene, where: str = "scene") -> None:
    """Checks one scene against schema v2 (its ``truth`` too, if any); raises ``ValueError`` naming the field
    and value.

    The check is the C++ shard reader's own (``mofeas._core.validate_shard_scene``, cpp/src/io/shard_schema.cpp):
    one implementation, so a scene Python writes is one the labeller reads, and a file both readers refuse
    gets the same message from each.
    """
    from mofeas import _core

    _core.validate_shard_scene(scene, where)


def validate_truth(truth: SceneTruth, where: str = "truth", scene: ShardScene | None = None) -> None:
    """Checks a scene's ground truth: agreeing lengths, finite values, proper rigid poses, positive scales and
    extents, object and mesh ids in [0, 87], non-empty fixture kinds and, with ``scene``, that every object id
    of the cloud's points and grasps is one of the truth's objects (the C++ reader's check).

    Raises:
        ValueError: naming ``where/<dataset>`` and the offending value.
    """
    from mofeas import _core

    _core.validate_shard_truth(truth, where, scene)


#: HDF5 1.10 file format (superblock v3, object header v2): all file metadata carries checksums, so a
#: corrupted file fails cleanly instead of sending the HDF5 library into undefined behaviour. Readable by
#: HDF5 >= 1.10 (Debian 12 ships 1.10.8).
LIBVER = ("v110", "v110")


def _create(group: h5py.Group, name: str, data: np.ndarray, dtype=None) -> None:
    kwargs = {"track_times": False}
    if dtype is not None:
        kwargs["dtype"] = dtype
    if data.size:
        # chunked with a Fletcher-32 checksum per chunk; large ones also gzip-compressed
        kwargs.update(chunks=data.shape if data.size < 4096 else True, fletcher32=True)
        if data.size >= 4096:
            kwargs.update(compression="gzip", compression_opts=4, shuffle=True)
    group.create_dataset(name, data=data, **kwargs)


@contextlib.contextmanager
def atomic_output(path: pathlib.Path) -> Iterator[pathlib.Path]:
    """Yields a temporary name next to ``path``; renames it onto ``path`` if the block succeeds."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _str_attr(obj, name: str, value: str) -> None:
    """Fixed-length UTF-8 string attribute: stored inside the (checksummed) object header."""
    raw = value.encode("utf-8")
    obj.attrs.create(name, np.bytes_(raw), dtype=h5py.string_dtype("utf-8", max(1, len(raw))))


def write_shard(
    path: os.PathLike | str,
    scenes: Iterable[ShardScene],
    split: str,
    source: str = "synthetic",
    generator: str = "mofeas",
) -> pathlib.Path:
    """Writes scenes to ``path`` (temp file + rename). Scenes get keys 000000, 000001, ... in order.

    Raises:
        ValueError: a scene that breaks the schema (nothing is written then).
    """
    path = pathlib.Path(path)
    scenes = list(scenes)
    for i, scene in enumerate(scenes):
        validate_scene(scene, where=f"scene {i}")
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_output(path) as tmp, h5py.File(tmp, "w", libver=LIBVER, track_times=False) as f:
        _str_attr(f, "format", SHARD_FORMAT)
        f.attrs["schema_version"] = np.int64(SCHEMA_VERSION)
        _str_attr(f, "split", split)
        _str_attr(f, "source", source)
        _str_attr(f, "generator", generator)
        root = f.create_group("scenes", track_times=False)
        for i, s in enumerate(scenes):
            grp = root.create_group(scene_key(i), track_times=False)
            grp.attrs["scene_id"] = np.int64(s.scene_id)
            _str_attr(grp, "camera", s.camera)
            grp.attrs["frame"] = np.int64(s.frame)
            for name in _SCENE_DATASETS:
                _create(grp, name, getattr(s, name))
            if s.truth is not None:
                _write_truth(grp, s.truth)
    return path


def _write_truth(grp: h5py.Group, truth: SceneTruth) -> None:
    tg = grp.create_group("truth", track_times=False)
    for name in _TRUTH_DATASETS:
        if name == "fixture_kinds":
            # fixed-length UTF-8 strings (null-padded), like the string attributes
            raw = [k.encode("utf-8") for k in truth.fixture_kinds]
            width = max([1, *(len(r) for r in raw)])
            utf8 = h5py.string_dtype("utf-8", width)  # numpy S<width> tagged as UTF-8 for h5py
            _create(tg, name, np.array(raw, dtype=utf8), dtype=utf8)
        else:
            _create(tg, name, getattr(truth, name))


# --------------------------------------------------------------------------------------------------------
# reading

_SCENE_DATASETS = {
    "points": (np.float32, 2),
    "object_ids": (np.int32, 1),
    "segmentation": (np.uint8, 1),
    "robot_base_pose": (np.float64, 2),
    "table_plane": (np.float64, 1),
    "grasps": (np.float32, 2),
    "grasp_object_ids": (np.int32, 1),
}
#: Datasets of the optional ``/scenes/<key>/truth`` group (``fixture_kinds``: strings, dtype checked apart).
_TRUTH_DATASETS = {
    "object_ids": (np.int32, 1),
    "mesh_ids": (np.int32, 1),
    "scales": (np.float64, 2),
    "poses": (np.float64, 3),
    "fixture_kinds": (None, 1),
    "fixture_poses": (np.float64, 3),
    "fixture_extents": (np.float64, 2),
}


def _attr_str(path, obj, name: str) -> str:
    if name not in obj.attrs:
        raise _fail(path, f"{obj.name} attribute '{name}'", "missing")
    value = obj.attrs[name]
    if isinstance(value, bytes):
        try:
            value = value.decode("utf-8")
        except UnicodeDecodeError as e:
            raise _fail(path, f"{obj.name} attribute '{name}'", f"not UTF-8: {value!r}") from e
    if not isinstance(value, str):
        raise _fail(path, f"{obj.name} attribute '{name}'", f"expected a string, got {value!r}")
    return value


def _attr_int(path, obj, name: str) -> int:
    if name not in obj.attrs:
        raise _fail(path, f"{obj.name} attribute '{name}'", "missing")
    value = obj.attrs[name]
    arr = np.asarray(value)
    if arr.shape not in ((), (1,)) or arr.dtype.kind not in "iu":
        raise _fail(path, f"{obj.name} attribute '{name}'", f"expected an integer, got {value!r}")
    return int(arr.reshape(-1)[0])


def _read_dataset(path, grp: h5py.Group, name: str, spec: dict = _SCENE_DATASETS) -> np.ndarray:
    dtype, ndim = spec[name]
    where = f"{grp.name}/{name}"
    if name not in grp:
        raise _fail(path, where, "missing dataset")
    ds = grp[name]
    if not isinstance(ds, h5py.Dataset):
        raise _fail(path, where, "not a dataset")
    if dtype is None:  # strings: fixed-length (as written) or variable-length
        if h5py.check_string_dtype(ds.dtype) is None:
            raise _fail(path, where, f"dtype {ds.dtype}, expected strings")
    elif ds.dtype != np.dtype(dtype):
        raise _fail(path, where, f"dtype {ds.dtype}, expected {np.dtype(dtype)}")
    if len(ds.shape) != ndim:
        raise _fail(path, where, f"shape {ds.shape}, expected {ndim} dimensions")
    if ds.size > _schema()["max_dataset_elements"]:
        raise _fail(path, where, f"implausibly large ({ds.shape})")
    return ds[()]


def check_root(
    path, f: h5py.File, expected_format: str = SHARD_FORMAT, versions: tuple[int, ...] | None = None
) -> int:
    """Checks the root ``format`` and ``schema_version`` attributes; returns the schema version.

    ``versions`` defaults to :data:`SCHEMA_VERSIONS` (1 and 2) for shards and to ``(1,)`` for the other
    formats that share this check (subset files), whose schema did not change with the shard's.
    """
    fmt = _attr_str(path, f, "format")
    if fmt != expected_format:
        raise _fail(path, "attribute 'format'", f"{fmt!r}, expected {expected_format!r}")
    version = _attr_int(path, f, "schema_version")
    if versions is not None:
        supported = tuple(versions)
    else:
        supported = SCHEMA_VERSIONS if expected_format == SHARD_FORMAT else (1,)
    if version not in supported:
        raise _fail(
            path,
            "attribute 'schema_version'",
            f"{version}, this reader supports {' and '.join(str(v) for v in supported)}",
        )
    return version


def _open(path: os.PathLike | str) -> h5py.File:
    path = pathlib.Path(path)
    if path.is_dir():
        raise ShardError(f"{path}: is a directory, not a shard or label file")
    if not path.is_file():
        raise ShardError(f"{path}: no such file")
    try:
        return h5py.File(path, "r")
    except Exception as e:
        raise ShardError(f"{path}: not an HDF5 file (truncated or corrupt?)") from e


def _scenes_group(path, f: h5py.File) -> h5py.Group:
    if "scenes" not in f or not isinstance(f["scenes"], h5py.Group):
        raise _fail(path, "/scenes", "missing group")
    return f["scenes"]


def check_shard(path: os.PathLike | str, key: str | None = None) -> None:
    """The shard schema's one check (the C++ reader's, ``mofeas-label`` runs the same): raises
    :class:`ShardError` naming the file, the object and the value for anything the schema refuses
    (docs/shard-format.md). ``key``: only that scene (and the root). Every reader here calls it first."""
    if not pathlib.Path(path).is_file():
        _open(path)  # the same "no such file" / "is a directory" errors
    try:
        from mofeas import _core

        _core.check_shard(os.fspath(path), key)
    except FileFormatError as e:
        raise ShardError(str(e)) from None


def read_scene(path: os.PathLike | str, key: str | int) -> ShardScene:
    """Reads and validates one scene of a shard (by key string or index in sorted key order)."""
    if isinstance(key, (int, np.integer)):
        keys = shard_keys(path)
        if not 0 <= key < len(keys):
            raise ShardError(f"{path}: scene index {key} out of range [0, {len(keys)})")
        key = keys[key]
    check_shard(path, key)
    with _guard(path), _open(path) as f:
        return _read_scene_group(path, _scenes_group(path, f)[key])


def _read_scene_group(path, grp) -> ShardScene:
    if not isinstance(grp, h5py.Group):
        raise _fail(path, grp.name, "not a group")
    # check_shard has validated the file: this only extracts the data
    data = {name: _read_dataset(path, grp, name) for name in _SCENE_DATASETS}
    return ShardScene(
        scene_id=_attr_int(path, grp, "scene_id"),
        camera=_attr_str(path, grp, "camera"),
        frame=_attr_int(path, grp, "frame"),
        **data,
        truth=_read_truth(path, grp) if "truth" in grp else None,
    )


def _read_truth(path, grp: h5py.Group) -> SceneTruth:
    tg = grp["truth"]
    if not isinstance(tg, h5py.Group):
        raise _fail(path, f"{grp.name}/truth", "not a group")
    data = {name: _read_dataset(path, tg, name, _TRUTH_DATASETS) for name in _TRUTH_DATASETS}
    kinds = []
    for j, raw in enumerate(np.asarray(data["fixture_kinds"]).reshape(-1)):
        if isinstance(raw, (bytes, np.bytes_)):
            try:
                raw = bytes(raw).decode("utf-8")
            except UnicodeDecodeError as e:
                raise _fail(path, f"{tg.name}/fixture_kinds", f"row {j} is not UTF-8: {raw!r}") from e
        kinds.append(str(raw))
    data["fixture_kinds"] = kinds
    return SceneTruth(**data)


class _guard:
    """Turns any unexpected low-level error while reading into a ShardError naming the file."""

    def __init__(self, path):
        self.path = path

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc is None or isinstance(exc, ShardError):
            return False
        if isinstance(
            exc,
            (
                OSError,
                KeyError,
                ValueError,
                TypeError,
                RuntimeError,
                IndexError,
                AttributeError,
                UnicodeDecodeError,
                OverflowError,
                MemoryError,
            ),
        ):
            raise ShardError(f"{self.path}: corrupt or unreadable ({type(exc).__name__}: {exc})") from exc
        return False


def iter_scenes(path: os.PathLike | str) -> Iterator[tuple[str, ShardScene]]:
    """Yields ``(key, scene)`` in key order, validating each."""
    check_shard(path)
    with _guard(path), _open(path) as f:
        check_root(path, f)
        root = _scenes_group(path, f)
        for key in sorted(root.keys()):
            yield key, _read_scene_group(path, root[key])


def read_shard(path: os.PathLike | str) -> Shard:
    """Reads and validates a whole shard.

    Raises:
        ShardError: missing file, not HDF5, wrong format/schema, missing or mistyped datasets, bad shapes,
            NaN/inf values, inconsistent ids (:func:`check_shard`).
    """
    check_shard(path)
    with _guard(path), _open(path) as f:
        version = check_root(path, f)
        split = _attr_str(path, f, "split")
        source = _attr_str(path, f, "source")
        generator = _attr_str(path, f, "generator")
        root = _scenes_group(path, f)
        scenes = {key: _read_scene_group(path, root[key]) for key in sorted(root.keys())}
    return Shard(
        split=split,
        source=source,
        generator=generator,
        scenes=scenes,
        path=pathlib.Path(path),
        schema_version=version,
    )


def read_shard_header(path: os.PathLike | str) -> Shard:
    """The root attributes of a shard (``scenes`` left empty), checked like :func:`read_shard` does."""
    with _guard(path), _open(path) as f:
        version = check_root(path, f)
        attrs = {name: _attr_str(path, f, name) for name in ("split", "source", "generator")}
    return Shard(**attrs, scenes={}, path=pathlib.Path(path), schema_version=version)


def shard_keys(path: os.PathLike | str) -> list[str]:
    """The scene keys of a shard in order, checking only the root attributes."""
    with _guard(path), _open(path) as f:
        check_root(path, f)
        return sorted(_scenes_group(path, f).keys())
