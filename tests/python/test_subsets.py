# SPDX-License-Identifier: Apache-2.0
"""Training subsets from labelled shards: class balance, quality filter, natural rate, reproducibility."""

from __future__ import annotations

import numpy as np
import pytest
from mofeas import cli
from mofeas.data import subsets
from mofeas.io import labels as label_io
from mofeas.io import shards
from test_shards import make_scene


@pytest.fixture()
def labelled(tmp_path):
    rng = np.random.default_rng(3)
    paths = []
    for k in range(3):
        scenes = [make_scene(rng, 30, 40, scene_id=k) for _ in range(2)]
        p = shards.write_shard(tmp_path / f"scene_{k:04d}.h5", scenes, "train")
        labels = {}
        for i, s in enumerate(scenes):
            g = len(s.grasps)
            feas = (rng.random(g) < 0.25).astype(np.uint8)
            stage = np.where(feas == 1, 0, rng.integers(1, 5, g)).astype(np.uint8)
            labels[shards.scene_key(i)] = label_io.SceneLabels(
                feas, stage, np.zeros(g, np.int32), np.zeros(g, np.uint64)
            )
        label_io.write_labels(label_io.label_file_path(p), p, labels)
        paths.append(p)
    return tmp_path, paths


def test_balanced_and_natural(labelled):
    _, paths = labelled
    pool = subsets.collect_pool(paths)
    assert len(pool) == 3 * 2 * 40
    bal = subsets.make_subset(pool, "balanced", 40, seed=1, min_score=0.8)
    assert len(bal) == 40 and bal.feasible.sum() == 20 and (bal.score >= 0.8).all()
    again = subsets.make_subset(pool, "balanced", 40, seed=1, min_score=0.8)
    np.testing.assert_array_equal(bal.grasp_index, again.grasp_index)
    other = subsets.make_subset(pool, "balanced", 40, seed=2, min_score=0.8)
    assert not np.array_equal(
        np.c_[bal.shard_index, bal.grasp_index], np.c_[other.shard_index, other.grasp_index]
    )
    nat = subsets.make_subset(pool, "natural", 120, seed=0)
    assert len(nat) == 120 and len(set(zip(nat.shard_index, nat.scene_key, nat.grasp_index))) == 120
    assert abs(nat.feasible.mean() - pool.feasible.mean()) < 0.12
    with pytest.raises(ValueError, match="needs"):
        subsets.make_subset(pool, "balanced", 10_000, seed=0)
    assert len(subsets.make_subset(pool, "balanced", 10_000, seed=0, allow_smaller=True)) > 0
    with pytest.raises(ValueError, match="unknown subset kind"):
        subsets.make_subset(pool, "weird", 10, 0)


def test_subset_cli_round_trip(labelled, capsys):
    folder, paths = labelled
    out = folder / "sub" / "bal.h5"
    assert cli.main(["subset", str(folder), "--kind", "balanced", "--size", "30", "--out", str(out)]) == 0
    attrs, rows = subsets.read_subset(out)
    assert attrs["kind"] == "balanced" and len(rows) == 30 and rows.feasible.sum() == 15
    # every row points at a real grasp with the recorded score
    for si, key, gi, score in zip(
        rows.shard_index[:5], rows.scene_key[:5], rows.grasp_index[:5], rows.score[:5]
    ):
        scene = shards.read_scene(folder / rows.shard_names[si], key.decode())
        assert scene.grasps[gi, 0] == score
    assert cli.main(["stats", str(folder)]) == 0
    table = capsys.readouterr().out
    assert "train" in table and "fail:ik" in table
    png = folder / "labelled.png"  # labels present: feasible green / infeasible red
    assert cli.main(["show", str(paths[1]), "--scene", "000001", "--out", str(png)]) == 0
    assert png.stat().st_size > 10_000
    assert cli.main(["show", str(paths[1]), "--scene", "9", "--out", str(png)]) == 2
    (paths[0].parent / "scene_0000.labels.h5").unlink()
    assert cli.main(["subset", str(folder), "--out", str(out)]) == 3  # a missing input file (docs/cli.md)
    assert "no label file" in capsys.readouterr().err
