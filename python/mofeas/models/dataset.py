# SPDX-License-Identifier: Apache-2.0
"""Labelled grasp samples from shards + label files (docs/shard-format.md, schema v1), read with mofeas.io.

Shards store the table frame; every scene is mapped into the **robot base frame** here with
``inv(robot_base_pose)``, which is the frame the exported model expects. Target vs distractor segmentation
is derived per grasp from ``object_ids``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import pathlib
from collections.abc import Callable, Iterable, Sequence

import numpy as np
import torch
from torch.utils.data import Dataset

from mofeas import _core, io
from mofeas.data.subsets import INVALID_INPUT, GraspPool, collect_pool
from mofeas.models.preprocess.module import SCENE_KEYS, Preprocessor, collate


def _samplable(points: torch.Tensor) -> bool:
    return (
        points.dim() == 2 and points.shape[0] > 0 and points.shape[1] == 3 and bool(points.isfinite().all())
    )


def native_farthest_point_sample(points: torch.Tensor, k: int) -> torch.Tensor:
    """:func:`mofeas.models.preprocess.descriptors.farthest_point_sample` of ``points.float()`` in C++ (the
    same indices, ~14x faster; tests/python/test_fps.py), as the C++ cascade samples."""
    return torch.from_numpy(_core.farthest_point_sample(points.detach().cpu().float().numpy(), k)).to(
        points.device
    )


@dataclasses.dataclass(frozen=True)
class Sample:
    """One labelled grasp: shard file, scene key, grasp row, label and the grasp's quality score."""

    shard: str
    scene: str
    grasp: int
    label: int
    score: float
    failure_stage: int = 0


def samples_from_pool(pool: GraspPool) -> list[Sample]:
    """One sample per row of a pool whose ``shard_paths`` are set; ``invalid_input`` rows are dropped."""
    paths = [str(p) for p in pool.shard_paths]
    keep = pool.failure_stage != INVALID_INPUT
    columns = zip(
        pool.shard_index[keep].tolist(),
        pool.scene_key[keep].tolist(),
        pool.grasp_index[keep].tolist(),
        pool.feasible[keep].tolist(),
        pool.score[keep].tolist(),
        pool.failure_stage[keep].tolist(),
    )
    return [Sample(paths[si], key.decode(), g, y, score, stage) for si, key, g, y, score, stage in columns]


def load_samples(
    shards: Iterable[str | pathlib.Path], labels_dir: str | pathlib.Path | None = None
) -> list[Sample]:
    """Every labelled grasp of ``shards`` (sorted by path), read and validated by :mod:`mofeas.io`.

    Label files are ``<stem>.labels.h5`` in ``labels_dir`` or next to the shard
    (:func:`mofeas.io.find_label_file`).

    Raises:
        FileNotFoundError: a missing shard or label file.
        ValueError: a malformed shard or label file (:class:`mofeas.io.ShardError`), or labels that do
            not match their shard.
    """
    return samples_from_pool(collect_pool(shards, labels_dir))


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
class TrainScene:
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


