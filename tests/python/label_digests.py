# SPDX-License-Identifier: Apache-2.0
"""Label digests of the committed regression shards (tests/python/data/regression), for
test_label_regression.py. Run as a script to label the shards with the installed `mofeas-label` and print
the digests as JSON:

    .venv/bin/python tests/python/label_digests.py > tests/python/data/regression/label_digests.json

Rewrite the JSON only for a change that is meant to move labels, with `mofeas audit` figures before and after
(docs/audit.md): the test exists so that a refactor cannot move one silently."""

from __future__ import annotations

import hashlib
import json
import pathlib
import shutil
import subprocess
import sys
import tempfile

import numpy as np

DATA = pathlib.Path(__file__).resolve().parent / "data" / "regression"
#: rule -> extra mofeas-label flags; every run uses seed 0 and the labeller's defaults otherwise
RULES = {"jaw": [], "ball": ["--target-exclusion", "ball"]}
#: every label column but the timings (which live in the timings file and are not compared)
COLUMNS = (
    "feasible",
    "failure_stage",
    "iterations",
    "seed",
    "cause_class",
    "cause_link",
    "cause_object",
    "cause_step",
    "cause_q",
)


def label(out: pathlib.Path, rule: str, threads: int = 2) -> list[pathlib.Path]:
    exe = shutil.which("mofeas-label", path=str(pathlib.Path(sys.executable).parent)) or "mofeas-label"
    shards = sorted(DATA.glob("*.h5"))
    cmd = [exe, *map(str, shards), "--out", str(out), "--threads", str(threads), "--seed", "0", "--quiet"]
    subprocess.run(cmd + RULES[rule], check=True, capture_output=True, text=True, timeout=900)
    return sorted(out.glob("*.labels.h5"))


def digests(label_files: list[pathlib.Path]) -> dict:
    """Per label file, per scene: the stage counts and a sha256 of every label column (dtype, shape, bytes)."""
    from mofeas import io

    out = {}
    for path in label_files:
        lf = io.read_labels(path, timings=False)
        scenes = {}
        for key, sc in sorted(lf.scenes.items()):
            entry = {"stages": np.bincount(sc.failure_stage, minlength=len(io.FAILURE_STAGES)).tolist()}
            for name in COLUMNS:
                a = np.ascontiguousarray(getattr(sc, name))
                h = hashlib.sha256(f"{a.dtype.str}{a.shape}".encode())
                h.update(a.tobytes())
                entry[name] = h.hexdigest()
            scenes[key] = entry
        out[path.name] = {"link_names": list(lf.link_names), "scenes": scenes}
    return out


def main() -> int:
    result = {}
    for rule in RULES:
        with tempfile.TemporaryDirectory() as tmp:
            result[rule] = digests(label(pathlib.Path(tmp), rule))
    print(json.dumps(result, indent=1, sort_keys=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
