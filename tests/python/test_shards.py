# SPDX-License-Identifier: Apache-2.0
"""Shard files: round trip, byte-identical rewrites, grasp <-> TCP mapping against the URDF, validation
errors, and a bounded Hypothesis fuzz of the reader (truncated, bit-flipped and schema-violating files)."""

from __future__ import annotations

import pathlib
import xml.etree.ElementTree as ET

import h5py
import mofeas
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mofeas.io import shards


def _random_rotation(rng) -> np.ndarray:
    q, r = np.linalg.qr(rng.standard_normal((3, 3)))
    q *= np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 2] *= -1
    return q


def make_scene(rng, n_points=50, n_grasps=6, scene_id=3) -> shards.ShardScene:
    ids = rng.integers(-1, 5, n_points).astype(np.int32)
    R = np.stack([_random_rotation(rng) for _ in range(n_grasps)]) if n_grasps else np.zeros((0, 3, 3))
    grasps = shards.pack_grasps(
        R,
        rng.uniform(-0.2, 0.2, (n_grasps, 3)),
        rng.uniform(0.01, 0.08, n_grasps),
        rng.choice([0.01, 0.02, 0.03, 0.04], n_grasps),
        rng.uniform(0.7, 1.1, n_grasps),
        rng.integers(0, 5, n_grasps),
    )
    base = np.eye(4)
    base[0, 3] = -0.5
    return shards.ShardScene(
        scene_id,
        "realsense",
        2,
        rng.uniform(-0.3, 0.3, (n_points, 3)),
        ids,
        (ids >= 0).astype(np.uint8),
        base,
        [0, 0, 1, 0],
        grasps,
    )


@pytest.fixture()
def shard_file(tmp_path):
    rng = np.random.default_rng(0)
    scenes = [make_scene(rng), make_scene(rng, 20, 0, 4), make_scene(rng, 0, 0, 5)]
    return shards.write_shard(tmp_path / "s.h5", scenes, "train", "synthetic", "test"), scenes


def test_round_trip_and_deterministic_bytes(shard_file, tmp_path):
    path, scenes = shard_file
    shard = shards.read_shard(path)
    assert (shard.split, shard.source, shard.generator) == ("train", "synthetic", "test")
    assert list(shard.scenes) == ["000000", "000001", "000002"]
    for a, b in zip(scenes, shard.scenes.values()):
        for name in (
            "points",
            "object_ids",
            "segmentation",
            "robot_base_pose",
            "table_plane",
            "grasps",
            "grasp_object_ids",
        ):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
            assert getattr(a, name).dtype == getattr(b, name).dtype
        assert (a.scene_id, a.camera, a.frame) == (b.scene_id, b.camera, b.frame)
    again = shards.write_shard(tmp_path / "t.h5", scenes, "train", "synthetic", "test")
    assert again.read_bytes() == path.read_bytes()
    assert not list(tmp_path.glob(".*tmp*"))  # temp file renamed away
    assert shards.read_scene(path, 1).scene_id == 4
    with h5py.File(path) as f:  # the C++ reader relies on the exact dtypes of the doc
        g = f["scenes/000000"]
        assert g["grasps"].dtype == np.float32 and g["grasps"].shape[1] == 17
        assert g["robot_base_pose"].dtype == np.float64 and g["object_ids"].dtype == np.int32


