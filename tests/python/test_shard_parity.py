# SPDX-License-Identifier: Apache-2.0
"""One shard schema check in both languages (issue 15, item 5): a corpus of damaged shards, one defect each
(wrong dtypes and ranks, NaN/Inf, non-rotation grasps, out-of-range ids and scores, segmentation 7, broken
truth groups, missing attributes, data declared but never written, ...), plus two harmless edits. Every file
goes to the Python reader (``mofeas.io.read_shard``) and to the labeller binary (``mofeas-label``, its
C++ reader, through its own per-shard probe); both must accept or refuse it, with the same message."""

from __future__ import annotations

import re
import subprocess

import h5py
import numpy as np
import pytest
from mofeas import io, labelling
from test_shards import make_scene


def _template(path):
    rng = np.random.default_rng(0)
    return io.write_shard(
        path, [make_scene(rng, truth=True), make_scene(rng, 20, 5, 4)], "train", "synthetic", "t"
    )


def _replace(name, data, scene="000000"):
    def edit(f):
        grp = f[f"scenes/{scene}"]
        del grp[name]
        grp.create_dataset(name, data=data)

    return edit


def _value(name, index, value, scene="000000"):
    def edit(f):
        ds = f[f"scenes/{scene}/{name}"]
        arr = ds[()]
        arr[index] = value
        ds[...] = arr

    return edit


def _attr(obj, name, value):
    def edit(f):
        target = f if obj == "/" else f[obj]
        if value is None:
            del target.attrs[name]
        else:
            target.attrs[name] = value

    return edit


def _delete(name):
    return lambda f: f.__delitem__(name)


def _unwritten_grasps(f):
    grp = f["scenes/000001"]
    del grp["grasps"], grp["grasp_object_ids"]
    grp.create_dataset("grasps", shape=(2_000_000, 17), dtype=np.float32)  # declared, never written
    grp.create_dataset("grasp_object_ids", data=np.zeros(2_000_000, np.int32))


def _reflect_base(f):
    ds = f["scenes/000000/robot_base_pose"]
    pose = ds[()]
    pose[:3, 0] *= -1
    ds[...] = pose


def _grasp_rows(f, fn, scene="000000"):
    ds = f[f"scenes/{scene}/grasps"]
    rows = ds[()]
    fn(rows)
    ds[...] = rows


def _truth_kinds(kinds):
    def edit(f):
        grp = f["scenes/000000/truth"]
        del grp["fixture_kinds"]
        grp.create_dataset("fixture_kinds", data=np.array(kinds, dtype="S"))

    return edit


def _truth_value(name, index, value):
    return _value(f"truth/{name}", index, value)


def _truth_as_dataset(f):
    grp = f["scenes/000000"]
    del grp["truth"]
    grp.create_dataset("truth", data=np.zeros(3))


def _corpus():
    from mofeas.io.shards import _SCENE_DATASETS as scene_datasets  # the reader's own list

    out = {}
    for name, (dtype, ndim) in scene_datasets.items():
        out[f"{name}-missing"] = _delete(f"scenes/000000/{name}")

        def retype(f, name=name, dtype=dtype):
            data = f[f"scenes/000000/{name}"][()]
            other = (
                np.float64
                if np.dtype(dtype).kind == "f" and dtype != np.float64
                else (np.float32 if dtype == np.float64 else np.int64)
            )
            _replace(name, data.astype(other))(f)

        out[f"{name}-dtype"] = retype

        def rerank(f, name=name, ndim=ndim):
            data = f[f"scenes/000000/{name}"][()]
            _replace(name, data.reshape(data.shape + (1,)))(f)

        out[f"{name}-rank"] = rerank
    out |= {
        "points-big-endian": lambda f: _replace("points", f["scenes/000000/points"][()].astype(">f4"))(f),
        "points-nan": _value("points", (3, 1), np.nan),
        "points-inf": _value("points", (0, 2), np.inf),
        "object_ids-minus-2": _value("object_ids", 4, -2),
        "object_ids-88": _value("object_ids", 4, 88),
        "object_ids-1000": _value("object_ids", 4, 1000),
        "object_ids-1002": _value("object_ids", 4, 1002),
        "segmentation-7": _value("segmentation", 2, 7),
        "segmentation-mismatch": lambda f: _value(
            "segmentation", int(np.argmax(f["scenes/000000/object_ids"][()] == -1)), 1
        )(f),
        "base-last-row": _value("robot_base_pose", (3, 0), 1.0),
        "base-reflection": _reflect_base,
        "base-shear": _value("robot_base_pose", (0, 1), 0.3),
        "table-normal": _value("table_plane", 2, 2.0),
        "table-nan": _value("table_plane", 3, np.nan),
        "grasp-score-minus-3": _value("grasps", (0, 0), -3.0),
        "grasp-score-5": _value("grasps", (1, 0), 5.0),
        "grasp-width": _value("grasps", (2, 1), 0.2),
        "grasp-width-negative": _value("grasps", (2, 1), -0.01),
        "grasp-rotation-scaled": lambda f: _grasp_rows(
            f, lambda r: r.__setitem__((3, slice(4, 13)), 2 * r[3, 4:13])
        ),
        "grasp-rotation-reflected": lambda f: _grasp_rows(
            f, lambda r: r.__setitem__((3, slice(4, 7)), -r[3, 4:7])
        ),
        "grasp-object-60": _value("grasps", (0, 16), 60.0),
        "grasp-object-ids-mismatch": _value("grasp_object_ids", 0, 3),
        "grasp-inf": _value("grasps", (4, 13), -np.inf),
        "truth-object-ids-missing": _delete("scenes/000000/truth/object_ids"),
        "truth-scale-negative": _truth_value("scales", (1, 2), -1.0),
        "truth-pose-not-rigid": _truth_value("poses", (2, 3, 0), 0.5),
        "truth-mesh-99": _truth_value("mesh_ids", 0, 99),
        "truth-extent-zero": _truth_value("fixture_extents", (1, 0), 0.0),
        "truth-kind-empty": _truth_kinds(["table", ""]),
        "truth-kind-not-utf8": _truth_kinds([b"table", b"\xff\xfe"]),
        "truth-lacks-id": _truth_value("object_ids", 4, 9),
        "truth-not-a-group": _truth_as_dataset,
        "truth-poses-rank": lambda f: _replace("truth/poses", np.zeros((6, 16)))(f),
        "root-format": _attr("/", "format", "other"),
        "root-schema-3": _attr("/", "schema_version", 3),
        "root-split-missing": _attr("/", "split", None),
        "root-split-integer": _attr("/", "split", 5),
        "scene-camera-missing": _attr("scenes/000001", "camera", None),
        "scene-id-string": _attr("scenes/000000", "scene_id", "three"),
        "scene-frame-float": _attr("scenes/000001", "frame", 2.5),
        "scenes-missing": _delete("scenes"),
        "grasps-declared-unwritten": _unwritten_grasps,
        # harmless: both readers accept these
        "ok-extra-group": lambda f: f["scenes/000000"].create_group("unexpected"),
        "ok-extra-attribute": _attr("scenes/000001", "note", "hello"),
    }
    return out


