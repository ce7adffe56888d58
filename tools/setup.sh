#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Idempotent set-up for mofeas on Debian 12: Debian packages, .venv, and the project build.
# A second run with nothing changed installs and rebuilds nothing.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

debs=(build-essential cmake ninja-build pkg-config python3-dev python3-venv
      libompl-dev libfcl-dev liboctomap-dev liburdfdom-dev libeigen3-dev libcli11-dev
      libhdf5-dev libssl-dev libgtest-dev libqhull-dev nlohmann-json3-dev libusb-1.0-0 libgl1 libgomp1
      libboost-serialization-dev libboost-filesystem-dev libboost-system-dev)
missing=()
for p in "${debs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "[setup] apt-get install ${missing[*]}"
  sudo_cmd=""; [ "$(id -u)" -ne 0 ] && sudo_cmd="sudo"
  $sudo_cmd apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq "${missing[@]}" >/dev/null
fi

py="${MOFEAS_PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  echo "[setup] creating .venv"
  "$py" -m venv .venv
fi
pip=(.venv/bin/python -m pip --disable-pip-version-check -q)
# This machine's pip config lists extra local indexes that do not all exist; drop those warnings only.
quiet() { "$@" 2> >(grep -v "is ignored: it is neither a file nor a directory" >&2); }

# The build's own requirements (torch: the C++ cascade links its libtorch); the rest comes with the project.
if ! .venv/bin/python -c "import torch, scikit_build_core, pybind11, pybind11_stubgen" 2>/dev/null; then
  echo "[setup] installing the build requirements (torch==2.13.0 CPU, scikit-build-core, pybind11, pybind11-stubgen)"
  quiet "${pip[@]}" install "torch==2.13.0" "scikit-build-core>=0.10" "pybind11>=2.12" numpy "pybind11-stubgen==3.0.0"
fi

# The project with its dependencies and the test and ray extras: rebuilt only when a tracked build input
# changes (the CMake build dir is kept, so a rebuild is incremental).
src_hash=$( (git ls-files -co --exclude-standard -- CMakeLists.txt cmake cpp python tests/cpp pyproject.toml 2>/dev/null \
            || find CMakeLists.txt cmake cpp python tests/cpp pyproject.toml -type f) | LC_ALL=C sort | xargs sha256sum | sha256sum | cut -c1-16)
if [ "$(cat .venv/.mofeas-build 2>/dev/null)" != "$src_hash" ] || ! .venv/bin/python -c "import mofeas._core" 2>/dev/null; then
  echo "[setup] building and installing mofeas with its test dependencies (incremental, build/wheel)"
  # -C ...TESTS=ON: this build also compiles the C++ tests that `make test` runs (wheels leave them out)
  quiet "${pip[@]}" install --no-build-isolation -C cmake.define.MOFEAS_BUILD_TESTS=ON ".[test,ray]"
  echo "$src_hash" > .venv/.mofeas-build
fi
echo "[setup] ready: $(.venv/bin/python -c 'import mofeas; print("mofeas", mofeas.__version__)')"
