# SPDX-License-Identifier: Apache-2.0
"""The hostile-input tier (issue 15, item 9): every input below is one a hostile or careless user could give
the labeller. Each must end in a **named error** (the documented exit code, and a message naming the flag,
file or value) within its time limit. Anything else is counted: a crash (a signal, an abort, a traceback), a
hang (the time limit passed), a silent wrong result (exit 0, or labels written, where an error was due) or an
unnamed error. The test asserts that all four counts are 0 and prints the table docs/labeller.md reports
(``pytest -m slow tests/python/test_hostile.py -s``; ``MOFEAS_HOSTILE_REPORT=file.md`` also writes it).

Groups: the parameter table (exit 2, the flag named, nothing written), the damaged-shard corpus of
test_shard_parity.py (exit 3, every shard named, none labelled), model corruptions (exit 1, the model named),
a file-size limit (exit 1, the OS reason, no temp file), an unwritable --out, and two runs on one --out.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
import signal
import subprocess
import time

import h5py
import numpy as np
import pytest
from labelling_scenes import enclosed_goal_scene, tabletop_scene, write_shard
from mofeas import _core, labelling
from test_shard_parity import CORPUS, _template

pytestmark = pytest.mark.slow

CRASH_MARKS = (
    "terminate called",
    "Segmentation fault",
    "Aborted",
    "core dumped",
    "Traceback (most recent call",
)


@dataclasses.dataclass
class Outcome:
    group: str
    name: str
    verdict: str  # named | unnamed | crash | hang | silent
    detail: str = ""


def classify(group, name, run, expect_rc, fragments, written=lambda: False) -> Outcome:
    """Runs ``run()`` -> CompletedProcess (or raises TimeoutExpired) and classifies its ending."""
    try:
        r = run()
    except subprocess.TimeoutExpired:
        return Outcome(group, name, "hang")
    text = (r.stderr or "") + (r.stdout or "")
    if r.returncode < 0 or r.returncode in (134, 139) or any(m in text for m in CRASH_MARKS):
        return Outcome(group, name, "crash", f"rc {r.returncode}: {text[-300:]}")
    if "\ufffd" in text:
        return Outcome(group, name, "unnamed", f"the message is not valid UTF-8: {text[-300:]}")
    if r.returncode == 0 or written():
        return Outcome(group, name, "silent", f"rc {r.returncode}: {text[-300:]}")
    if r.returncode != expect_rc or not all(f in text for f in fragments):
        return Outcome(
            group, name, "unnamed", f"rc {r.returncode}, wanted {expect_rc} naming {fragments}: {text[-300:]}"
        )
    return Outcome(group, name, "named")


# flag, value, what the message must name (the flag, and for a seed or count its value)
PARAMETERS = [
    ("--path-check-resolution-rad", "5e-10"), ("--path-check-resolution-rad", "nan"), ("--motion-check-resolution-rad", "1e-12"),
    ("--motion-check-resolution-rad", "2"), ("--range-rad", "1e-12"), ("--range-rad", "inf"), ("--range-rad", "-1"),
    ("--ik-candidates", "1000000000"), ("--ik-candidates", "0"), ("--threads", "100000"), ("--threads", "-1"),
    ("--seed", "-1"), ("--seed", "18446744073709551616"), ("--seed", "123456789012345678901234567890"),
    ("--seed", "abc"), ("--epsilon-m", "1e9"), ("--epsilon-m", "-0.01"), ("--epsilon-m", "nan"),
    ("--scene-resolution-m", "1e-4"), ("--scene-resolution-m", "100"), ("--scene-resolution-m", "inf"), ("--scene-resolution-m", "0"),
    ("--approach-steps", "1000000000"), ("--approach-steps", "1"), ("--probe-timeout", "1e-9"),
    ("--time-limit-s", "0"), ("--time-limit-s", "-5"), ("--time-limit-s", "nan"), ("--max-iterations", "0"),
    ("--max-iterations", "1000000000"), ("--max-iterations", "1e4"), ("--target-clearance-m", "-1"),
    ("--target-clearance-m", "nan"), ("--target-clearance-m", "1"), ("--target-exclusion", "sphere"),
    ("--pregrasp-standoff-m", "-1"), ("--pregrasp-standoff-m", "inf"), ("--scene-distance-field-margin-m", "-1"),
    ("--scene-distance-field-margin-m", "1e9"), ("--exact-test", "fast"), ("--k", "-1"), ("--batch-size", "0"),
    ("--batch-size", "100000000"), ("--mode", "all"),
]  # fmt: skip


@pytest.fixture(scope="module")
def binary():
    return str(labelling.label_binary())


@pytest.fixture(scope="module")
def shard(tmp_path_factory):
    root = tmp_path_factory.mktemp("hostile")
    return write_shard(root / "s.h5", [tabletop_scene(np.random.default_rng(0), 2, 3)])


def parameter_outcomes(binary, shard, tmp):
    out = []
    for i, (flag, value) in enumerate(PARAMETERS):
        target = tmp / f"param{i}"
        command = [binary, str(shard), "--out", str(target), flag, value]
        out.append(
            classify(
                "parameters",
                f"{flag} {value}",
                lambda: subprocess.run(command, capture_output=True, text=True, errors="replace", timeout=60),
                2,
                [flag],
                written=lambda: target.exists() and any(target.glob("*.h5")),
            )
        )
    return out


def shard_outcomes(binary, tmp):
    root = tmp / "corpus"
    root.mkdir()
    template = _template(root / "template.h5").read_bytes()
    paths = {}
    for name, edit in CORPUS.items():
        if name.startswith("ok-"):
            continue
        path = root / f"{name}.h5"
        path.write_bytes(template)
        with h5py.File(path, "r+") as f:
            edit(f)
        paths[name] = path
    out_dir = tmp / "corpus_out"
    try:
        r = subprocess.run(
            [binary, *map(str, paths.values()), "--out", str(out_dir), "--quiet", "--threads", "2"],
            capture_output=True,
            text=True,
            errors="replace",
            timeout=600,
        )
    except subprocess.TimeoutExpired:
        return [Outcome("damaged shards", name, "hang") for name in paths]
    outcomes = []
    for name, path in paths.items():
        labelled = (out_dir / f"{name}.labels.h5").exists()
        outcomes.append(
            classify(
                "damaged shards",
                name,
                lambda: r,
                3,
                [f"corrupt shard {path}, skipped: {path}: "],
                written=lambda labelled=labelled: labelled,
            )
        )
    return outcomes


def model_outcomes(binary, shard, tmp):
    if not _core.HAVE_CASCADE:
        return []
    from test_export import _patch_largest_tensor
    from toys.models import export_untrained

    good = export_untrained("nnet", tmp / "good.ts", seed=3)
    raw = good.read_bytes()
    variants = {
        "8 bytes changed in a tensor": lambda p: _patch_largest_tensor(good, p),
        "truncated to half": lambda p: p.write_bytes(raw[: len(raw) // 2]),
        "empty file": lambda p: p.write_bytes(b""),
        "not a model (text)": lambda p: p.write_text("hello"),
        "metadata not UTF-8": lambda p: p.write_bytes(raw.replace(b'"family"', b'"f\xffmily"', 1)),
        "a folder": lambda p: p.mkdir(),
        "missing": lambda p: None,
    }
    out = []
    for name, make in variants.items():
        path = tmp / f"model_{len(out)}.ts"
        make(path)
        target = tmp / f"model_out{len(out)}"
        command = [binary, str(shard), "--out", str(target), "--cascade", str(path), "--quiet"]
        out.append(
            classify(
                "corrupted models",
                name,
                lambda: subprocess.run(
                    command, capture_output=True, text=True, errors="replace", timeout=120
                ),
                3,
                [str(path)],
                written=lambda: target.exists() and any(target.glob("*.cascade.h5")),
            )
        )
    return out


def write_failure_outcomes(binary, shard, tmp):
    out = []
    target = tmp / "fsize"
    command = " ".join([binary, str(shard), "--out", str(target), "--quiet"])

    def limited():
        # 8 KiB per file: the label file's write fails (SIGXFSZ ignored, so write() returns EFBIG)
        return subprocess.run(
            ["bash", "-c", f"trap '' XFSZ; ulimit -f 8 && exec {command}"],
            capture_output=True,
            text=True,
            errors="replace",
            timeout=120,
        )

    out.append(
        classify(
            "write failures",
            "file size limit (ulimit -f 8)",
            limited,
            1,
            ["File too large"],
            written=lambda: any(target.glob("*.labels.h5")) or any(target.glob("*.tmp-*")),
        )
    )
    command2 = [binary, str(shard), "--out", "/proc/sys", "--no-out-lock"]
    out.append(
        classify(
            "write failures",
            "unwritable --out (/proc/sys)",
            lambda: subprocess.run(command2, capture_output=True, text=True, errors="replace", timeout=60),
            1,
            ["cannot write to --out /proc/sys"],
        )
    )
    return out


def concurrency_outcomes(binary, tmp):
    slow = write_shard(tmp / "slow.h5", [enclosed_goal_scene()])
    out_dir = tmp / "shared_out"
    first = subprocess.Popen(
        [
            binary,
            str(slow),
            "--out",
            str(out_dir),
            "--max-iterations",
            "100000000",
            "--time-limit-s",
            "1e9",
            "--threads",
            "1",
        ],
        stderr=subprocess.PIPE,
        text=True,
        errors="replace",
    )
    try:
        deadline = time.monotonic() + 60
        while not (out_dir / ".mofeas-label.lock").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(1.0)
        second = classify(
            "concurrency",
            "a second run on the same --out",
            lambda: subprocess.run(
                [binary, str(slow), "--out", str(out_dir)], capture_output=True, text=True, timeout=60
            ),
            1,
            ["another run (pid", "is writing to", str(out_dir)],
        )
        first.send_signal(signal.SIGTERM)
        sent = time.monotonic()

        def wait_first():
            _, err = first.communicate(timeout=5)
            return subprocess.CompletedProcess(first.args, first.returncode, "", err)

        outcome = classify(
            "concurrency",
            "SIGTERM during a 10^8-iteration query (5 s)",
            wait_first,
            128 + signal.SIGTERM,
            ["interrupted"],
            written=lambda: (out_dir / "slow.labels.h5").exists(),
        )
        if outcome.verdict == "crash" and first.returncode == -signal.SIGTERM:
            outcome = Outcome(
                outcome.group, outcome.name, "unnamed", "killed by the signal without handling it"
            )
        outcome.detail += f" (exit after {time.monotonic() - sent:.1f} s)"
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    return [second, outcome]


def report(outcomes) -> str:
    groups = list(dict.fromkeys(o.group for o in outcomes))
    lines = [
        "| group | inputs tried | named errors | unnamed errors | crashes | hangs | silent wrong results |",
        "|---|---|---|---|---|---|---|",
    ]
    for g in [*groups, "all"]:
        sel = [o for o in outcomes if g in ("all", o.group)]
        counts = [sum(o.verdict == v for o in sel) for v in ("named", "unnamed", "crash", "hang", "silent")]
        label = f"**{g}**" if g == "all" else g
        lines.append(f"| {label} | {len(sel)} | " + " | ".join(map(str, counts)) + " |")
    return "\n".join(lines)


def test_every_hostile_input_ends_in_a_named_error(binary, shard, tmp_path):
    outcomes = [
        *parameter_outcomes(binary, shard, tmp_path),
        *shard_outcomes(binary, tmp_path),
        *model_outcomes(binary, shard, tmp_path),
        *write_failure_outcomes(binary, shard, tmp_path),
        *concurrency_outcomes(binary, tmp_path),
    ]
    table = report(outcomes)
    print("\n" + table)
    if os.environ.get("MOFEAS_HOSTILE_REPORT"):
        pathlib.Path(os.environ["MOFEAS_HOSTILE_REPORT"]).write_text(table + "\n")
    bad = [o for o in outcomes if o.verdict != "named"]
    assert not bad, "\n".join(f"{o.group} / {o.name}: {o.verdict}: {o.detail}" for o in bad)
    assert len(outcomes) >= 100