def load_scene(shard: str, key: str) -> TrainScene:
    """One scene of a shard (read and validated by :func:`mofeas.io.read_scene`) in the robot base frame."""
    scene = io.read_scene(shard, key)
    pts, grasps = table_to_base(scene.points, scene.grasps, scene.robot_base_pose)
    ids = scene.object_ids.astype(np.int64)
    return TrainScene(torch.from_numpy(pts), torch.from_numpy(ids), torch.from_numpy(grasps))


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
        self._scenes: dict[tuple[str, str], TrainScene] = {}
        self._fps: dict[tuple[str, str], torch.Tensor | None] = {}

    def __len__(self) -> int:
        return len(self.samples)

    def scene(self, shard: str, key: str) -> TrainScene:
        k = (shard, key)
        if k not in self._scenes:
            self._scenes[k] = load_scene(shard, key)
        return self._scenes[k]

    def group_key(self, i: int) -> tuple[str, str, int]:
        """Samples with the same key share one scene encoding: (shard, scene, target object id)."""
        s = self.samples[i]
        return (s.shard, s.scene, int(self.scene(s.shard, s.scene).grasps[s.grasp, 16]))

    def __getitem__(self, i: int):
        return self._encode([i])

    def __getitems__(self, indices: list[int]):
        """A batch fetched group by group: the samples of one (scene, target) are preprocessed together.

        The scene half (FPS, canonicalisation, grids) then runs once per group, and the collated batch
        carries one scene row per group, so the model encodes each scene once (``scene_index``). Items come
        back with their positions in ``indices``; :func:`collate_samples` restores the requested order.
        """
        groups: dict[tuple[str, str, int], list[int]] = {}
        for pos, i in enumerate(indices):
            groups.setdefault(self.group_key(i), []).append(pos)
        items = []
        for positions in groups.values():
            out, labels = self._encode([indices[p] for p in positions])
            items.append((out, labels, torch.tensor(positions, dtype=torch.long)))
        return items

    def _encode(self, members: list[int]):
        s = self.samples[members[0]]
        sc = self.scene(s.shard, s.scene)
        rows = torch.tensor([self.samples[i].grasp for i in members], dtype=torch.long)
        grasp = sc.grasps.index_select(0, rows)
        points = sc.points
        seg = grasp_segmentation(sc.object_ids, int(grasp[0, 16]))
        # FPS indices: cached per scene, or of the transformed cloud when the transform moves points. A cloud
        # the preprocessor will reject gets none, so the preprocessor names the problem.
        fps = None
        k = self.preprocessor.num_points
        per_sample = self.transform is not None and self.transform_changes_points
        if k > 0 and not per_sample:
            key = (s.shard, s.scene)
            if key not in self._fps:
                self._fps[key] = native_farthest_point_sample(points, k) if _samplable(points) else None
            fps = self._fps[key]
        if self.transform is not None:
            gen = torch.Generator().manual_seed(hash((self.seed, self.epoch, members[0])) & 0x7FFFFFFF)
            points, seg, grasp = self.transform(points, seg, grasp, gen)
        if k > 0 and per_sample and _samplable(points):
            fps = native_farthest_point_sample(points, k)
        with torch.no_grad():
            out = self.preprocessor(points, seg, grasp, fps)
        labels = torch.tensor([float(self.samples[i].label) for i in members])
        return out, labels


def grouped_batches(dataset: GraspDataset, batch_size: int, generator: torch.Generator) -> list[list[int]]:
    """One epoch of shuffled batches in which the samples of a (scene, target) group sit together.

    Groups are visited in random order and their samples (shuffled) laid end to end, then cut into batches of
    ``batch_size``: each batch holds few groups, so the scene encoders run a few times per batch instead of
    once per sample. Randomness comes only from ``generator``, so an epoch is reproducible.
    """
    groups: dict[tuple[str, str, int], list[int]] = {}
    for i in range(len(dataset)):
        groups.setdefault(dataset.group_key(i), []).append(i)
    members = list(groups.values())
    order: list[int] = []
    for g in torch.randperm(len(members), generator=generator).tolist():
        m = members[g]
        order.extend(m[j] for j in torch.randperm(len(m), generator=generator).tolist())
    return [order[i : i + batch_size] for i in range(0, len(order), batch_size)]


def collate_samples(items):
    """Collate :class:`GraspDataset` items (single samples or groups) into ``(inputs, labels)``."""
    inputs = collate([it[0] for it in items])
    labels = torch.cat([it[1] for it in items])
    if len(items[0]) == 3:  # grouped fetch: put the grasp rows back in the requested order
        inv = torch.argsort(torch.cat([it[2] for it in items]))
        for key in list(inputs):
            if key not in SCENE_KEYS:
                inputs[key] = inputs[key].index_select(0, inv)
        labels = labels.index_select(0, inv)
    return inputs, labels
