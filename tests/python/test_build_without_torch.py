# SPDX-License-Identifier: Apache-2.0
"""Without libtorch the rest still builds: configure this checkout with MOFEAS_WITH_TORCH=OFF (and no Python
extension), build the core, mofeas-label and the cascade's test binary, then check that the cascade tests
skip with their reason, the core's tests run, and `mofeas-label --cascade` refuses clearly."""

from __future__ import annotations

import os
import pathlib
import shutil
import subprocess

import pytest

pytestmark = pytest.mark.slow  # a from-scratch CMake build

REPO = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def torchless_build(tmp_path_factory):
    if shutil.which("cmake") is None:
        pytest.skip("cmake is not on PATH")
    build = tmp_path_factory.mktemp("no_torch")
    generator = ["-G", "Ninja"] if shutil.which("ninja") else []
    # Debug: the fastest compile; this build checks that it builds and what it says, not speed.
    configure = subprocess.run(
        [
            "cmake",
            "-S",
            str(REPO),
            "-B",
            str(build),
            *generator,
            "-DCMAKE_BUILD_TYPE=Debug",
            "-DMOFEAS_WITH_TORCH=OFF",
            "-DMOFEAS_BUILD_PYTHON=OFF",
            "-DMOFEAS_BUILD_APPS=ON",
            "-DMOFEAS_BUILD_TESTS=ON",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert configure.returncode == 0, configure.stdout + configure.stderr
    jobs = str(os.cpu_count() or 2)
    compiled = subprocess.run(
        [
            "cmake",
            "--build",
            str(build),
            "-j",
            jobs,
            "--target",
            "mofeas_core",
            "mofeas-label",
            "test_cascade",
            "test_geometry",
        ],
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert compiled.returncode == 0, compiled.stdout[-4000:] + compiled.stderr[-4000:]
    return build, configure.stdout


def find(build: pathlib.Path, name: str) -> pathlib.Path:
    hits = [p for p in build.rglob(name) if p.is_file() and os.access(p, os.X_OK)]
    assert hits, f"{name} not built under {build}"
    return hits[0]


def test_cascade_tests_skip_loudly_and_the_core_works(torchless_build):
    build, _ = torchless_build
    assert not list(build.rglob("libmofeas_cascade*")), "the cascade library must not be built without torch"
    skip = subprocess.run([str(find(build, "test_cascade"))], capture_output=True, text=True, timeout=120)
    assert skip.returncode == 0, skip.stdout + skip.stderr
    assert "SKIPPED" in skip.stdout and "configured without libtorch" in skip.stdout
    core = subprocess.run([str(find(build, "test_geometry"))], capture_output=True, text=True, timeout=120)
    assert core.returncode == 0 and "PASSED" in core.stdout and "SKIPPED" not in core.stdout, core.stdout


def test_label_refuses_cascade_without_torch(torchless_build, tmp_path):
    build, _ = torchless_build
    binary = find(build, "mofeas-label")
    (tmp_path / "x.h5").write_bytes(b"")  # the cascade is refused before any shard is read
    r = subprocess.run(
        [str(binary), str(tmp_path / "x.h5"), "--out", str(tmp_path / "o"), "--cascade", "m.ts"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 1
    assert "--cascade needs a build with libtorch" in r.stderr


def test_a_build_without_torch_must_be_asked_for(tmp_path):
    """Issue 16, item 2: with the cascade on (the default) and no libtorch to be found, configuring fails and
    says how to get torch or how to build without it on purpose; it never quietly drops the cascade."""
    if shutil.which("cmake") is None:
        pytest.skip("cmake is not on PATH")
    configure = subprocess.run(
        [
            "cmake",
            "-S",
            str(REPO),
            "-B",
            str(tmp_path / "b"),
            "-DMOFEAS_BUILD_PYTHON=OFF",
            "-DMOFEAS_BUILD_TESTS=OFF",
            "-DTorch_DIR=/nonexistent",
            "-DPython3_EXECUTABLE=/bin/false",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    text = configure.stdout + configure.stderr
    assert configure.returncode != 0, text[-2000:]
    assert "libtorch not found" in text and "MOFEAS_WITH_TORCH=OFF" in text and "torch==2.13.0" in text
