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
