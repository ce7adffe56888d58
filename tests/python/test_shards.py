# SPDX-License-Identifier: Apache-2.0
"""Shard files: round trip (ground truth included), byte-identical rewrites, schema v1 files still read, grasp
<-> TCP mapping against the URDF, validation errors (of the truth group too), and a bounded Hypothesis fuzz of
the reader (truncated, bit-flipped and schema-violating files)."""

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


def _rigid(rng) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = _random_rotation(rng)
    T[:3, 3] = rng.uniform(-0.3, 0.3, 3)
    return T


def make_truth(rng, object_ids=(0, 1, 2, 3, 4, 2)) -> shards.SceneTruth:
    """Truth for :func:`make_scene` (point and grasp ids 0-4); id 2 is tiled twice; a table and a shelf."""
    o = len(object_ids)
    shelf = _rigid(rng)
    return shards.SceneTruth(
        object_ids=list(object_ids),
        mesh_ids=[(i + 7) % 88 for i in object_ids],
        scales=rng.uniform(0.5, 2.0, (o, 3)),
        poses=np.stack([_rigid(rng) for _ in range(o)]) if o else np.zeros((0, 4, 4)),
        fixture_kinds=["table", "shelf_board"],
        fixture_poses=[np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -0.015], [0, 0, 0, 1.0]]), shelf],
        fixture_extents=[[0.7, 0.9, 0.03], [0.4, 0.2, 0.01]],
    )


def make_scene(rng, n_points=50, n_grasps=6, scene_id=3, truth=False) -> shards.ShardScene:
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
        truth=make_truth(rng) if truth else None,
    )


@pytest.fixture()
def shard_file(tmp_path):
    """Scene 0 with truth (6 objects, 2 fixtures), scene 1 without, scene 2 (no points) with empty objects."""
    rng = np.random.default_rng(0)
    empty = make_scene(rng, 0, 0, 5)
    empty.truth = make_truth(rng, object_ids=())
    scenes = [make_scene(rng, truth=True), make_scene(rng, 20, 0, 4), empty]
    return shards.write_shard(tmp_path / "s.h5", scenes, "train", "synthetic", "test"), scenes


