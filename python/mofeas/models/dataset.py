# SPDX-License-Identifier: Apache-2.0
"""Labelled grasp samples from shards + label files (docs/shard-format.md, schema v1), read with h5py.

Shards store the table frame; every scene is mapped into the **robot base frame** here with
``inv(robot_base_pose)``, which is the frame the exported model expects. Target vs distractor segmentation
is derived per grasp from ``object_ids``.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import pathlib
from typing import Callable, Iterable, Sequence

import h5py
import numpy as np
import torch
from torch.utils.data import Dataset

from mofeas.models.preprocess import Preprocessor, collate, farthest_point_sample


@dataclasses.dataclass(frozen=True)
class Sample:
    """One labelled grasp: shard file, scene key, grasp row, label and the grasp's quality score."""

    shard: str
    scene: str
    grasp: int
    label: int
    score: float
    failure_stage: int = 0


def labels_path(shard: pathlib.Path, labels_dir: pathlib.Path | None) -> pathlib.Path:
    directory = shard.parent if labels_dir is None else labels_dir
    return directory / f"{shard.stem}.labels.h5"


def _check_attr(f: h5py.File, path: pathlib.Path, name: str, expected) -> None:
    value = f.attrs.get(name)
    if isinstance(value, bytes):
        value = value.decode()
    if value != expected:
        raise ValueError(f"{path}: attribute {name!r} is {value!r}, expected {expected!r}")


def shard_split(shard: str | pathlib.Path) -> str:
    with h5py.File(shard, "r") as f:
        value = f.attrs.get("split", "")
    return value.decode() if isinstance(value, bytes) else str(value)


def load_samples(
    shards: Iterable[str | pathlib.Path], labels_dir: str | pathlib.Path | None = None
) -> list[Sample]:
    """Every labelled grasp of ``shards`` (labels from ``<labels_dir or shard dir>/<stem>.labels.h5``)."""
    samples: list[Sample] = []
    ldir = None if labels_dir is None else pathlib.Path(labels_dir)
    for shard in shards:
        shard = pathlib.Path(shard)
        lpath = labels_path(shard, ldir)
        if not shard.exists():
            raise FileNotFoundError(f"shard {shard} does not exist")
        if not lpath.exists():
            raise FileNotFoundError(f"label file {lpath} for shard {shard} does not exist (label it first)")
        with h5py.File(shard, "r") as fs, h5py.File(lpath, "r") as fl:
            _check_attr(fs, shard, "format", "mofeas-shard")
            _check_attr(fs, shard, "schema_version", 1)
            _check_attr(fl, lpath, "format", "mofeas-labels")
            if int(fl.attrs.get("complete", 0)) != 1:
                raise ValueError(f"{lpath}: label file is not complete (attribute complete != 1)")
            for key in sorted(fs["scenes"].keys()):
                g = fs["scenes"][key]["grasps"]
                n = g.shape[0]
                if n == 0:
                    continue
                if key not in fl["scenes"]:
                    raise ValueError(f"{lpath}: scene {key!r} of {shard.name} has no labels")
                feasible = fl["scenes"][key]["feasible"][()]
                stage = fl["scenes"][key]["failure_stage"][()]
                if feasible.shape[0] != n:
                    raise ValueError(
                        f"{lpath}: scene {key!r} has {feasible.shape[0]} labels for {n} grasps "
                        f"in {shard.name}"
                    )
                scores = g[:, 0]
                for i in range(n):
                    if int(stage[i]) == 5:  # invalid_input: not a learnable label
                        continue
                    samples.append(
                        Sample(str(shard), key, i, int(feasible[i]), float(scores[i]), int(stage[i]))
                    )
    return samples


