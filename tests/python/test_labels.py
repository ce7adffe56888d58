# SPDX-License-Identifier: Apache-2.0
"""Label files from Python: round trip with trajectories and timings, the HDF5 settings the C++ writer
uses, byte-identical rewrites, and rejection of broken or mismatched files; schema v2's deciding causes
(round trip, v1 files still read, validation of every cause column). (That ``mofeas-label`` accepts a
Python-written label file as finished work is checked in test_labelling.py.)"""

from __future__ import annotations

import json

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
    lp = io.write_labels(
        io.label_file_path(path),
        path,
        labels,
        seed=7,
        max_iterations=2000,
        settings={"planner": {"max_iterations": 2000}},
    )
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
        (lambda f: f.attrs.__setitem__("schema_version", 3), "schema_version"),
        (lambda f: f.attrs.__setitem__("schema_version", 2), "link_names.*missing"),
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
    with pytest.raises(io.ShardError, match="not an HDF5 file"):
        io.read_labels(tmp_path / "text.labels.h5")
    with pytest.raises(io.ShardError, match="no such file"):
        io.read_labels(tmp_path / "missing.labels.h5")
    assert io.find_label_file(path, tmp_path / "elsewhere") == lp  # falls back to the shard's folder


LINKS = ["panda_link0", "panda_hand", "panda_leftfinger", "panda_rightfinger"]


def _with_causes(labels: dict, num_links: int = len(LINKS)) -> dict:
    """The v1 fixture labels plus consistent cause columns: feasible -> none, path failures -> budget."""
    out = {}
    for key, lab in labels.items():
        g = len(lab)
        path = lab.failure_stage == io.FAILURE_STAGES.index("path")
        q = np.full((g, 7), np.nan)
        q[::2] = np.arange(7) * 0.1
        out[key] = io.SceneLabels(
            lab.feasible,
            lab.failure_stage,
            lab.iterations,
            lab.seed,
            trajectory_offsets=lab.trajectory_offsets,
            trajectories=lab.trajectories,
            stage_seconds=lab.stage_seconds,
            cause_class=np.where(path, io.Cause.BUDGET, io.Cause.NONE),
            cause_link=np.where(path, num_links - 1, -1),
            cause_object=np.where(path, 4, -1),
            cause_step=np.full(g, -1),
            cause_q=q,
        )
    return out


def test_stage_and_cause_codes_are_the_labellers():
    """mofeas.io's names (kept in Python so that io imports without the extension) are the C++ enums' (bound as
    _core.FailureStage / _core.Cause, with their to_string names)."""
    from mofeas import _core

    assert io.FAILURE_STAGES == _core.FAILURE_STAGES
    assert io.CAUSE_CLASSES == _core.CAUSE_CLASSES
    assert io.labels.NUM_TIMED_STAGES == _core.TIMED_STAGES
    assert io.labels.INVALID_INPUT_STAGE == int(_core.FailureStage.INVALID_INPUT)
    for name, member in _core.FailureStage.__members__.items():
        assert io.FAILURE_STAGES[int(member)] == name.lower()
    for name, member in _core.Cause.__members__.items():
        assert int(io.Cause[name]) == int(member) and io.Cause[name].label == name.lower()
    assert io.LABELS_SCHEMA_VERSION == 2


def test_v2_round_trip_with_causes_and_link_names(shard, tmp_path):
    path, scenes = shard
    labels = _with_causes(_labels(scenes, with_extras=True))
    settings = {
        "approach_steps": 21,
        "target_exclusion": "jaw",
        "target_clearance_m": 0.002,
        "epsilon_m": 0.03,
    }
    lp = io.write_labels(io.label_file_path(path), path, labels, settings=settings, link_names=LINKS)
    back = io.read_labels(lp, path)
    assert back.schema_version == 2 and back.has_causes and back.link_names == LINKS
    assert back.settings["target_exclusion"] == "jaw"
    for key, lab in labels.items():
        got = back.scenes[key]
        assert got.has_causes
        for name, dtype in [
            ("cause_class", np.uint8),
            ("cause_link", np.int16),
            ("cause_object", np.int32),
            ("cause_step", np.int16),
            ("cause_q", np.float32),
        ]:
            assert getattr(got, name).dtype == dtype, name
            np.testing.assert_array_equal(getattr(got, name), getattr(lab, name))
    assert back.scenes["000000"].cause_q.shape == (6, 7) and back.scenes["000001"].cause_q.shape == (0, 7)
    with h5py.File(lp, "r") as f:
        assert f.attrs["schema_version"] == 2 and json.loads(f.attrs["link_names"]) == LINKS
        assert f["scenes/000000/cause_q"].fletcher32
    again = io.write_labels(tmp_path / "again.labels.h5", path, labels, settings=settings, link_names=LINKS)
    assert (
        again.read_bytes()
        == io.write_labels(
            tmp_path / "x.labels.h5", path, labels, settings=settings, link_names=LINKS
        ).read_bytes()
    )
    # the default link names are the shipped Panda's
    default = io.read_labels(
        io.write_labels(tmp_path / "d.labels.h5", path, _with_causes(_labels(scenes, False), 13))
    )
    import mofeas

    assert default.link_names == list(mofeas.load_panda().link_names)


