# SPDX-License-Identifier: Apache-2.0
"""Issue 16, item 1: a wheel built once, installed into a throw-away venv, works there with the source tree and
the build venv out of reach (hidden_tree: the repository, `.venv` included, behind an empty directory).

The throw-away venv gets the wheel (pip --no-deps) and its dependencies as a user's venv would hold them: torch
in its site-packages (a link to a bind mount of the test venv's site-packages, the only directory of the build
side that stays reachable) and the rest on its path (a .pth file). So `mofeas-label` and the extension must find
libtorch relative to themselves ($ORIGIN), and the Panda in the installed package."""

from __future__ import annotations

import json
import pathlib
import subprocess
import sys
import zipfile

import hidden_tree
import pytest
import torch
from mofeas import _core

pytestmark = pytest.mark.slow  # builds and installs a wheel

REPO = hidden_tree.REPO

_why_not = hidden_tree.available()
if _why_not:
    pytest.skip(f"the source tree cannot be hidden: {_why_not}", allow_module_level=True)


@pytest.fixture(scope="module")
def env(tmp_path_factory):

    root = tmp_path_factory.mktemp("wheel_install")
    wheels = root / "wheels"
    # The build tree of `make test`'s install is kept (build/wheel), so an unchanged wheel build takes seconds.
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--disable-pip-version-check",
            "-q",
            "--no-build-isolation",
            "--no-deps",
            "-C",
            "cmake.define.MOFEAS_BUILD_TESTS=ON",
            str(REPO),
            "-w",
            str(wheels),
        ],
        capture_output=True,
        text=True,
        timeout=1800,
        check=False,
    )
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    (wheel,) = wheels.glob("mofeas-*.whl")
    venv = root / "venv"
    base = getattr(sys, "_base_executable", sys.executable)
    subprocess.run([base, "-m", "venv", "--without-pip", str(venv)], check=True)
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "--disable-pip-version-check",
            "-q",
            "--python",
            str(venv / "bin" / "python"),
            "install",
            "--no-deps",
            "--no-index",
            str(wheel),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    site = next((venv / "lib").glob("python3*/site-packages"))
    deps = root / "deps"  # mount point of the test venv's site-packages (the dependencies only are used)
    deps.mkdir()
    (site / "torch").symlink_to(deps / "torch")
    (site / "_mofeas_test_deps.pth").write_text(f"{deps}\n")
    (root / "empty").mkdir()

    from toys.data import write_toy_shard
    from toys.models import export_untrained

    data = root / "data"
    model = export_untrained("nnet", data / "nnet.ts", seed=1)
    shard = write_toy_shard(data / "toy.h5", scenes=2, seed=31, split="novel", grasps_per_object=4)
    clean = {"PATH": f"{venv / 'bin'}:/usr/bin:/bin", "HOME": str(root), "LANG": "C.UTF-8"}
    return {
        "root": root,
        "venv": venv,
        "site": site,
        "model": model,
        "shard": shard,
        "env": clean,
        "wheel": wheel,
        "keep": {pathlib.Path(torch.__file__).resolve().parents[1]: deps},
    }


def hidden(e, *cmd, **kw):
    return hidden_tree.run([str(c) for c in cmd], e["root"] / "empty", e["keep"], env=e["env"], **kw)


def test_the_source_tree_is_out_of_reach(env):
    r = hidden(env, "sh", "-c", f"ls -A {REPO} | wc -l; test -e {REPO}/.venv && echo venv || echo no-venv")
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["0", "no-venv"]


def test_the_wheel_ships_the_type_stub(env):
    names = set(zipfile.ZipFile(env["wheel"]).namelist())
    assert {"mofeas/_core.pyi", "mofeas/py.typed"} <= names, sorted(
        n for n in names if n.startswith("mofeas/_")
    )
    assert "class ScenePlanResult" in (env["site"] / "mofeas" / "_core.pyi").read_text()


def test_import_mofeas_uses_the_installed_package(env):
    # _core.RobotModel.panda() with no folder: the C++ lookup (the extension's own folder, not the interpreter's)
    code = (
        "import json, mofeas; from mofeas import _core; r = mofeas.load_panda(); c = _core.RobotModel.panda(); "
        "print(json.dumps({'file': mofeas.__file__, 'core': _core.__file__, 'assets': str(mofeas.asset_dir()), "
        "'dof': r.dof, 'cpp_dof': c.dof, 'cascade': _core.HAVE_CASCADE}))"
    )
    r = hidden(env, env["venv"] / "bin" / "python", "-c", code)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    for key in ("file", "core", "assets"):
        assert out[key].startswith(str(env["site"] / "mofeas")), (key, out[key])
    assert out["dof"] == out["cpp_dof"] == 7 and out["cascade"] == _core.HAVE_CASCADE


def test_mofeas_label_and_mofeas_label_command_label_the_same(env):
    bin_ = env["venv"] / "bin"
    r = hidden(env, bin_ / "mofeas-label", "--version")
    assert r.returncode == 0, r.stderr
    assert str(env["site"] / "mofeas") in r.stdout + r.stderr  # the assets it uses: the installed package's
    out1, out2 = env["root"] / "labels_bin", env["root"] / "labels_cli"
    r = hidden(env, bin_ / "mofeas-label", env["shard"], "--out", out1, "--threads", "1", "--quiet")
    assert r.returncode == 0, r.stderr
    r = hidden(env, bin_ / "mofeas", "label", env["shard"], "--out", out2, "--threads", "1", "--quiet")
    assert r.returncode == 0, r.stderr
    name = env["shard"].stem + ".labels.h5"
    assert (out1 / name).read_bytes() == (out2 / name).read_bytes()


@pytest.mark.skipif(not _core.HAVE_CASCADE, reason="built without libtorch: no cascade")
def test_eval_cascade_runs_from_the_installed_package(env):
    labels = env["root"] / "labels_cascade"
    bin_ = env["venv"] / "bin"
    r = hidden(env, bin_ / "mofeas-label", env["shard"], "--out", labels, "--threads", "1", "--quiet")
    assert r.returncode == 0, r.stderr
    out = env["root"] / "cascade"
    r = hidden(
        env,
        bin_ / "mofeas",
        "eval-cascade",
        "--models",
        env["model"],
        "--shards",
        env["shard"],
        "--labels",
        labels,
        "--out",
        out,
        "--no-live",
        timeout=600,
    )
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    results = json.loads((out / "results.json").read_text())
    assert results  # a report was written from the hidden-source run


def test_auditwheel_show_says_what_docs_packaging_says(env):
    """docs/packaging.md's `auditwheel show` figures are this wheel's: the platform tag it is consistent with and
    the manylinux tag its versioned symbols constrain it to (both read from the doc, not hard-coded here)."""
    import re

    import auditwheel  # noqa: F401  (a declared dependency)

    doc = (REPO / "docs" / "packaging.md").read_text()
    consistent = re.search(r"consistent with\s+the platform tag `([\w.]+)`", doc).group(1)
    constrained = re.search(r"constrain the platform tag to (manylinux_\d+_\d+_\w+)", doc).group(1)
    r = subprocess.run(
        [sys.executable, "-m", "auditwheel", "show", str(env["wheel"])],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    text = " ".join(r.stdout.split())
    assert f'consistent with the following platform tag: "{consistent}"' in text, text[:600]
    assert f'constrains the platform tag to "{constrained}"' in text, text[-1500:]