CORPUS = _corpus()


def test_the_corpus_is_big_enough():
    assert len(CORPUS) >= 50
    assert sum(not name.startswith("ok-") for name in CORPUS) >= 50


@pytest.fixture(scope="module")
def corpus_files(tmp_path_factory):
    root = tmp_path_factory.mktemp("parity")
    template = _template(root / "template.h5").read_bytes()
    paths = {}
    for name, edit in CORPUS.items():
        path = root / f"{name}.h5"
        path.write_bytes(template)
        with h5py.File(path, "r+") as f:
            edit(f)
        paths[name] = path
    return paths


def _python_verdict(path):
    try:
        io.read_shard(path)
    except io.ShardError as e:
        return str(e)
    return None


def test_python_and_the_labeller_refuse_the_same_files_with_the_same_messages(corpus_files, tmp_path):
    python = {name: _python_verdict(path) for name, path in corpus_files.items()}
    result = subprocess.run(
        labelling.label_command(
            list(corpus_files.values()),
            tmp_path / "out",
            threads=2,
            max_iterations=20,
            extra_args=["--quiet"],
        ),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == labelling.EXIT_CORRUPT_SHARD, result.stderr
    by_path = {str(p): name for name, p in corpus_files.items()}
    binary = dict.fromkeys(corpus_files)
    for line in result.stderr.splitlines():
        m = re.match(r"mofeas-label: corrupt shard (\S+), skipped: (.*)$", line)
        if m:
            binary[by_path[m.group(1)]] = m.group(2)
    refused = {name for name, message in python.items() if message is not None}
    assert refused == {name for name in CORPUS if not name.startswith("ok-")}, sorted(set(CORPUS) - refused)
    assert {name for name, message in binary.items() if message is not None} == refused
    for name in refused:
        assert binary[name] == python[name], name
        assert python[name].startswith(f"{corpus_files[name]}: "), python[name]
    for name in CORPUS:
        if name.startswith("ok-"):
            assert (tmp_path / "out" / f"{name}.labels.h5").exists()


@pytest.mark.parametrize(
    "name,message",
    [
        ("grasp-score-minus-3", r"/scenes/000000/grasps: score -3\.0 of row 0 outside \(0, 1\.1\]"),
        ("segmentation-7", r"/scenes/000000/segmentation: value 7 at point 2 outside \{0, 1, 2\}"),
        ("points-dtype", r"/scenes/000000/points: dtype float64, expected float32"),
        ("points-big-endian", r"/scenes/000000/points: dtype >f4, expected float32"),
        ("object_ids-88", r"/scenes/000000/object_ids: value 88 at point 4 outside \[-1, 87\]"),
        (
            "grasps-declared-unwritten",
            r"/scenes/000001/grasps: declares shape \(2000000, 17\) but its data was never written",
        ),
        ("truth-kind-not-utf8", r"/scenes/000000/truth/fixture_kinds: row 1 is not UTF-8: b'\\xff\\xfe'"),
        ("base-reflection", r"/scenes/000000/robot_base_pose: not a rigid transform"),
        ("root-schema-3", r"attribute 'schema_version': 3, this reader supports 1 and 2"),
    ],
)
def test_messages_name_the_object_and_the_value(corpus_files, name, message):
    with pytest.raises(io.ShardError, match=message):
        io.read_shard(corpus_files[name])


def test_declared_sizes_are_checked_before_allocating(corpus_files):
    """The 2M-row dataset that was never written is refused from its header, before anything is allocated:
    in a fresh process, the read raises the peak memory by far less than the 136 MB reading it would take."""
    import sys

    code = (
        "import resource, sys\n"
        "from mofeas import io\n"
        "before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
        "try:\n"
        "    io.read_shard(sys.argv[1])\n"
        "except io.ShardError as e:\n"
        "    assert 'never written' in str(e), e\n"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, str(corpus_files["grasps-declared-unwritten"])],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    assert int(out.stdout.strip()) < 40_000, out.stdout  # KiB
