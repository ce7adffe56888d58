# SPDX-License-Identifier: Apache-2.0
"""Runs a command as if the source tree were gone: in a private mount namespace (`unshare -m`), an empty
directory is bind-mounted over the repository, so neither the sources, the build trees nor the build venv
(`.venv`) can be reached. Directories the command may still use (the dependencies a user's venv would hold)
are bind-mounted first onto mount points outside the repository. The host's mounts are not touched."""

from __future__ import annotations

import os
import pathlib
import shutil
import subprocess

REPO = pathlib.Path(__file__).resolve().parents[2]

_SCRIPT = """set -e
mount --make-rprivate /
while [ "$1" != "--" ]; do mount --bind "$1" "$2"; shift 2; done
shift
exec "$@"
"""


def available() -> str | None:
    """None when a mount namespace can be made here, else why not (the tests that need one skip)."""
    if shutil.which("unshare") is None:
        return "no unshare(1)"
    r = subprocess.run(
        ["unshare", "-m", "sh", "-c", "mount --make-rprivate / && true"],
        capture_output=True,
        text=True,
        check=False,
    )
    if r.returncode != 0:
        return f"cannot make a mount namespace here ({r.stderr.strip() or r.returncode}): needs root or CAP_SYS_ADMIN"
    return None


def run(
    cmd: list[str],
    empty: pathlib.Path,
    keep: dict[pathlib.Path, pathlib.Path] | None = None,
    env: dict[str, str] | None = None,
    timeout: float = 300,
) -> subprocess.CompletedProcess:
    """Runs `cmd` with REPO hidden behind the empty directory `empty`; `keep` maps each directory to reach to its
    mount point (an existing empty directory outside REPO). Returns the completed process (text output)."""
    binds: list[str] = []
    for source, mount_point in (keep or {}).items():
        binds += [str(source), str(mount_point)]
    binds += [str(empty), str(REPO)]
    return subprocess.run(
        ["unshare", "-m", "sh", "-c", _SCRIPT, "sh", *binds, "--", *cmd],
        capture_output=True,
        text=True,
        env=env if env is not None else dict(os.environ),
        timeout=timeout,
        check=False,
    )