def _assert_truth_equal(a: shards.SceneTruth, b: shards.SceneTruth) -> None:
    for name in ("object_ids", "mesh_ids", "scales", "poses", "fixture_poses", "fixture_extents"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        assert getattr(a, name).dtype == getattr(b, name).dtype
        assert getattr(a, name).shape == getattr(b, name).shape, name
    assert a.fixture_kinds == b.fixture_kinds and all(type(k) is str for k in b.fixture_kinds)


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
        assert (a.truth is None) == (b.truth is None)
        if a.truth is not None:
            _assert_truth_equal(a.truth, b.truth)
    assert shard.schema_version == 2 and shards.read_shard_header(path).schema_version == 2
    assert len(shard.scenes["000000"].truth) == 6 and len(shard.scenes["000002"].truth) == 0
    again = shards.write_shard(tmp_path / "t.h5", scenes, "train", "synthetic", "test")
    assert again.read_bytes() == path.read_bytes()
    assert not list(tmp_path.glob(".*tmp*"))  # temp file renamed away
    assert shards.read_scene(path, 1).scene_id == 4
    with h5py.File(path) as f:  # the C++ reader relies on the exact dtypes of the doc
        g = f["scenes/000000"]
        assert g["grasps"].dtype == np.float32 and g["grasps"].shape[1] == 17
        assert g["robot_base_pose"].dtype == np.float64 and g["object_ids"].dtype == np.int32
        assert f.attrs["schema_version"] == 2 and "truth" not in f["scenes/000001"]
        t = g["truth"]
        assert sorted(t) == sorted(
            ["object_ids", "mesh_ids", "scales", "poses", "fixture_kinds", "fixture_poses", "fixture_extents"]
        )
        assert t["poses"].dtype == np.float64 and t["poses"].shape == (6, 4, 4) and t["poses"].fletcher32
        assert t["object_ids"].dtype == np.int32 and t["mesh_ids"].dtype == np.int32
        kinds = t["fixture_kinds"]  # fixed-length UTF-8 strings, like the string attributes
        info = h5py.check_string_dtype(kinds.dtype)
        assert (info.encoding, info.length) == ("utf-8", len("shelf_board"))
        assert kinds.fletcher32 and kinds[0] == b"table"


def _demote_to_v1(path: pathlib.Path) -> None:
    """What a schema v1 writer made: no truth groups, ``schema_version = 1``."""
    with h5py.File(path, "r+") as f:
        for key in f["scenes"]:
            if "truth" in f["scenes"][key]:
                del f["scenes"][key]["truth"]
        f.attrs["schema_version"] = np.int64(1)


def test_schema_v1_shards_still_read(shard_file, tmp_path):
    path, scenes = shard_file
    _demote_to_v1(path)
    shard = shards.read_shard(path)
    assert shard.schema_version == 1
    assert all(s.truth is None for s in shard.scenes.values())
    np.testing.assert_array_equal(shard.scenes["000000"].grasps, scenes[0].grasps)
    assert shards.read_scene(path, 0).truth is None
    assert shards.shard_keys(path) == ["000000", "000001", "000002"]
    # the h5py writer of the labelling tests' fixtures (schema v1, h5py defaults: no checksums, vlen strings)
    from labelling_scenes import top_grasp
    from labelling_scenes import write_shard as write_v1_fixture

    fixture = {"points": np.zeros((4, 3)), "grasps": [top_grasp([0, 0, 0])]}
    old = write_v1_fixture(tmp_path / "v1.h5", [fixture])
    scene = shards.read_shard(old).scenes["000000"]
    assert scene.truth is None and scene.grasp_object_ids.tolist() == [3]
    # a truth group in a v1 file is read and validated like in v2
    fresh = shards.write_shard(tmp_path / "t.h5", [scenes[0]], "train")
    with h5py.File(fresh, "r+") as f:
        f.attrs["schema_version"] = np.int64(1)
    _assert_truth_equal(shards.read_shard(fresh).scenes["000000"].truth, scenes[0].truth)


def test_only_the_shard_schema_moved_to_v2(tmp_path):
    # subset files share check_root; their schema stays 1 unless a caller asks for other versions
    assert shards.SCHEMA_VERSION == 2 and shards.SCHEMA_VERSIONS == (1, 2)
    path = tmp_path / "x.h5"
    cases = (("mofeas-subset", 1, True), ("mofeas-subset", 2, False), ("mofeas-shard", 2, True))
    for fmt, version, ok in cases:
        with h5py.File(path, "w") as f:
            f.attrs["format"] = fmt
            f.attrs["schema_version"] = np.int64(version)
        with h5py.File(path, "r") as f:
            if ok:
                assert shards.check_root(path, f, fmt) == version
            else:
                with pytest.raises(shards.ShardError, match="schema_version.*2, this reader supports 1$"):
                    shards.check_root(path, f, fmt)
            assert shards.check_root(path, f, fmt, versions=(version,)) == version


def test_truth_vertices_fields_and_variable_length_kinds(shard_file):
    path, scenes = shard_file
    # other writers may store fixture kinds as variable-length strings (h5py's default)
    with h5py.File(path, "r+") as f:
        t = f["scenes/000000/truth"]
        del t["fixture_kinds"]
        t.create_dataset("fixture_kinds", data=["table", "shelf_board"], dtype=h5py.string_dtype())
    assert shards.read_shard(path).scenes["000000"].truth.fixture_kinds == ["table", "shelf_board"]
    # the writer refuses a broken truth before writing anything
    bad = make_scene(np.random.default_rng(9), truth=True)
    bad.truth.scales[1, 2] = 0.0
    message = r"scene 0/truth/scales: value 0\.0 at index \(1, 2\) is not positive"
    with pytest.raises(ValueError, match=message):
        shards.write_shard(path.with_name("bad.h5"), [bad], "train")
    assert not path.with_name("bad.h5").exists()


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
        (lambda f: f.attrs.__setitem__("schema_version", 3), "schema_version.*3, this reader supports 1 and"),
        (lambda f: f.attrs.__setitem__("schema_version", 0), "schema_version.*0"),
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


def _replace(name, data, dtype=None):
    """An edit that swaps ``/scenes/000000/truth/<name>`` for another dataset."""

    def edit(f):
        t = f["scenes/000000/truth"]
        del t[name]
        t.create_dataset(name, data=data, dtype=dtype)

    return edit


def _set(name, index, value):
    def edit(f):
        ds = f[f"scenes/000000/truth/{name}"]
        arr = ds[()]
        arr[index] = value
        ds[...] = arr

    return edit


def _not_a_group(f):
    del f["scenes/000000/truth"]
    f["scenes/000000"].create_dataset("truth", data=np.zeros(3))


def _reflect(f):
    ds = f["scenes/000000/truth/poses"]
    arr = ds[()]
    arr[2, :3, 0] *= -1  # orthonormal, determinant -1: a mirror, not a rigid motion
    ds[...] = arr


_RIGID = np.array([[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])


@pytest.mark.parametrize(
    "edit,match",
    [
        (_not_a_group, "/scenes/000000/truth: not a group"),
        (lambda f: f["scenes/000000/truth"].__delitem__("poses"), "/scenes/000000/truth/poses: missing"),
        (lambda f: f["scenes/000000/truth"].__delitem__("fixture_kinds"), "truth/fixture_kinds: missing"),
        (_replace("object_ids", np.zeros(6, np.int64)), "truth/object_ids: dtype int64, expected int32"),
        (_replace("mesh_ids", np.zeros(6, np.uint8)), "truth/mesh_ids: dtype uint8, expected int32"),
        (_replace("scales", np.ones((6, 3), np.float32)), "truth/scales: dtype float32, expected float64"),
        (_replace("poses", np.tile(_RIGID, (6, 1, 1)).astype(np.float32)), "truth/poses: dtype float32"),
        (_replace("fixture_kinds", np.zeros(2, np.int32)), "truth/fixture_kinds: dtype int32, expected str"),
        (_replace("fixture_extents", np.ones((2, 3), np.int64)), "truth/fixture_extents: dtype int64"),
        (_replace("poses", np.tile(_RIGID.reshape(16), (6, 1))), r"truth/poses: shape \(6, 16\), expected 3"),
        (_replace("object_ids", np.zeros((6, 1), np.int32)), r"truth/object_ids: shape \(6, 1\)"),
        (_replace("mesh_ids", np.zeros(5, np.int32)), r"truth/mesh_ids: shape \(5,\), expected \(6,\)"),
        (_replace("scales", np.ones((7, 3))), r"truth/scales: shape \(7, 3\), expected \(6, 3\)"),
        (_replace("poses", np.tile(_RIGID, (5, 1, 1))), r"truth/poses: shape \(5, 4, 4\), expected \(6, 4,"),
        (_replace("fixture_poses", np.tile(_RIGID, (3, 1, 1))), r"truth/fixture_poses: shape \(3, 4, 4\)"),
        (
            _replace("fixture_extents", np.ones((2, 2))),
            r"truth/fixture_extents: shape \(2, 2\), expected \(2, 3\)",
        ),
        (_set("poses", (1, 0, 3), np.nan), r"truth/poses: non-finite value nan at index \(1, 0, 3\)"),
        (_set("scales", (4, 0), np.inf), r"truth/scales: non-finite value inf at index \(4, 0\)"),
        (_set("fixture_poses", (1, 2, 2), -np.inf), r"truth/fixture_poses: non-finite value -inf"),
        (_set("fixture_extents", (0, 1), np.nan), r"truth/fixture_extents: non-finite value nan"),
        (_set("object_ids", 3, 88), r"truth/object_ids: value 88 of row 3 outside \[0, 87\]"),
        (_set("object_ids", 0, -1), r"truth/object_ids: value -1 of row 0 outside"),
        (_set("mesh_ids", 5, 88), r"truth/mesh_ids: value 88 of row 5 outside \[0, 87\]"),
        (_set("mesh_ids", 1, -3), r"truth/mesh_ids: value -3 of row 1"),
        (_set("scales", (2, 1), 0.0), r"truth/scales: value 0\.0 at index \(2, 1\) is not positive"),
        (_set("scales", (0, 0), -1.5), r"truth/scales: value -1\.5 at index \(0, 0\)"),
        (_set("fixture_extents", (1, 2), 0.0), r"truth/fixture_extents: value 0\.0 at index \(1, 2\)"),
        (_set("poses", (3, 3, 0), 0.5), r"truth/poses: row 3 is not a rigid transform: last row \[0\.5, 0"),
        (_set("poses", (0, 0, 0), 2.0), r"truth/poses: row 0 is not a rigid transform.*orthogonality err"),
        (_reflect, r"truth/poses: row 2 is not a rigid transform.*det -1"),
        (_set("fixture_poses", (1, 0, 1), 0.3), r"truth/fixture_poses: row 1 is not a rigid transform"),
        (_set("fixture_kinds", 1, b""), r"truth/fixture_kinds: row 1 is ''"),
        (_set("fixture_kinds", 0, b"\xff\xfe"), r"truth/fixture_kinds.*row 0 is not UTF-8"),
        # a point / grasp object id the truth does not know: a truth from another scene
        (
            _replace("object_ids", np.array([0, 1, 2, 3, 9, 2], np.int32)),
            r"truth/object_ids: \[0, 1, 2, 3, 9\] lacks object id 4, which the scene's object_ids use",
        ),
    ],
)
@pytest.mark.parametrize("version", [2, 1])
def test_truth_violations_name_file_dataset_and_value(shard_file, edit, match, version):
    path, _ = shard_file
    _edit(path, edit)
    _edit(path, lambda f: f.attrs.__setitem__("schema_version", np.int64(version)))
    with pytest.raises(shards.ShardError, match=match) as info:
        shards.read_shard(path)
    assert str(path) in str(info.value) and "/scenes/000000/truth" in str(info.value)
    with pytest.raises(shards.ShardError, match=match):
        shards.read_scene(path, 0)
    shards.read_scene(path, 1)  # the other scenes are fine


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
    with pytest.raises(shards.ShardError, match="not an HDF5 file"):
        shards.read_shard(tmp_path / "text.h5")


# ------------------------------------------------------------------------------------------------ fuzzing

_FUZZ_DIR = None


def _template(tmp_path_factory) -> bytes:
    rng = np.random.default_rng(5)
    d = tmp_path_factory.mktemp("fuzz")
    scenes = [make_scene(rng, 300, 10, truth=True), make_scene(rng, 5000, 40, truth=True)]
    p = shards.write_shard(d / "t.h5", scenes, "seen")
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
    "truth/object_ids",
    "truth/mesh_ids",
    "truth/scales",
    "truth/poses",
    "truth/fixture_kinds",
    "truth/fixture_poses",
    "truth/fixture_extents",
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