def test_grasp_layout_and_tcp_against_urdf():
    rng = np.random.default_rng(1)
    R = np.stack([_random_rotation(rng) for _ in range(5)])
    t, w, d = rng.uniform(-1, 1, (5, 3)), rng.uniform(0, 0.08, 5), rng.uniform(0.01, 0.04, 5)
    arr = shards.pack_grasps(R, t, w, d, 0.9, 7)
    g = shards.unpack_grasps(arr)
    np.testing.assert_allclose(g.rotation, R, atol=1e-6)
    np.testing.assert_allclose(g.translation, t, atol=1e-6)
    assert (g.object_id == 7).all() and np.allclose(g.height, 0.02)
    tcp = shards.grasp_to_tcp(arr)
    np.testing.assert_allclose(tcp[:, :3, 2], R[:, :, 0], atol=1e-6)  # TCP z = approach
    np.testing.assert_allclose(tcp[:, :3, 1], R[:, :, 1], atol=1e-6)  # TCP y = closing
    np.testing.assert_allclose(tcp[:, :3, 0], -R[:, :, 2], atol=1e-6)
    # the pad ends of the URDF's finger tips land at t + depth * x
    root = ET.parse(mofeas.asset_dir() / "urdf" / "panda.urdf").getroot()
    joints = {j.get("name"): j for j in root.iter("joint")}
    tcp_z = float(joints["panda_hand_tcp_joint"].find("origin").get("xyz").split()[2])
    finger_z = float(joints["panda_finger_joint1"].find("origin").get("xyz").split()[2])
    tip = [
        c
        for c in next(lk for lk in root.iter("link") if lk.get("name") == "panda_leftfinger").findall(
            "collision"
        )
        if c.find("geometry/box") is not None
    ][-1]
    tip_top = (
        float(tip.find("origin").get("xyz").split()[2])
        + float(tip.find("geometry/box").get("size").split()[2]) / 2
    )
    pad_end_from_tcp = finger_z + tip_top - tcp_z
    assert pad_end_from_tcp == pytest.approx(shards.TCP_TO_PAD_END_M, abs=1e-9)
    pad_end = tcp[:, :3, 3] + pad_end_from_tcp * tcp[:, :3, 2]
    np.testing.assert_allclose(pad_end, t + d[:, None] * R[:, :, 0], atol=1e-6)
    pre = shards.grasp_to_pregrasp(arr)
    np.testing.assert_allclose(pre[:, :3, 3], tcp[:, :3, 3] - 0.10 * R[:, :, 0], atol=1e-6)
    back = shards.tcp_to_grasp(tcp, w, d, 0.9, 7)
    np.testing.assert_allclose(back, arr, atol=1e-6)
    # the TCP pose is reachable by the shipped model's FK frame convention: home TCP points down (z = -Z)
    home_tcp = np.asarray(mofeas.load_panda().tcp_pose(mofeas.HOME))
    assert home_tcp[2, 2] == pytest.approx(-1.0, abs=1e-3)


def _edit(path: pathlib.Path, fn) -> pathlib.Path:
    with h5py.File(path, "r+") as f:
        fn(f)
    return path


@pytest.mark.parametrize(
    "edit,match",
    [
        (lambda f: f.attrs.__setitem__("schema_version", 2), "schema_version"),
        (lambda f: f.attrs.__setitem__("format", "other"), "format"),
        (lambda f: f.attrs.__delitem__("split"), "split"),
        (lambda f: f["scenes/000000"].__delitem__("points"), "points"),
        (
            lambda f: (
                f["scenes/000000"].__delitem__("grasps"),
                f["scenes/000000"].create_dataset("grasps", data=np.zeros((6, 17))),
            ),
            "grasps.*dtype",
        ),
        (
            lambda f: (
                f["scenes/000000"].__delitem__("object_ids"),
                f["scenes/000000"].create_dataset("object_ids", data=np.zeros(3, np.int32)),
            ),
            "object_ids",
        ),
        (lambda f: f["scenes/000000/points"].__setitem__((0, 1), np.nan), "points.*non-finite"),
        (lambda f: f["scenes/000000/grasps"].__setitem__((0, 0), 5.0), "score"),
        (lambda f: f["scenes/000000/grasps"].__setitem__((0, 1), 0.2), "width"),
        (lambda f: f["scenes/000000/grasps"].__setitem__((0, 4), 3.0), "rotation"),
        (lambda f: f["scenes/000000/robot_base_pose"].__setitem__((3, 0), 1.0), "rigid"),
        (lambda f: f["scenes/000000/grasp_object_ids"].__setitem__(0, 60), "grasp_object_ids"),
        (lambda f: f["scenes/000000/segmentation"].__setitem__(0, 7), "segmentation"),
        (lambda f: f["scenes/000000"].attrs.__delitem__("camera"), "camera"),
        (lambda f: f.__delitem__("scenes"), "/scenes"),
    ],
)
def test_schema_violations_name_file_and_field(shard_file, edit, match):
    path, _ = shard_file
    _edit(path, edit)
    with pytest.raises(shards.ShardError, match=match) as info:
        shards.read_shard(path)
    assert str(path) in str(info.value)
    assert isinstance(info.value, mofeas.FileFormatError) and isinstance(info.value, ValueError)


def test_writer_rejects_bad_scenes(tmp_path):
    rng = np.random.default_rng(2)
    bad = make_scene(rng)
    bad.points[0, 0] = np.nan
    with pytest.raises(ValueError, match="points.*non-finite"):
        shards.write_shard(tmp_path / "bad.h5", [bad], "train")
    assert not (tmp_path / "bad.h5").exists()
    with pytest.raises(shards.ShardError, match="is a directory"):
        shards.read_shard(tmp_path)
    with pytest.raises(shards.ShardError, match="no such file"):
        shards.read_shard(tmp_path / "missing.h5")
    (tmp_path / "text.h5").write_text("not hdf5")
    with pytest.raises(shards.ShardError, match="not a readable HDF5"):
        shards.read_shard(tmp_path / "text.h5")


