# SPDX-License-Identifier: Apache-2.0
"""Issue 17, items 4 and 5: one error hierarchy (every mofeas error is a MofeasError and keeps the standard base
users catch), `mofeas.io` imports without the compiled extension, and the real-data reader does not import the
synthetic sensing."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import mofeas
import numpy as np
import pytest
from mofeas import errors, io


def test_cpp_errors_are_mofeas_errors_with_their_standard_base(tmp_path):
    with pytest.raises(mofeas.FileFormatError) as e:
        mofeas._core.check_shard(str(tmp_path / "missing.h5"), "000000")
    assert isinstance(e.value, errors.MofeasError) and isinstance(e.value, ValueError)
    with pytest.raises(mofeas.InvalidInputError) as e:
        mofeas.Scene.from_points(np.full((1, 3), np.nan))
    assert isinstance(e.value, errors.MofeasError) and isinstance(e.value, ValueError)
    assert issubclass(mofeas._core.MofeasError, errors.MofeasError)
    assert issubclass(mofeas._core.MofeasError, RuntimeError)


def test_python_errors_are_mofeas_errors_with_their_standard_base():
    from mofeas import audit
    from mofeas.data import graspnet, objects

    for cls, standard in [
        (io.ShardError, ValueError),
        (graspnet.GraspNetError, ValueError),
        (objects.MeshError, ValueError),
        (audit.AuditError, ValueError),
        (mofeas.OutputError, OSError),
        (mofeas.FileFormatError, ValueError),
        (mofeas.InvalidInputError, ValueError),
    ]:
        assert issubclass(cls, errors.MofeasError) and issubclass(cls, standard), cls


def _run_without_core(code: str, tmp_path) -> subprocess.CompletedProcess:
    """Runs ``code`` with ``mofeas._core`` unimportable (as where the extension is missing or broken)."""
    prelude = "import sys\nsys.modules['mofeas._core'] = None  # import mofeas._core -> ImportError\n"
    return subprocess.run(
        [sys.executable, "-c", prelude + textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )


def test_io_imports_and_reads_labels_without_the_compiled_extension(tmp_path):
    labels = io.SceneLabels(
        feasible=np.array([1, 0], np.uint8),
        failure_stage=np.array([0, 3], np.uint8),
        iterations=np.array([5, 10000], np.int32),
        seed=np.array([1, 2], np.uint64),
    )
    shard = tmp_path / "a.h5"
    shard.write_bytes(b"any shard bytes")  # the writer records its name and SHA-256 only
    path = io.write_labels(tmp_path / "a.labels.h5", shard, {"000000": labels}, schema_version=1)
    r = _run_without_core(
        f"""
        import mofeas.io
        lf = mofeas.io.read_labels({str(path)!r}, timings=False)
        print(lf.scenes["000000"].failure_stage.tolist(), mofeas.io.FAILURE_STAGES[3])
        import mofeas
        print(issubclass(mofeas.io.ShardError, mofeas.MofeasError))
        try:
            mofeas.load_panda
        except ImportError:
            print("load_panda needs the extension")
        """,
        tmp_path,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split("\n")[:3] == ["[0, 3] path", "True", "load_panda needs the extension"], r.stdout


def test_the_graspnet_reader_does_not_import_the_synthetic_sensing(tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys, mofeas.data.graspnet as g; "
            "print('mofeas.data.sensing' in sys.modules, 'mofeas.data.registration' in sys.modules)",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split() == ["False", "False"]  # registration is imported when a scene is read, not before
