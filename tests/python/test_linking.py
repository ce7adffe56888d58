# SPDX-License-Identifier: Apache-2.0
"""RUNPATHs of what links libtorch: the installed extension finds torch next to it ($ORIGIN/../torch/lib),
the binaries find this torch's lib folder, and no entry is empty (an empty entry means the current
directory) or one of torch's stray MKL folders."""

from __future__ import annotations

import pathlib
import re
import shutil
import subprocess

import pytest
from mofeas import _core
from mofeas import cascade as mc
from mofeas.labelling import label_binary

if not mc.HAVE_CASCADE:
    pytest.skip("mofeas._core was built without libtorch: nothing links torch", allow_module_level=True)
if shutil.which("readelf") is None:
    pytest.skip("readelf (binutils) is not on PATH", allow_module_level=True)


def runpath(path: pathlib.Path) -> list[str]:
    out = subprocess.run(["readelf", "-d", str(path)], capture_output=True, text=True, check=True).stdout
    m = re.search(r"\((?:RUNPATH|RPATH)\)\s+Library r(?:un)?path: \[(.*)\]", out)
    assert m, f"{path} has no RUNPATH"
    return m.group(1).split(":")


def stray(entry: str) -> bool:
    """torch's MKL link folders under an unset MKL root: /lib/intel64, /lib/intel64_win, /lib/win-x64."""
    return entry in ("/lib/intel64", "/lib/intel64_win", "/lib/win-x64")


def torch_lib() -> pathlib.Path:
    import torch

    return pathlib.Path(torch.__file__).resolve().parent / "lib"


def test_extension_finds_torch_next_to_it():
    entries = runpath(pathlib.Path(_core.__file__))
    assert entries[0] == "$ORIGIN/../torch/lib"
    assert all(entries) and not any(stray(e) for e in entries), entries
    here = pathlib.Path(_core.__file__).resolve().parent
    assert (here.parent / "torch" / "lib").resolve() == torch_lib()  # the $ORIGIN entry resolves to torch


def test_label_binary_finds_this_torch():
    binary = pathlib.Path(_core.__file__).resolve().parent / "mofeas-label"
    binary = binary if binary.is_file() else label_binary()
    entries = runpath(binary)
    assert all(entries) and not any(stray(e) for e in entries), entries
    assert any(pathlib.Path(e).resolve() == torch_lib() for e in entries if not e.startswith("$")), entries
    ldd = subprocess.run(["ldd", str(binary)], capture_output=True, text=True).stdout
    assert "not found" not in ldd, ldd


def test_the_installed_labeller_runs_from_any_environment(tmp_path):
    """Issue 16, item 1: an installed mofeas-label finds torch's libraries and the Panda relative to itself.
    A copy of it in another environment's bin/, with that environment's site-packages holding torch (a link to
    this torch) and mofeas's assets (a copy), loads libtorch and the robot from there, not from the
    environment that built it, and labels a shard."""
    import os
    import sys
    import sysconfig

    import numpy as np

    sys.path.insert(0, str(pathlib.Path(__file__).parent))
    import mofeas
    from labelling_scenes import tabletop_scene, write_shard

    installed = label_binary()
    rel = os.path.relpath(sysconfig.get_path("platlib"), sysconfig.get_path("scripts"))
    assert runpath(installed)[0] == f"$ORIGIN/{rel}/torch/lib", runpath(installed)
    env = tmp_path / "other-env"
    site = (env / "bin" / rel).resolve()
    (env / "bin").mkdir(parents=True)
    (site / "mofeas").mkdir(parents=True)
    shutil.copy2(installed, env / "bin" / "mofeas-label")
    (site / "torch").symlink_to(torch_lib().parent)
    shutil.copytree(mofeas.asset_dir().parent, site / "mofeas" / "assets")
    clean = {k: v for k, v in os.environ.items() if k not in ("MOFEAS_ASSET_DIR", "LD_LIBRARY_PATH")}
    r = subprocess.run(
        [str(env / "bin" / "mofeas-label"), "--version"],
        capture_output=True,
        text=True,
        env={**clean, "LD_DEBUG": "libs"},
        timeout=120,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert f"(Panda assets: {site / 'mofeas' / 'assets'})" in r.stdout, r.stdout
    loaded = [line for line in r.stderr.splitlines() if "calling init:" in line and "libtorch_cpu.so" in line]
    assert loaded and str(env / "bin") in loaded[0], loaded  # via $ORIGIN, not the build's absolute entry
    shard = write_shard(tmp_path / "s.h5", [tabletop_scene(np.random.default_rng(0), 2, 2)])
    run = subprocess.run(
        [str(env / "bin" / "mofeas-label"), str(shard), "--out", str(tmp_path / "out"), "--quiet"],
        capture_output=True,
        text=True,
        env=clean,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "out" / "s.labels.h5").exists()


def test_one_asset_variable_with_one_meaning(tmp_path):
    """MOFEAS_ASSET_DIR and --asset-dir both name the folder holding panda_description/; a panda_description
    folder itself is refused with what to pass instead."""
    import os

    import mofeas

    parent = mofeas.asset_dir().parent
    ok = subprocess.run(
        [str(label_binary()), "--version"],
        capture_output=True,
        text=True,
        env={**os.environ, "MOFEAS_ASSET_DIR": str(parent)},
    )
    assert f"(Panda assets: {parent})" in ok.stdout
    wrong = subprocess.run(
        [
            str(label_binary()),
            str(tmp_path / "none.h5"),
            "--out",
            str(tmp_path / "o"),
            "--asset-dir",
            str(mofeas.asset_dir()),
        ],
        capture_output=True,
        text=True,
    )
    assert (
        wrong.returncode == 2
        and "holds no panda_description/ folder (it is one: pass its parent" in wrong.stderr
    )
    bad_env = subprocess.run(
        [str(label_binary()), str(tmp_path / "none.h5"), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        env={**os.environ, "MOFEAS_ASSET_DIR": str(mofeas.asset_dir())},
    )
    assert bad_env.returncode == 1 and "it is one: set it to its parent" in bad_env.stderr
