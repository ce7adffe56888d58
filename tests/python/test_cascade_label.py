# SPDX-License-Identifier: Apache-2.0
"""`mofeas-label --cascade`: the cascade file's verdicts equal the plain labeller's for the same seeds,
order and drop rules hold per mode, a shard with an invalid grasp is refused by name, and a rerun with the
same model/settings resumes (skips) while another mode or model redoes the shard."""

from __future__ import annotations

import pathlib
import subprocess

import h5py
import numpy as np
import pytest
import torch  # noqa: F401  (a declared dependency)
from mofeas import _core, io
from mofeas import cascade as mc

if not mc.HAVE_CASCADE:
    pytest.skip("mofeas._core was built without libtorch: no --cascade to test", allow_module_level=True)

import mofeas
from mofeas.labelling import label_binary
from toys.data import write_toy_shard
from toys.models import export_untrained


def cascade_binary() -> pathlib.Path:
    """The mofeas-label built next to this mofeas._core (the same build), else the usual search."""
    here = pathlib.Path(_core.__file__).resolve().parent / "mofeas-label"
    binary = here if here.is_file() else label_binary()
    help_text = subprocess.run([str(binary), "--help"], capture_output=True, text=True).stdout
    if "--cascade" not in help_text:
        pytest.skip(f"{binary} predates --cascade (rebuild it)")
    return binary


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("cascade_label")
    shard = write_toy_shard(
        root / "novel.h5", scenes=2, seed=51, split="novel", grasps_per_object=4, reachable_grasps=2
    )
    model = export_untrained("nnet", root / "nnet.ts", seed=7)
    return root, shard, model


def run(binary, shard, out, model, mode, k, tau=None):
    cmd = [
        str(binary),
        str(shard),
        "--out",
        str(out),
        "--cascade",
        str(model),
        "--mode",
        mode,
        "--k",
        str(k),
        "--threads",
        "2",
        "--max-iterations",
        "300",
        "--seed",
        "3",
        "--quiet",
    ]
    if tau is not None:
        cmd += ["--threshold", str(tau)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600)


def read(path):
    with h5py.File(path, "r") as f:
        assert f.attrs["format"] in ("mofeas-cascade", b"mofeas-cascade") and int(f.attrs["complete"]) == 1
        return {k: {n: f["scenes"][k][n][()] for n in f["scenes"][k]} for k in sorted(f["scenes"])}


def test_cascade_file_matches_the_labeller_and_the_mode(setup):
    root, shard, model = setup
    binary = cascade_binary()
    r = run(binary, shard, root / "rank", model, "rank", 0)
    assert r.returncode == 0, r.stderr
    out = read(root / "rank" / "novel.cascade.h5")
    settings = mofeas.LabelSettings()
    settings.planner.max_iterations = 300
    with h5py.File(shard, "r") as f:
        for key, sc in out.items():
            g = f["scenes"][key]
            ref = mofeas.label(
                g["points"][()],
                g["object_ids"][()],
                g["grasps"][()],
                g["robot_base_pose"][()],
                table_plane=g["table_plane"][()],
                seed=3,
                shard_name=shard.name,
                scene_key=key,
                settings=settings,
            )
            valid = ref.failure_stage != io.FAILURE_STAGES.index("invalid_input")
            # rank with k = 0 verifies every valid grasp: verdicts equal the plain labeller's.
            assert sc["verified"].all()
            np.testing.assert_array_equal(sc["feasible"], ref.feasible.astype(np.uint8))
            np.testing.assert_array_equal(sc["failure_stage"], ref.failure_stage)
            np.testing.assert_array_equal(sc["seed"], ref.seed)
            # Verification order is decreasing logit; invalid grasps have no logit and no rank.
            assert np.isnan(sc["logit"][~valid]).all() and (sc["rank"][~valid] == -1).all()
            order = np.argsort(sc["rank"][valid])
            assert np.all(np.diff(sc["logit"][valid][order]) <= 0)
            assert sorted(sc["rank"][valid]) == list(range(valid.sum()))


def test_a_shard_with_an_invalid_grasp_is_refused_by_name(setup, tmp_path):
    """A NaN grasp row breaks the shard schema: the cascade labeller refuses the shard (exit 3) with the
    schema's message, as the plain labeller and mofeas.io.read_shard do (one check), and writes nothing."""
    root, shard, model = setup
    bad = tmp_path / "bad.h5"
    bad.write_bytes(shard.read_bytes())
    with h5py.File(bad, "r+") as f:
        g = f["scenes/000001/grasps"]
        rows = g[()]
        rows[3, 13] = np.nan
        g[...] = rows
    r = run(cascade_binary(), bad, tmp_path / "out", model, "rank", 0)
    assert r.returncode == 3, r.stderr
    assert f"{bad}: /scenes/000001/grasps: non-finite value nan at index (3, 13)" in r.stderr
    assert not list((tmp_path / "out").glob("*.cascade.h5"))


