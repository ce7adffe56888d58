# SPDX-License-Identifier: Apache-2.0
"""``--version`` on both command lines (issue 16, part), and one version everywhere: the package metadata
(pyproject.toml), ``mofeas.__version__`` and the C++ build (CMake's project version, compiled into
mofeas-label) must agree, so a release cannot bump one and not the others."""

from __future__ import annotations

import importlib.metadata
import subprocess
import sys

import mofeas
from mofeas import labelling


def test_one_version_on_both_command_lines():
    wanted = importlib.metadata.version("mofeas")
    assert mofeas.__version__ == wanted
    py = subprocess.run(
        [sys.executable, "-m", "mofeas.cli", "--version"], capture_output=True, text=True, check=False
    )
    assert py.returncode == 0, py.stderr
    assert py.stdout.strip() == f"mofeas {wanted}"
    cpp = subprocess.run(
        [str(labelling.label_binary()), "--version"], capture_output=True, text=True, check=False
    )
    assert cpp.returncode == 0, cpp.stderr
    assert cpp.stdout.strip() == f"mofeas-label {wanted}"
