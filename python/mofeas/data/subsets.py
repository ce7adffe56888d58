# SPDX-License-Identifier: Apache-2.0
"""Training subsets from labelled shards (paper: MoFeas-5K-Bal and MoFeas-200K).

- ``balanced``: quality-filtered (``score >= min_score``) and class-balanced, half feasible, half infeasible.
- ``natural``: a uniform sample that keeps the natural positive rate.

Neither draws grasps labelled ``invalid_input`` (failure stage 5: not a learnable label). Both draw with a seeded RNG and list their rows sorted by (shard, scene, grasp), so the same inputs and seed
give the same subset file. The file format is described in ``docs/shard-format.md`` ("Subset file").
"""

from __future__ import annotations

import dataclasses
import os
import pathlib

import h5py
import numpy as np

from mofeas.io import labels, shards

SUBSET_FORMAT = "mofeas-subset"
KINDS = ("balanced", "natural")
#: ``failure_stage`` of grasps the labeller could not judge (bad grasp rows): never drawn, never trained on.
INVALID_INPUT = labels.FAILURE_STAGES.index("invalid_input")


@dataclasses.dataclass
class GraspPool:
    """Every labelled grasp of a set of shards, one row each."""

    shard_names: list[str]  # as stored in a subset file
    shard_index: np.ndarray  # int32 [N]
    scene_key: np.ndarray  # bytes S6 [N]
    grasp_index: np.ndarray  # int32 [N]
    feasible: np.ndarray  # uint8 [N]
    score: np.ndarray  # float32 [N]
    failure_stage: np.ndarray  # uint8 [N]
    #: where ``shard_names`` are on disk (not stored; see :func:`collect_pool` and :func:`locate_shards`)
    shard_paths: list[pathlib.Path] | None = None

    def __len__(self) -> int:
        return len(self.feasible)

    def take(self, rows: np.ndarray) -> GraspPool:
        rows = np.sort(rows)
        return GraspPool(
            self.shard_names,
            self.shard_index[rows],
            self.scene_key[rows],
            self.grasp_index[rows],
            self.feasible[rows],
            self.score[rows],
            self.failure_stage[rows],
            self.shard_paths,
        )


def collect_pool(shard_paths, labels_dir=None) -> GraspPool:
    """Reads shards (sorted by path) and their label files (in ``labels_dir`` or next to the shard).

    Raises:
        FileNotFoundError: a missing shard, or a shard without a label file.
        ShardError: any malformed file.
        ValueError: two shards with the same file name (a subset names its shards by file name).
    """
    paths = sorted(map(pathlib.Path, shard_paths))
    names, parts = [p.name for p in paths], []
    if len(set(names)) != len(names):
        twice = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"shards with the same file name in different folders: {twice[:3]}; use one folder")
    for si, path in enumerate(paths):
        scene_labels = _read_labels(path, labels_dir)
        for key, scene in shards.iter_scenes(path):
            lab = scene_labels[key]
            g = len(scene.grasps)
            parts.append(
                (
                    np.full(g, si, np.int32),
                    np.full(g, key.encode(), "S6"),
                    np.arange(g, dtype=np.int32),
                    lab.feasible,
                    scene.grasps[:, 0].astype(np.float32),
                    lab.failure_stage,
                )
            )
    if not parts:
        empty = (np.zeros(0, d) for d in (np.int32, "S6", np.int32, np.uint8, np.float32, np.uint8))
        return GraspPool(names, *empty, shard_paths=paths)
    cols = [np.concatenate([p[i] for p in parts]) for i in range(6)]
    return GraspPool(names, *cols, shard_paths=paths)


def _read_labels(shard: pathlib.Path, labels_dir) -> dict[str, labels.SceneLabels]:
    if not shard.is_file():
        raise FileNotFoundError(f"shard {shard} does not exist")
    lab_path = labels.find_label_file(shard, labels_dir)
    if lab_path is None:
        raise FileNotFoundError(f"{shard}: no label file {labels.label_file_path(shard, labels_dir)}")
    return labels.read_labels(lab_path, shard, timings=False).scenes