def read_index(path: str | pathlib.Path, labels_dir: str | pathlib.Path | None = None) -> list[Sample]:
    """Samples listed by a subset index CSV with columns ``shard,scene,grasp`` (shards relative to it)."""
    path = pathlib.Path(path)
    wanted: dict[tuple[str, str, int], int] = {}
    shards: list[str] = []
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        missing = {"shard", "scene", "grasp"} - set(reader.fieldnames or [])
        if missing:
            raise ValueError(
                f"{path}: subset index lacks columns {sorted(missing)} (needs shard,scene,grasp)"
            )
        for row_no, row in enumerate(reader):
            shard = pathlib.Path(row["shard"])
            if not shard.is_absolute():
                shard = path.parent / shard
            key = (
                str(shard),
                row["scene"].zfill(6) if row["scene"].isdigit() else row["scene"],
                int(row["grasp"]),
            )
            wanted[key] = row_no
            if str(shard) not in shards:
                shards.append(str(shard))
    found = {(s.shard, s.scene, s.grasp): s for s in load_samples(shards, labels_dir)}
    out: list[Sample | None] = [None] * len(wanted)
    for key, row_no in wanted.items():
        if key not in found:
            raise ValueError(f"{path}: row {row_no} {key} is not a labelled grasp")
        out[row_no] = found[key]
    return [s for s in out if s is not None]


def write_index(path: str | pathlib.Path, samples: Sequence[Sample]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["shard", "scene", "grasp", "label"])
        for s in samples:
            w.writerow([s.shard, s.scene, s.grasp, s.label])


def balanced_subset(samples: Sequence[Sample], size: int, seed: int, min_score: float = 0.0) -> list[Sample]:
    """A class-balanced subset (5K-Bal style): ``size // 2`` per class among grasps scoring >= min_score."""
    rng = np.random.default_rng(seed)
    pool = [s for s in samples if s.score >= min_score]
    pos = [s for s in pool if s.label == 1]
    neg = [s for s in pool if s.label == 0]
    half = size // 2
    if len(pos) < half or len(neg) < half:
        half = min(len(pos), len(neg))
    pick = [pos[i] for i in rng.permutation(len(pos))[:half]] + [
        neg[i] for i in rng.permutation(len(neg))[:half]
    ]
    return [pick[i] for i in rng.permutation(len(pick))]


def natural_subset(samples: Sequence[Sample], size: int, seed: int) -> list[Sample]:
    """A uniformly drawn subset keeping the natural positive rate."""
    rng = np.random.default_rng(seed)
    idx = rng.permutation(len(samples))[: min(size, len(samples))]
    return [samples[i] for i in sorted(idx)]


def split_by_scene(
    samples: Sequence[Sample], val_fraction: float, seed: int
) -> tuple[list[Sample], list[Sample]]:
    """Hold out whole scenes (not single grasps) for validation, so scene geometry does not leak."""
    scenes = sorted({(s.shard, s.scene) for s in samples})
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(scenes))
    n_val = max(1, int(round(val_fraction * len(scenes)))) if val_fraction > 0 and len(scenes) > 1 else 0
    val_scenes = {scenes[i] for i in order[:n_val]}
    train = [s for s in samples if (s.shard, s.scene) not in val_scenes]
    val = [s for s in samples if (s.shard, s.scene) in val_scenes]
    return train, val


def samples_hash(samples: Sequence[Sample]) -> str:
    """SHA-256 over the sample identities and labels (shard file name, scene, grasp, label)."""
    h = hashlib.sha256()
    for s in samples:
        h.update(f"{pathlib.Path(s.shard).name}/{s.scene}/{s.grasp}/{s.label}\n".encode())
    return h.hexdigest()


@dataclasses.dataclass
class Scene:
    points: torch.Tensor  # [P, 3] base frame
    object_ids: torch.Tensor  # [P] int64, -1 table
    grasps: torch.Tensor  # [G, 17] base frame


