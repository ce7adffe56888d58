# SPDX-License-Identifier: Apache-2.0
"""Label files from Python: round trip with trajectories and timings, the HDF5 settings the C++ writer
uses, byte-identical rewrites, and rejection of broken or mismatched files. (That ``mofeas-label``
accepts a Python-written label file as finished work is checked in test_labelling.py.)"""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from mofeas import io
from test_shards import make_scene


@pytest.fixture()
def shard(tmp_path):
    rng = np.random.default_rng(5)
    scenes = [make_scene(rng, 40, 6, scene_id=1), make_scene(rng, 10, 0, scene_id=2)]
    return io.write_shard(tmp_path / "s.h5", scenes, "train"), scenes


def _labels(scenes, with_extras: bool):
    rng = np.random.default_rng(1)
    out = {}
    for i, s in enumerate(scenes):
        g = len(s.grasps)
        feasible = (np.arange(g) % 2).astype(np.uint8)
        extras = {}
        if with_extras:
            lengths = np.where(feasible == 1, 3, 0)
            extras = dict(
                trajectory_offsets=np.r_[0, np.cumsum(lengths)],
                trajectories=rng.normal(size=(int(lengths.sum()), 7)),
                stage_seconds=rng.random((g, 4)),
            )
        out[io.scene_key(i)] = io.SceneLabels(
            feasible, np.where(feasible == 1, 0, 3), np.arange(g) * 10, np.arange(g) + 2**40, **extras
        )
    return out


def test_round_trip_with_trajectories_and_timings(shard, tmp_path):
    path, scenes = shard
    labels = _labels(scenes, with_extras=True)
    lp = io.write_labels(io.label_file_path(path), path, labels, seed=7, max_iterations=2000,
                         settings={"planner": {"max_iterations": 2000}})
    assert io.find_label_file(path) == lp and io.timings_file_path(lp).is_file()
    back = io.read_labels(lp, path)
    assert (back.shard, back.seed, back.max_iterations) == ("s.h5", 7, 2000)
    assert back.settings == {"planner": {"max_iterations": 2000}} and back.num_labels == 6
    import hashlib

    assert back.shard_sha256 == hashlib.sha256(path.read_bytes()).hexdigest()
    for key, lab in labels.items():
        got = back.scenes[key]
        for name in ("feasible", "failure_stage", "iterations", "seed", "trajectory_offsets"):
            np.testing.assert_array_equal(getattr(got, name), getattr(lab, name))
            assert getattr(got, name).dtype == getattr(lab, name).dtype
        np.testing.assert_array_equal(got.stage_seconds, lab.stage_seconds)
    np.testing.assert_array_equal(back.scenes["000000"].trajectory(1), labels["000000"].trajectories[0:3])
    assert len(back.scenes["000000"].trajectory(0)) == 0
    assert io.read_labels(lp, timings=False).scenes["000000"].stage_seconds is None


def test_hdf5_settings_match_the_cpp_writer_and_rewrites_are_identical(shard, tmp_path):
    path, scenes = shard
    labels = _labels(scenes, with_extras=True)
    a = io.write_labels(tmp_path / "a" / "s.labels.h5", path, labels, settings='{"x": 1}')
    b = io.write_labels(tmp_path / "b" / "s.labels.h5", path, labels, settings='{"x": 1}')
    assert a.read_bytes() == b.read_bytes()
    assert a.read_bytes()[:9] == b"\x89HDF\r\n\x1a\n\x03"  # superblock v3: the 1.10 format, checksummed
    with h5py.File(a, "r") as f:
        for obj in (f, f["scenes"], f["scenes/000000"], f["scenes/000000/feasible"]):
            assert h5py.h5o.get_info(obj.id).ctime == 0, obj.name  # no time tracking
        assert f.attrs["settings"] == b'{"x": 1}'  # verbatim
        assert f.attrs["seed"].dtype == np.uint64
        for name in ("feasible", "trajectory"):
            ds = f[f"scenes/000000/{name}"]
            assert ds.fletcher32 and ds.chunks is not None and ds.compression is None
        assert f["scenes/000001/feasible"].chunks is None  # empty: contiguous


def test_broken_and_mismatched_label_files_are_rejected(shard, tmp_path):
    path, scenes = shard
    labels = _labels(scenes, with_extras=False)
    lp = io.write_labels(io.label_file_path(path), path, labels)
    io.read_labels(lp, path)
    with pytest.raises(ValueError, match="seed: length 2, expected 3"):
        bad = io.SceneLabels(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(2))
        io.write_labels(lp, path, {"000000": bad})
    with pytest.raises(ValueError, match="failure_stage: value 6"):
        io.write_labels(lp, path, {"000000": io.SceneLabels([1], [6], [0], [0])})
    io.read_labels(lp, path)  # a refused write leaves the old file
    short = dict(labels, **{"000000": io.SceneLabels(np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2))})
    io.write_labels(lp, path, short)
    with pytest.raises(io.ShardError, match="rows"):
        io.read_labels(lp, path)
    io.write_labels(lp, path, labels)
    for edit, message in [
        (lambda f: f.attrs.__delitem__("complete"), "incomplete"),
        (lambda f: f.attrs.__setitem__("format", "mofeas-shard"), "format"),
        (lambda f: f.attrs.__setitem__("schema_version", 2), "schema_version"),
        (lambda f: f.attrs.__setitem__("settings", "{not json"), "settings.*not JSON"),
        (lambda f: f["scenes/000000"].__delitem__("seed"), "000000/seed: missing"),
        (lambda f: f["scenes/000000/feasible"].__setitem__(0, 3), "feasible.*not 0/1"),
    ]:
        broken = tmp_path / "broken.labels.h5"
        broken.write_bytes(lp.read_bytes())
        with h5py.File(broken, "r+") as f:
            edit(f)
        with pytest.raises(io.ShardError, match=message):
            io.read_labels(broken)
    (tmp_path / "text.labels.h5").write_text("not hdf5")
    with pytest.raises(io.ShardError, match="not a readable HDF5"):
        io.read_labels(tmp_path / "text.labels.h5")
    with pytest.raises(io.ShardError, match="no such file"):
        io.read_labels(tmp_path / "missing.labels.h5")
    assert io.find_label_file(path, tmp_path / "elsewhere") == lp  # falls back to the shard's folder
