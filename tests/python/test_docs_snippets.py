# SPDX-License-Identifier: Apache-2.0
"""Issue 16, item 6: every Python block of docs/*.md runs as written. The README's runs alone
(test_docs.py); these need data, so they run in a folder holding what they name (a synthetic Novel shard
`data/novel/scene_0160.h5` and its labels in `labels/`, the same scene as `shard0.h5`, an exported model
`graspfc_nnet.ts`) with their free variables bound to that scene (`points`, `object_ids`, `grasps`,
`base_pose`, `table_plane`; `points_base`, `segmentation`, `grasps_base` for one target, in the base frame)."""

from __future__ import annotations

import pathlib
import re
import shutil
import subprocess
import sys

import pytest
from mofeas import labelling

pytestmark = pytest.mark.slow  # runs every docs block end to end

REPO = pathlib.Path(__file__).resolve().parents[2]
BLOCKS = [
    (doc.name, i, body)
    for doc in sorted((REPO / "docs").glob("*.md"))
    for i, body in enumerate(re.findall(r"```python\n(.*?)```", doc.read_text(), re.S))
]

PREAMBLE = """
import h5py, numpy as np
with h5py.File("shard0.h5", "r") as f:
    g = f["scenes"][sorted(f["scenes"])[0]]
    points, object_ids, grasps = g["points"][()], g["object_ids"][()], g["grasps"][()]
    base_pose, table_plane = g["robot_base_pose"][()], g["table_plane"][()]
inv = np.linalg.inv(base_pose)
points_base = points @ inv[:3, :3].T + inv[:3, 3]
target = grasps[0, 16]
segmentation = np.where(object_ids == target, 1, np.where(object_ids >= 0, 2, 0)).astype(np.int64)
grasps_base = grasps[grasps[:, 16] == target].copy()
R = grasps_base[:, 4:13].reshape(-1, 3, 3)
grasps_base[:, 4:13] = (inv[:3, :3] @ R).reshape(-1, 9)
grasps_base[:, 13:16] = grasps_base[:, 13:16] @ inv[:3, :3].T + inv[:3, 3]
"""


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    root = tmp_path_factory.mktemp("docs_snippets")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "mofeas.cli",
            "synth",
            "--split",
            "novel",
            "--preset",
            "small",
            "--scenes",
            "1",
            "--seed",
            "3",
            "--out",
            str(root / "data"),
            "--workers",
            "1",
            "--no-progress",
        ],
        check=True,
        capture_output=True,
    )
    (shard,) = (root / "data" / "novel").glob("*.h5")
    shard = shard.rename(shard.with_name("scene_0160.h5"))
    shutil.copy(shard, root / "shard0.h5")
    subprocess.run(
        [
            str(labelling.label_binary()),
            str(shard),
            str(root / "shard0.h5"),
            "--out",
            str(root / "labels"),
            "--threads",
            "1",
            "--quiet",
        ],
        check=True,
        capture_output=True,
    )
    from mofeas import _core

    if _core.HAVE_CASCADE:
        from toys.models import export_untrained

        export_untrained("nnet", root / "graspfc_nnet.ts", seed=1)
    return root


def test_the_docs_have_python_blocks():
    assert {name for name, _, _ in BLOCKS} >= {"audit.md", "cascade.md", "labeller.md"}


@pytest.mark.parametrize("name,index,body", BLOCKS, ids=[f"{n}-{i}" for n, i, _ in BLOCKS])
def test_docs_python_block_runs_as_written(name, index, body, folder):
    from mofeas import _core

    if "Cascade(" in body and not _core.HAVE_CASCADE:
        pytest.skip("this build has no cascade")
    r = subprocess.run(
        [sys.executable, "-c", PREAMBLE + body], capture_output=True, text=True, timeout=600, cwd=folder
    )
    assert r.returncode == 0, f"docs/{name}, Python block {index}:\n{r.stderr[-3000:]}"