def locate_shards(pool: GraspPool, places) -> GraspPool:
    """Sets ``pool.shard_paths``: each of ``pool.shard_names`` found in one of ``places``.

    ``places`` are folders (a name is a path relative to one) or shard files (matched by file name).

    Raises:
        FileNotFoundError: a shard found nowhere. ValueError: a shard found in more than one place.
    """
    places = [pathlib.Path(p) for p in places]
    found = []
    for name in pool.shard_names:
        hits = {p / name for p in places if p.is_dir() and (p / name).is_file()}
        hits |= {p for p in places if p.is_file() and p.name == pathlib.Path(name).name}
        hits = {h.resolve() for h in hits}
        if not hits:
            raise FileNotFoundError(f"shard {name} not found in {', '.join(map(str, places))}")
        if len(hits) > 1:
            raise ValueError(f"shard {name} found in more than one place: {sorted(map(str, hits))}")
        found.append(hits.pop())
    return dataclasses.replace(pool, shard_paths=found)


def check_labels(pool: GraspPool, labels_dir=None) -> None:
    """Checks a pool read from a subset file against the label files of its (located) shards.

    Raises:
        ValueError: a row whose scene or grasp does not exist, or whose label differs from the label file
            (the shard was relabelled since the subset was drawn).
    """
    for si, path in enumerate(pool.shard_paths):
        scene_labels = _read_labels(path, labels_dir)
        rows = np.flatnonzero(pool.shard_index == si)
        for key in np.unique(pool.scene_key[rows]):
            scene = scene_labels.get(key.decode())
            at = rows[pool.scene_key[rows] == key]
            if scene is None or (pool.grasp_index[at] >= len(scene)).any():
                raise ValueError(f"subset rows name grasps of {path} scene {key.decode()} that do not exist")
            if (scene.feasible[pool.grasp_index[at]] != pool.feasible[at]).any():
                raise ValueError(
                    f"{path} scene {key.decode()}: labels differ from the subset's (relabelled?)"
                )


def make_subset(
    pool: GraspPool, kind: str, size: int, seed: int, min_score: float = 0.8, allow_smaller: bool = False
) -> GraspPool:
    """Draws a ``balanced`` or ``natural`` subset of ``size`` rows.

    Raises:
        ValueError: unknown kind, or too few grasps (unless ``allow_smaller``, which then takes what there is).
    """
    if kind not in KINDS:
        raise ValueError(f"unknown subset kind {kind!r}; expected one of {', '.join(KINDS)}")
    if size <= 0:
        raise ValueError(f"subset size must be > 0, got {size}")
    rng = np.random.default_rng(np.random.SeedSequence([seed, KINDS.index(kind)]))
    valid = pool.failure_stage != INVALID_INPUT
    if kind == "natural":
        rows = np.flatnonzero(valid)
        if size > len(rows) and not allow_smaller:
            raise ValueError(f"natural subset of {size} requested but only {len(rows)} labelled grasps exist")
        return pool.take(rng.choice(rows, min(size, len(rows)), replace=False))
    good = (pool.score >= min_score) & valid
    pos = np.flatnonzero(good & (pool.feasible == 1))
    neg = np.flatnonzero(good & (pool.feasible == 0))
    half = size // 2
    if (len(pos) < size - half or len(neg) < half) and not allow_smaller:
        raise ValueError(
            f"balanced subset of {size} needs {size - half} feasible and {half} infeasible grasps with "
            f"score >= {min_score}; found {len(pos)} and {len(neg)}"
        )
    n_pos = min(size - half, len(pos), len(neg) if allow_smaller else len(pos))
    n_neg = min(half, len(neg), n_pos if allow_smaller else len(neg))
    return pool.take(
        np.concatenate([rng.choice(pos, n_pos, replace=False), rng.choice(neg, n_neg, replace=False)])
    )


