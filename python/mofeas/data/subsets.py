# SPDX-License-Identifier: Apache-2.0
"""Training subsets from labelled shards (paper: MoFeas-5K-Bal and MoFeas-200K).

- ``balanced``: quality-filtered (``score >= min_score``) and class-balanced, half feasible, half infeasible.
- ``natural``: a uniform sample that keeps the natural positive rate.

Both draw with a seeded RNG and list their rows sorted by (shard, scene, grasp), so the same inputs and seed
give the same subset file. The file format is described in ``docs/shard-format.md`` ("Subset file").
"""

from __future__ import annotations

import dataclasses
import os
import pathlib

import h5py
import numpy as np

from mofeas.io import shards

SUBSET_FORMAT = "mofeas-subset"
KINDS = ("balanced", "natural")


@dataclasses.dataclass
class GraspPool:
    """Every labelled grasp of a set of shards, one row each."""

    shard_names: list[str]
    shard_index: np.ndarray  # int32 [N]
    scene_key: np.ndarray  # bytes S6 [N]
    grasp_index: np.ndarray  # int32 [N]
    feasible: np.ndarray  # uint8 [N]
    score: np.ndarray  # float32 [N]
    failure_stage: np.ndarray  # uint8 [N]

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
        )


def collect_pool(shard_paths, labels_dir=None) -> GraspPool:
    """Reads shards and their label files (``<stem>.labels.h5`` in ``labels_dir`` or next to the shard).

    Raises:
        ShardError: a shard without a label file, or any malformed file.
    """
    from mofeas.data.shard_files import labels_for

    names, parts = [], []
    for si, path in enumerate(sorted(map(pathlib.Path, shard_paths))):
        lab_path = labels_for(path, labels_dir)
        if lab_path is None:
            raise shards.ShardError(f"{path}: no label file {shards.labels_path_for(path, labels_dir)}")
        labels = shards.read_labels(lab_path, path)
        names.append(path.name)
        for key, scene in shards.iter_scenes(path):
            lab = labels[key]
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
        return GraspPool(
            names, *(np.zeros(0, d) for d in (np.int32, "S6", np.int32, np.uint8, np.float32, np.uint8))
        )
    cols = [np.concatenate([p[i] for p in parts]) for i in range(6)]
    return GraspPool(names, *cols)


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
    if kind == "natural":
        if size > len(pool) and not allow_smaller:
            raise ValueError(f"natural subset of {size} requested but only {len(pool)} labelled grasps exist")
        return pool.take(rng.choice(len(pool), min(size, len(pool)), replace=False))
    good = pool.score >= min_score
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
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with h5py.File(tmp, "w") as f:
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
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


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