def test_v1_files_still_read_and_write(shard, tmp_path):
    path, scenes = shard
    lp = io.write_labels(io.label_file_path(path), path, _labels(scenes, with_extras=False))
    back = io.read_labels(lp, path)
    assert back.schema_version == 1 and not back.has_causes and back.link_names is None
    assert all(s.cause_class is None and s.cause_q is None for s in back.scenes.values())
    with h5py.File(lp, "r") as f:
        assert f.attrs["schema_version"] == 1 and "link_names" not in f.attrs
        assert "cause_class" not in f["scenes/000000"]
    with pytest.raises(ValueError, match="schema v1 does not hold"):
        io.write_labels(lp, path, _with_causes(_labels(scenes, False)), schema_version=1)
    with pytest.raises(ValueError, match="schema v2 requires"):
        io.write_labels(lp, path, _labels(scenes, False), schema_version=2)
    with pytest.raises(ValueError, match="the cause columns go together"):
        io.SceneLabels([1], [0], [0], [0], cause_class=[0])


def test_v2_cause_columns_are_validated(shard, tmp_path):
    path, scenes = shard
    labels = _with_causes(_labels(scenes, with_extras=False))
    settings = {"approach_steps": 21}
    lp = io.write_labels(io.label_file_path(path), path, labels, settings=settings, link_names=LINKS)
    io.read_labels(lp, path)

    def edited(**changes):
        """Scene 0 (rows: 0 path failure / budget, 1 feasible, 2 path failure, ...) with rows changed:
        ``name={row: value}``, or a whole column."""
        lab = labels["000000"]
        fields = {
            name: np.array(getattr(lab, name))
            for name in (
                "feasible",
                "failure_stage",
                "iterations",
                "seed",
                "cause_class",
                "cause_link",
                "cause_object",
                "cause_step",
                "cause_q",
            )
        }
        for name, change in changes.items():
            if isinstance(change, dict):
                for row, value in change.items():
                    fields[name][row] = value
            else:
                fields[name] = change
        return dict(labels, **{"000000": io.SceneLabels(**fields)})

    for changes, message in [
        (dict(cause_class={0: 9}), "cause_class: value 9 of row 0 is not a cause code"),
        (dict(cause_class={1: 1}), "cause_class: row 1 has cause target but feasible 1"),
        (dict(cause_class={2: 0}), "cause_class: row 2 has cause none but feasible 0"),
        (dict(cause_class={0: 8}), "row 0 has cause invalid_input but failure_stage path"),
        (dict(failure_stage={0: 5}), "row 0 has cause budget but failure_stage invalid_input"),
        (dict(cause_link={0: 4}), r"cause_link: value 4 of row 0 outside \[-1, 4\)"),
        (dict(cause_link={0: -2}), "cause_link: value -2"),
        (dict(cause_object={0: -3}), "cause_object: value -3 of row 0"),
        (dict(failure_stage={0: 4}, cause_step={0: 21}), r"cause_step: value 21 of row 0 outside \[-1, 21\)"),
        (dict(cause_step={0: 3}), "cause_step: row 0 has step 3 but failure_stage path"),
        (dict(cause_q={1: [np.nan] * 6 + [0.0]}), "cause_q: row 1 is neither finite nor all NaN"),
        (dict(cause_q=np.zeros((6, 6))), r"cause_q: shape \(6, 6\)"),
    ]:
        with pytest.raises(ValueError, match=message):
            io.write_labels(lp, path, edited(**changes), settings=settings, link_names=LINKS)
    io.write_labels(
        tmp_path / "ok.labels.h5",
        path,
        edited(failure_stage={0: 4}, cause_step={0: 20}),
        settings=settings,
        link_names=LINKS,
    )  # the grasp itself is step 20 of 21
    io.read_labels(lp, path)  # refused writes leave the old file
    # the reader applies the same checks to a file written elsewhere
    for edit, message in [
        (lambda f: f["scenes/000000/cause_class"].__setitem__(0, 9), "cause_class: value 9"),
        (
            lambda f: f["scenes/000000/cause_link"].__setitem__(0, 4),
            r"cause_link: value 4 of row 0 outside \[-1, 4\)",
        ),
        (lambda f: f["scenes/000000"].__delitem__("cause_step"), "000000/cause_step: missing"),
        (lambda f: f.attrs.__setitem__("link_names", "[1, 2]"), "link_names.*list of link names"),
        (lambda f: f.attrs.__setitem__("link_names", "panda"), "link_names.*not JSON"),
    ]:
        broken = tmp_path / "broken.labels.h5"
        broken.write_bytes(lp.read_bytes())
        with h5py.File(broken, "r+") as f:
            edit(f)
        with pytest.raises(io.ShardError, match=message):
            io.read_labels(broken)
    v1 = io.write_labels(tmp_path / "v1.labels.h5", path, _labels(scenes, False))
    with h5py.File(v1, "r+") as f:
        f["scenes/000000"].create_dataset("cause_class", data=np.zeros(3, np.uint8))
    with pytest.raises(io.ShardError, match="a cause column in a schema v1 file"):
        io.read_labels(v1)