def write_subset(
    path: os.PathLike | str, subset: GraspPool, kind: str, seed: int, min_score: float
) -> pathlib.Path:
    """Writes a subset file (``kind``: balanced, natural, or ``all`` for a training run's record)."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with shards.atomic_output(path) as tmp, h5py.File(tmp, "w", track_times=False) as f:
        f.attrs["format"] = SUBSET_FORMAT
        f.attrs["schema_version"] = np.int64(1)
        f.attrs["kind"] = kind
        f.attrs["seed"] = np.int64(seed)
        f.attrs["min_score"] = float(min_score)
        f.attrs["size"] = np.int64(len(subset))
        f.attrs["positive_rate"] = float(subset.feasible.mean()) if len(subset) else 0.0
        f.create_dataset(
            "shards", data=np.array(subset.shard_names, dtype=h5py.string_dtype()), track_times=False
        )
        for name in ("shard_index", "scene_key", "grasp_index", "feasible", "score", "failure_stage"):
            f.create_dataset(name, data=getattr(subset, name), track_times=False)
    return path


def write_record(
    path: os.PathLike | str, pool: GraspPool, kind: str, seed: int, min_score: float
) -> pathlib.Path:
    """Writes a training run's record of its rows: a subset file naming the (located) shards by absolute
    path, so the run can be traced to its grasps wherever it was started."""
    record = dataclasses.replace(pool, shard_names=[str(p.resolve()) for p in pool.shard_paths])
    return write_subset(path, record, kind, seed, min_score)


def training_rows(
    shard_paths,
    labels_dir=None,
    subset_file: os.PathLike | str | None = None,
    balanced: int = 0,
    natural: int = 0,
    seed: int = 0,
    min_score: float = 0.0,
) -> tuple[GraspPool, str, str]:
    """The rows ``mofeas train`` trains on: those of ``subset_file`` (its shards looked up in ``shard_paths``,
    default the subset file's folder, and checked against their labels), a class-balanced draw of
    ``balanced`` rows or a natural-rate draw of ``natural`` rows (what there is when the shards hold fewer),
    or every labelled grasp of ``shard_paths`` (files, or folders searched recursively).

    Returns:
        ``(pool, kind, name)``: the rows (with ``shard_paths`` set), their subset kind and a short name
        (the subset file's stem, ``all``, or the size such as ``5K-Bal``).

    Raises:
        FileNotFoundError: a shard or label file that does not exist. ValueError: a subset file whose rows
            do not fit the labels, or a bad draw (see :func:`make_subset`).
    """
    from mofeas.data.shard_files import find_shards

    if subset_file:
        attrs, pool = read_subset(subset_file)
        pool = locate_shards(pool, shard_paths or [pathlib.Path(subset_file).parent])
        check_labels(pool, labels_dir)
        return pool, str(attrs["kind"]), pathlib.Path(subset_file).stem
    pool = collect_pool(find_shards(shard_paths), labels_dir)
    size = balanced or natural
    if not size:
        return pool, "all", "all"
    kind = "balanced" if balanced else "natural"
    # allow_smaller: a small labelled set gives what it has (reported by the summary's sample counts)
    pool = make_subset(pool, kind, size, seed, min_score, allow_smaller=True)
    n = len(pool)
    name = f"{n // 1000}K" if n >= 1000 else f"{n}"
    return pool, kind, name + ("-Bal" if kind == "balanced" else "")


def read_subset(path: os.PathLike | str) -> tuple[dict, GraspPool]:
    """Reads a subset file: (attributes, rows)."""
    try:
        with h5py.File(path, "r") as f:
            shards.check_root(path, f, SUBSET_FORMAT)
            attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
            names = [n.decode() if isinstance(n, bytes) else str(n) for n in f["shards"][()]]
            cols = [
                f[n][()]
                for n in ("shard_index", "scene_key", "grasp_index", "feasible", "score", "failure_stage")
            ]
    except shards.ShardError:
        raise
    except (OSError, KeyError, ValueError) as e:
        raise shards.ShardError(f"{path}: not a readable subset file ({type(e).__name__}: {e})") from e
    pool = GraspPool(names, *cols)
    if any(len(c) != len(pool) for c in cols) or (len(pool) and pool.shard_index.max() >= len(names)):
        raise shards.ShardError(f"{path}: inconsistent column lengths or shard indices")
    return attrs, pool