# ------------------------------------------------------------------------------------------------ fuzzing

_FUZZ_DIR = None


def _template(tmp_path_factory) -> bytes:
    rng = np.random.default_rng(5)
    d = tmp_path_factory.mktemp("fuzz")
    p = shards.write_shard(d / "t.h5", [make_scene(rng, 300, 10), make_scene(rng, 5000, 40)], "seen")
    return p.read_bytes()


class _Blob(bytes):
    def __repr__(self) -> str:  # keep Hypothesis' failure reports short
        return f"<shard template, {len(self)} bytes>"


@pytest.fixture(scope="module")
def template_bytes(tmp_path_factory):
    return _Blob(_template(tmp_path_factory))


def _read_must_not_crash(path: pathlib.Path):
    try:
        shards.read_shard(path)
    except shards.ShardError:
        pass  # the only acceptable failure


@settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(data=st.data())
def test_fuzz_truncated_and_bitflipped(template_bytes, tmp_path, data):
    blob = bytearray(template_bytes)
    if data.draw(st.booleans(), label="truncate"):
        blob = blob[: data.draw(st.integers(0, len(blob) - 1), label="length")]
    for _ in range(data.draw(st.integers(0, 8), label="flips")):
        if not blob:
            break
        pos = data.draw(st.integers(0, len(blob) - 1), label="pos")
        blob[pos] ^= 1 << data.draw(st.integers(0, 7), label="bit")
    path = tmp_path / "fuzz.h5"
    path.write_bytes(bytes(blob))
    _read_must_not_crash(path)


_DATASETS = [
    "points",
    "object_ids",
    "segmentation",
    "robot_base_pose",
    "table_plane",
    "grasps",
    "grasp_object_ids",
]
_VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(2**40), 2**40),
    st.text(st.characters(blacklist_characters="\x00"), max_size=5),
    st.just(b"\xff\xfe"),
)


_EDIT = st.one_of(
    st.tuples(
        st.just("root_attr"), st.sampled_from(["format", "schema_version", "split", "source"]), _VALUES
    ),
    st.tuples(st.just("scene_attr"), st.sampled_from(["scene_id", "camera", "frame"]), _VALUES),
    st.tuples(st.just("delete"), st.sampled_from(_DATASETS)),
    st.tuples(
        st.just("replace"),
        st.sampled_from(_DATASETS),
        st.lists(st.integers(0, 20), max_size=3),
        st.sampled_from(["f4", "f8", "i4", "u1", "i8", "u8"]),
    ),
    st.tuples(
        st.just("value"),
        st.sampled_from(_DATASETS),
        st.integers(0, 10**6),
        st.floats(allow_nan=True, allow_infinity=True, width=32),
    ),
    st.tuples(st.just("extra")),
)


def _apply(f: h5py.File, key: str, edit) -> None:
    grp = f["scenes"][key]
    kind = edit[0]
    if kind == "root_attr":
        f.attrs[edit[1]] = edit[2]
    elif kind == "scene_attr":
        grp.attrs[edit[1]] = edit[2]
    elif kind == "delete" and edit[1] in grp:
        del grp[edit[1]]
    elif kind == "replace":
        if edit[1] in grp:
            del grp[edit[1]]
        grp.create_dataset(edit[1], data=np.ones(tuple(edit[2]), dtype=edit[3]))
    elif kind == "value" and edit[1] in grp and grp[edit[1]].size:
        ds = grp[edit[1]]
        flat = np.asarray(ds[()]).reshape(-1)
        with np.errstate(invalid="ignore", over="ignore"):
            if flat.dtype.kind in "iu":
                info = np.iinfo(flat.dtype)
                flat[edit[2] % flat.size] = int(np.clip(np.nan_to_num(edit[3]), info.min, info.max))
            else:
                flat[edit[2] % flat.size] = edit[3]
        ds[...] = flat.reshape(ds.shape)
    elif kind == "extra" and "unexpected" not in grp:
        grp.create_group("unexpected")


@settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(edits=st.lists(st.tuples(st.sampled_from(["000000", "000001"]), _EDIT), min_size=1, max_size=3))
def test_fuzz_schema_violations(template_bytes, tmp_path, edits):
    path = tmp_path / "schema.h5"
    path.write_bytes(template_bytes)
    with h5py.File(path, "r+") as f:
        for key, edit in edits:
            _apply(f, key, edit)
    _read_must_not_crash(path)