def table_to_base(
    points: np.ndarray, grasps: np.ndarray, t_table_base: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Map table-frame points ``[P, 3]`` and grasps ``[G, 17]`` into the robot base frame."""
    r = t_table_base[:3, :3]
    t = t_table_base[:3, 3]
    pts = (points.astype(np.float64) - t) @ r  # R^T (p - t)
    g = grasps.astype(np.float64).copy()
    if g.shape[0]:
        rot = g[:, 4:13].reshape(-1, 3, 3)
        g[:, 4:13] = np.einsum("ji,njk->nik", r, rot).reshape(-1, 9)
        g[:, 13:16] = (g[:, 13:16] - t) @ r
    return pts.astype(np.float32), g.astype(np.float32)


def load_scene(shard: str, key: str) -> Scene:
    with h5py.File(shard, "r") as f:
        g = f["scenes"][key]
        pts, grasps = table_to_base(g["points"][()], g["grasps"][()], g["robot_base_pose"][()])
        ids = g["object_ids"][()].astype(np.int64)
    return Scene(torch.from_numpy(pts), torch.from_numpy(ids), torch.from_numpy(grasps))


def grasp_segmentation(object_ids: torch.Tensor, object_id: int) -> torch.Tensor:
    """Per-point labels for one grasp: 0 table, 1 target (the grasp's object), 2 distractor."""
    seg = torch.full_like(object_ids, 2)
    seg[object_ids < 0] = 0
    seg[object_ids == object_id] = 1
    return seg


# A raw-input transform: (points, segmentation, grasps [1,17], generator) -> (points, segmentation, grasps).
Transform = Callable[[torch.Tensor, torch.Tensor, torch.Tensor, torch.Generator], tuple]


class GraspDataset(Dataset):
    """``(preprocessed inputs, label)`` per sample, through the same :class:`Preprocessor` as the export.

    Scenes are loaded lazily and cached; FPS indices are cached per scene (they do not depend on the target).
    ``transform`` perturbs raw inputs (yaw augmentation, jitter, dropout); set ``transform_changes_points``
    when it drops points, so FPS is recomputed.
    """

    def __init__(
        self,
        samples: Sequence[Sample],
        preprocessor: Preprocessor,
        transform: Transform | None = None,
        transform_changes_points: bool = False,
        seed: int = 0,
    ) -> None:
        self.samples = list(samples)
        self.preprocessor = preprocessor
        self.transform = transform
        self.transform_changes_points = transform_changes_points
        self.seed = seed
        self.epoch = 0
        self._scenes: dict[tuple[str, str], Scene] = {}
        self._fps: dict[tuple[str, str], torch.Tensor] = {}

    def __len__(self) -> int:
        return len(self.samples)

    def scene(self, shard: str, key: str) -> Scene:
        k = (shard, key)
        if k not in self._scenes:
            self._scenes[k] = load_scene(shard, key)
        return self._scenes[k]

    def raw(self, i: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        s = self.samples[i]
        sc = self.scene(s.shard, s.scene)
        grasp = sc.grasps[s.grasp : s.grasp + 1]
        seg = grasp_segmentation(sc.object_ids, int(grasp[0, 16]))
        return sc.points, seg, grasp

    def __getitem__(self, i: int):
        s = self.samples[i]
        points, seg, grasp = self.raw(i)
        fps = None
        if self.preprocessor.num_points > 0 and not (
            self.transform is not None and self.transform_changes_points
        ):
            k = (s.shard, s.scene)
            if k not in self._fps:
                self._fps[k] = farthest_point_sample(points, self.preprocessor.num_points)
            fps = self._fps[k]
        if self.transform is not None:
            gen = torch.Generator().manual_seed(hash((self.seed, self.epoch, i)) & 0x7FFFFFFF)
            points, seg, grasp = self.transform(points, seg, grasp, gen)
        with torch.no_grad():
            out = self.preprocessor(points, seg, grasp, fps)
        return out, torch.tensor([float(s.label)])


def collate_samples(items):
    inputs = collate([it[0] for it in items])
    labels = torch.cat([it[1] for it in items])
    return inputs, labels
