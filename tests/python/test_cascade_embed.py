# SPDX-License-Identifier: Apache-2.0
"""Embedding: `cmake --install --component dev` into a temporary prefix, build examples/embed_cascade
against it with find_package(mofeas) only, run it and its Python twin on a held-out toy scene; both must
report the same cascade run.

Docs this mirrors (issue 16, item 6): docs/cascade.md "Embedding in another CMake project" (its `cmake
--install ... --component dev --prefix` and `cmake -S examples/embed_cascade -B ... -DCMAKE_PREFIX_PATH`
lines, with a temporary prefix and build folder) and the README's C++ embedding snippet (the example's
source)."""

from __future__ import annotations

import json
import os
import pathlib
import shutil
import subprocess
import sys

import pytest
import torch
from mofeas import _core
from mofeas import cascade as mc

pytestmark = pytest.mark.slow  # cmake --install and a from-scratch build of the example

REPO = pathlib.Path(__file__).resolve().parents[2]

if not mc.HAVE_CASCADE:
    pytest.skip("mofeas._core was built without libtorch: no cascade to embed", allow_module_level=True)


def build_dir() -> pathlib.Path | None:
    """The CMake build tree this mofeas._core came from (dev symlink), else build/wheel."""
    candidates = [
        pathlib.Path(_core.__file__).resolve().parents[1],
        REPO / "build" / "wheel",
        REPO / "build" / "dev",
    ]
    for c in candidates:
        if (c / "cpp" / "mofeasConfig.cmake").is_file() and (c / "cmake_install.cmake").is_file():
            return c
    return None


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    build = build_dir()
    if build is None or shutil.which("cmake") is None:
        pytest.skip("no configured CMake build tree with the mofeas package files (build/dev or build/wheel)")
    prefix = tmp_path_factory.mktemp("prefix")
    subprocess.run(
        ["cmake", "--install", str(build), "--component", "dev", "--prefix", str(prefix)],
        check=True,
        capture_output=True,
        text=True,
    )
    assert (prefix / "lib" / "cmake" / "mofeas" / "mofeasConfig.cmake").is_file()
    assert (prefix / "lib" / "cmake" / "mofeas" / "mofeasConfigVersion.cmake").is_file()
    assert (prefix / "include" / "mofeas" / "cascade" / "cascade.hpp").is_file()
    return prefix


@pytest.fixture(scope="module")
def example(installed, tmp_path_factory):
    out = tmp_path_factory.mktemp("embed_build")
    # A clean environment: only the install prefix tells CMake where mofeas is.
    env = {k: v for k, v in os.environ.items() if k not in ("CMAKE_PREFIX_PATH", "mofeas_DIR")}
    gen = ["-G", "Ninja"] if shutil.which("ninja") else []
    for cmd in (
        [
            "cmake",
            "-S",
            str(REPO / "examples" / "embed_cascade"),
            "-B",
            str(out),
            *gen,
            "-DCMAKE_BUILD_TYPE=Release",
            f"-DCMAKE_PREFIX_PATH={installed}",
        ],
        ["cmake", "--build", str(out), "-j", "2"],
    ):
        r = subprocess.run(cmd, capture_output=True, text=True, env=env)
        assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    binary = out / "embed_cascade"
    assert binary.is_file()
    return binary


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    from toys.data import write_toy_shard
    from toys.models import export_untrained

    root = tmp_path_factory.mktemp("embed_data")
    model = export_untrained("nnet", root / "nnet.ts", seed=1)
    shard = write_toy_shard(root / "held_out.h5", scenes=2, seed=31, split="novel", grasps_per_object=5)
    return model, shard


def test_installed_example_and_python_twin_agree(example, inputs):
    model, shard = inputs
    args = [str(model), str(shard), "1", "both", "1"]
    r = subprocess.run([str(example), *args], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    cpp = json.loads(r.stdout.strip().splitlines()[-1])
    # The Python twin runs against the same installed mofeas as the tests (not the source tree, which has no
    # compiled extension).
    r = subprocess.run(
        [sys.executable, str(REPO / "examples" / "embed_cascade" / "embed_cascade.py"), *args],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    py = json.loads(r.stdout.strip().splitlines()[-1])
    assert cpp.pop("classifier_ms") > 0 and py.pop("classifier_ms") > 0
    for out in (cpp, py):  # the planner only spends time when the pre-filter leaves it a candidate
        assert (out.pop("planner_ms") > 0) == (out["planner_calls"] > 0)
    assert cpp == py
    assert cpp["family"] == "nnet" and cpp["scene"] == "000001" and cpp["candidates"] == 10
    assert cpp["planner_calls"] >= cpp["feasible_found"]
    assert (cpp["first_feasible_grasp"] >= 0) == (cpp["feasible_found"] == 1)


def test_installed_example_reports_bad_model_clearly(example, inputs, tmp_path):
    _, shard = inputs
    junk = tmp_path / "junk.ts"
    junk.write_bytes(b"\x00" * 64)
    r = subprocess.run([str(example), str(junk), str(shard)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 1
    assert "junk.ts: not a mofeas exported model" in r.stderr


def test_installed_example_runs_with_the_source_tree_hidden(example, inputs, tmp_path):
    """Issue 16, item 1: the example finds the Panda in the install prefix (share/mofeas/assets), not in the
    source tree, which is out of reach here (hidden_tree); libtorch comes from the user's torch, as for any
    application that links it (LD_LIBRARY_PATH on a bind mount of this venv's torch)."""
    import hidden_tree

    why_not = hidden_tree.available()
    if why_not:
        pytest.skip(f"the source tree cannot be hidden: {why_not}")
    model, shard = inputs
    args = [str(model), str(shard), "1", "both", "1"]
    seen = subprocess.run([str(example), *args], capture_output=True, text=True, timeout=300)
    assert seen.returncode == 0, seen.stderr
    (tmp_path / "empty").mkdir()
    (tmp_path / "torch").mkdir()
    env = {"PATH": "/usr/bin:/bin", "LD_LIBRARY_PATH": str(tmp_path / "torch" / "lib")}
    r = hidden_tree.run(
        [str(example), *args],
        tmp_path / "empty",
        {pathlib.Path(torch.__file__).resolve().parent: tmp_path / "torch"},
        env=env,
    )
    assert r.returncode == 0, r.stderr
    hidden_out, seen_out = (json.loads(x.stdout.strip().splitlines()[-1]) for x in (r, seen))
    for out in (hidden_out, seen_out):
        out.pop("classifier_ms")
        out.pop("planner_ms")
    assert hidden_out == seen_out
