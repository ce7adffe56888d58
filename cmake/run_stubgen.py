# SPDX-License-Identifier: Apache-2.0
"""Writes the type stub (.pyi) of a just-built ``mofeas._core`` with pybind11-stubgen (cpp/CMakeLists.txt runs it
after every build of the extension; the wheel installs the stub next to the module).

The module is imported from a throw-away package folder holding only ``mofeas/__init__.py`` (empty),
``mofeas/errors.py`` (the source's: the extension's exception classes derive from it) and a link to the built
file, so that ``mofeas._core`` is that file whatever else is installed, and the source package's ``__init__``
(which reads the installed distribution's version) does not run. ``--torch`` imports torch first, as users'
processes do, so that libtorch is loaded from the torch package.

Any error pybind11-stubgen reports (a C++ type or a default value without a Python name in a signature) fails
the build (``--exit-code``): name the argument (``py::arg``) or describe its default (``py::arg_v``) instead.
``--ignore-invalid-expressions REGEX`` passes one narrow exception on.
"""

from __future__ import annotations

import argparse
import pathlib
import shutil
import sys
import tempfile


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--module", required=True, type=pathlib.Path, help="the built _core*.so")
    parser.add_argument("--errors", required=True, type=pathlib.Path, help="python/mofeas/errors.py")
    parser.add_argument("--out", required=True, type=pathlib.Path, help="where to write _core.pyi")
    parser.add_argument("--torch", action="store_true", help="import torch before the module")
    parser.add_argument("--ignore-invalid-expressions", default=None, metavar="REGEX")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="mofeas-stubgen-") as tmp:
        package = pathlib.Path(tmp, "stage", "mofeas")
        package.mkdir(parents=True)
        (package / "__init__.py").write_text("")
        shutil.copyfile(args.errors, package / "errors.py")
        (package / args.module.name).symlink_to(args.module.resolve())
        sys.path.insert(0, str(package.parent))
        if args.torch:
            import torch  # noqa: F401  (libtorch's libraries, loaded the way users' processes load them)
        from pybind11_stubgen import main as stubgen

        argv = ["mofeas._core", "-o", str(pathlib.Path(tmp, "out")), "--exit-code"]
        if args.ignore_invalid_expressions:
            argv += ["--ignore-invalid-expressions", args.ignore_invalid_expressions]
        stubgen(argv)  # sys.exit(1) on an error
        stub = pathlib.Path(tmp, "out", "mofeas", "_core.pyi")
        if not stub.is_file():
            print(f"run_stubgen.py: pybind11-stubgen wrote no {stub.name} for {args.module}", file=sys.stderr)
            return 1
        args.out.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(stub, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