def test_both_mode_drops_below_tau_and_stops_at_k(setup):
    root, shard, model = setup
    binary = cascade_binary()
    full = read_after(binary, shard, root / "full", model, "rank", 0)
    logits = np.concatenate([s["logit"] for s in full.values()])
    feasible_logits = np.concatenate([s["logit"][s["feasible"] == 1] for s in full.values()])
    assert feasible_logits.size, "the fixture's reachable cube must give feasible grasps"
    # tau at the best-scored feasible grasp: it is kept, everything scored below it is dropped
    tau = float(feasible_logits.max())
    assert (logits[~np.isnan(logits)] < tau).any()
    prefilter = read_after(binary, shard, root / "prefilter", model, "prefilter", 0, tau)
    for key, sc in prefilter.items():
        valid = ~np.isnan(sc["logit"])
        kept = valid & (sc["logit"] >= tau)
        # prefilter keeps the input order (no ranking) and verifies exactly the grasps at or above tau
        assert (sc["verified"][kept] == 1).all() and (sc["verified"][valid & ~kept] == 0).all()
        assert list(np.flatnonzero(kept)[np.argsort(sc["rank"][kept])]) == list(np.flatnonzero(kept))
        np.testing.assert_array_equal(sc["feasible"][kept], full[key]["feasible"][kept])
    both = read_after(binary, shard, root / "both", model, "both", 1, tau)
    stopped_early = 0
    for key, sc in both.items():
        valid = ~np.isnan(sc["logit"])
        np.testing.assert_allclose(sc["logit"][valid], full[key]["logit"][valid], rtol=0, atol=1e-6)
        ranked = sc["rank"] >= 0
        assert np.all(sc["logit"][ranked] >= tau)
        assert ranked.sum() <= (sc["logit"][valid] >= tau).sum()
        # Stops at the first feasible: at most one feasible among the ranked, and it is the last call.
        feas = sc["feasible"][ranked].astype(bool)
        assert feas.sum() <= 1
        if feas.any():
            assert sc["rank"][ranked][feas][0] == ranked.sum() - 1
            stopped_early += 1
        # Unverified rows carry no verdict.
        unverified = sc["verified"] == 0
        assert (sc["feasible"][unverified] == 0).all() and (sc["rank"][unverified] == -1).all()
    assert stopped_early > 0, "no scene found a feasible grasp above tau: the stop-at-k check proved nothing"


def read_after(binary, shard, out, model, mode, k, tau=None):
    r = run(binary, shard, out, model, mode, k, tau)
    assert r.returncode == 0, r.stderr
    return read(out / "novel.cascade.h5")


def test_resume_skips_matching_files_and_redoes_changed_runs(setup):
    root, shard, model = setup
    binary = cascade_binary()
    out = root / "resume"
    assert run(binary, shard, out, model, "both", 1).returncode == 0
    before = (out / "novel.cascade.h5").stat().st_mtime_ns
    again = run(binary, shard, out, model, "both", 1)
    assert again.returncode == 0 and "1 already done" in again.stderr
    assert (out / "novel.cascade.h5").stat().st_mtime_ns == before
    other = export_untrained("nnet", root / "other.ts", seed=8)
    redo = run(binary, shard, out, other, "both", 1)
    assert redo.returncode == 0 and "1 labelled" in redo.stderr
    # another mode is another run too
    mode = run(binary, shard, out, other, "rank", 1)
    assert mode.returncode == 0 and "1 labelled" in mode.stderr
    assert read(out / "novel.cascade.h5")["000000"]["verified"].sum() >= 1
    assert not list(out.glob("*.tmp-*"))


def test_bad_model_fails_clearly(setup, tmp_path):
    root, shard, _ = setup
    binary = cascade_binary()
    junk = tmp_path / "junk.ts"
    junk.write_bytes(b"nope")
    r = run(binary, shard, tmp_path / "o", junk, "both", 1)
    assert r.returncode == 3 and "junk.ts: not a mofeas exported model" in r.stderr
    r = run(binary, shard, tmp_path / "o", tmp_path / "missing.ts", "both", 1)
    assert r.returncode == 3 and "no such exported model file" in r.stderr
