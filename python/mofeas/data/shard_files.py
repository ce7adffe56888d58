# SPDX-License-Identifier: Apache-2.0
"""Finding shard files on disk (shared by the stats, show and subset commands)."""

from __future__ import annotations

import pathlib

from mofeas.io import shards


def find_shards(paths) -> list[pathlib.Path]:
    """Shard files among ``paths`` (files, or folders searched recursively), label/timing files excluded."""
    out: list[pathlib.Path] = []
    for p in map(pathlib.Path, paths):
        if p.is_dir():
            out += sorted(
                q
                for q in p.rglob("*.h5")
                if not q.name.endswith((".labels.h5", ".timings.h5"))
                and not q.name.startswith(".")
                and _is_shard(q)
            )
        elif p.is_file():
            out.append(p)
        else:
            raise FileNotFoundError(f"{p}: no such file or folder")
    return out


def _is_shard(path: pathlib.Path) -> bool:
    """Whether a file found while scanning a folder declares itself a shard (subset files etc. are skipped)."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            fmt = f.attrs.get("format")
    except OSError:
        return True  # let the reader report the broken file
    fmt = fmt.decode() if isinstance(fmt, bytes) else fmt
    return fmt == shards.SHARD_FORMAT
