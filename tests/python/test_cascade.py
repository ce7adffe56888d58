# SPDX-License-Identifier: Apache-2.0
"""The C++ cascade: Python/C++ score parity for every family, metadata checks, bad inputs, candidate
ordering per mode, and find_feasible against the plain labeller on the same grasps and seeds."""

from __future__ import annotations

import json
import zipfile

import mofeas
import numpy as np
import pytest
import torch
from labelling_scenes import reachable_toy_scene, small_label_settings
from mofeas import cascade as mc

if not mc.HAVE_CASCADE:
    pytest.skip(
        "mofeas._core was built without libtorch (MOFEAS_WITH_TORCH=OFF): the C++ cascade is not tested",
        allow_module_level=True,
    )

from mofeas.models.dataset import grasp_segmentation, table_to_base
from mofeas.models.export import INPUT_SPEC, METADATA_FILE, quiet_jit
from toys.models import base_frame_inputs, export_untrained, load_scripted


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    root = tmp_path_factory.mktemp("cascade_models")
    out = {f: export_untrained(f, root / f"{f}.ts", seed=3) for f in ("nnet", "conv3d", "ptx")}
    out["ptx_canon"] = export_untrained("ptx", root / "ptx_canon.ts", seed=4, canonicalize=True)
    return out


@pytest.mark.slow  # TorchScript round trips of every family, ptx included
@pytest.mark.parametrize("family", ["nnet", "conv3d", "ptx", "ptx_canon"])
@pytest.mark.parametrize("amortize,native", [(True, True), (True, False), (False, False)])
def test_cpp_scores_equal_python_scores(models, family, amortize, native):
    path = models[family]
    module = load_scripted(path)
    cascade = mc.Cascade(path, batch_size=3, amortize_scene=amortize, native_sampling=native)
    assert cascade.info.family == family.split("_")[0]
    assert cascade.info.amortized
    assert cascade.info.sample_points == module.preprocessor.num_points
    for seed, b in [(0, 7), (1, 1), (2, 4)]:
        points, seg, grasps = base_frame_inputs(seed, b)
        with torch.no_grad():
            expected = module(
                torch.from_numpy(points), torch.from_numpy(seg), torch.from_numpy(grasps)
            ).numpy()
        got = cascade.score(points, seg, grasps)
        assert got.shape == (b,) and got.dtype == np.float32
        # The logits must vary with the grasp, or parity would prove little.
        assert b == 1 or np.ptp(expected) > 1e-4
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-5)


def test_python_encode_then_score_equals_forward(models):
    """The exported module's amortised methods give forward()'s logits (the path C++ takes)."""
    for family in ("nnet", "conv3d", "ptx_canon"):
        module = load_scripted(models[family])
        points, seg, grasps = map(torch.from_numpy, base_frame_inputs(5, 6))
        with torch.no_grad():
            enc = module.encode_scene(points, seg)
            parts = torch.cat([module.score_encoded(enc, grasps[:4]), module.score_encoded(enc, grasps[4:])])
            torch.testing.assert_close(parts, module(points, seg, grasps), atol=1e-5, rtol=0)


def test_input_spec_matches_python():
    assert json.loads(mofeas._core.cascade_input_spec_json()) == json.loads(json.dumps(INPUT_SPEC))


@pytest.mark.slow  # TorchScript round trips of every family, ptx included
@pytest.mark.parametrize("family", ["nnet", "conv3d", "ptx", "ptx_canon"])
def test_score_scene_maps_table_frame_like_the_training_data(models, family):
    """score_scene (table frame, object ids, grouped by target) == Python on dataset.table_to_base inputs.

    With two target objects this also checks the shared point sampling (FPS once per scene, reused for each
    target through encode_scene_indexed) against Python's per-target forward, which samples every time."""
    points, seg, grasps = base_frame_inputs(6, 5)
    base = np.eye(4)
    yaw = 0.4
    base[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]]
    base[:3, 3] = [-0.4, 0.1, 0.0]
    # Base-frame toy scene -> table frame; object ids: table -1, target 7, distractor 3.
    pts_t = (points.astype(np.float64) @ base[:3, :3].T + base[:3, 3]).astype(np.float32)
    ids = np.where(seg == 0, -1, np.where(seg == 1, 7, 3)).astype(np.int32)
    g_t = grasps.astype(np.float64).copy()
    g_t[:, 4:13] = np.einsum("ij,njk->nik", base[:3, :3], grasps[:, 4:13].reshape(-1, 3, 3)).reshape(-1, 9)
    g_t[:, 13:16] = grasps[:, 13:16] @ base[:3, :3].T + base[:3, 3]
    # Two grasps on the distractor (object 3) to exercise grouping by target.
    g_t[[1, 3], 16] = 3
    g_t = g_t.astype(np.float32)
    module = load_scripted(models[family])
    cascade = mc.Cascade(models[family])
    assert cascade.info.shared_sampling
    got = cascade.score_scene(pts_t, ids, g_t, base)
    p_b, g_b = table_to_base(pts_t, g_t, base)
    expected = np.zeros(len(g_t), np.float32)
    for obj in (7, 3):
        sel = g_t[:, 16] == obj
        s = grasp_segmentation(torch.from_numpy(ids.astype(np.int64)), obj)
        with torch.no_grad():
            expected[sel] = module(torch.from_numpy(p_b), s, torch.from_numpy(g_b[sel])).numpy()
    assert np.ptp(expected) > 1e-4
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-5)
    unshared = mc.Cascade(models[family], amortize_scene=False).score_scene(pts_t, ids, g_t, base)
    np.testing.assert_allclose(got, unshared, rtol=0, atol=1e-5)


def test_encode_scene_indexed_checks_its_index(models):
    module = load_scripted(models["nnet"])
    points, seg, grasps = map(torch.from_numpy, base_frame_inputs(5, 3))
    idx = module.sample_points(points)
    with torch.no_grad():
        torch.testing.assert_close(
            module.score_encoded(module.encode_scene_indexed(points, seg, idx), grasps),
            module(points, seg, grasps),
        )
    with pytest.raises(Exception, match="fps_index out of range"):
        module.encode_scene_indexed(points, seg, idx + points.shape[0])
    with pytest.raises(Exception, match="fps_index must have shape"):
        module.encode_scene_indexed(points, seg, idx[:-1])


# ------------------------------------------------------------------------------------------------ bad input


def test_missing_truncated_and_foreign_files_fail_clearly(models, tmp_path):
    with pytest.raises(mofeas.FileFormatError, match="no such exported model file"):
        mc.Cascade(tmp_path / "missing.ts")
    data = models["nnet"].read_bytes()
    (tmp_path / "trunc.ts").write_bytes(data[: len(data) // 2])
    with pytest.raises(mofeas.FileFormatError, match="not a readable TorchScript archive"):
        mc.Cascade(tmp_path / "trunc.ts")
    (tmp_path / "junk.ts").write_bytes(b"not a zip at all")
    with pytest.raises(mofeas.FileFormatError, match="not a mofeas exported model"):
        mc.Cascade(tmp_path / "junk.ts")

    class Plain(torch.nn.Module):
        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return x * 2

    with quiet_jit():
        torch.jit.save(torch.jit.script(Plain()), str(tmp_path / "plain.ts"))
    with pytest.raises(mofeas.FileFormatError, match="without mofeas.json metadata"):
        mc.Cascade(tmp_path / "plain.ts")


def rewrite_metadata(src, dst, **changes):
    with quiet_jit():
        extra = {METADATA_FILE: ""}
        module = torch.jit.load(str(src), _extra_files=extra)
        meta = json.loads(extra[METADATA_FILE])
        meta.update(changes)
        torch.jit.save(module, str(dst), _extra_files={METADATA_FILE: json.dumps(meta)})
    return dst


def test_mismatched_metadata_and_wrong_family_fail_clearly(models, tmp_path):
    with pytest.raises(mofeas.FileFormatError, match="wrong model family.*'conv3d'.*expected 'nnet'"):
        mc.Cascade(models["conv3d"], expected_family="nnet")
    with pytest.raises(
        mofeas.FileFormatError, match="says family 'conv3d' but the module holds a GraspFCNNet"
    ):
        mc.Cascade(rewrite_metadata(models["nnet"], tmp_path / "lie.ts", family="conv3d"))
    with pytest.raises(mofeas.FileFormatError, match="unknown model family 'mlp'"):
        mc.Cascade(rewrite_metadata(models["nnet"], tmp_path / "mlp.ts", family="mlp"))
    with pytest.raises(mofeas.FileFormatError, match="descriptor version 2 does not match"):
        mc.Cascade(rewrite_metadata(models["nnet"], tmp_path / "v2.ts", descriptor_version=2))
    spec = json.loads(json.dumps(INPUT_SPEC))
    spec["frame"] = "camera"
    with pytest.raises(mofeas.FileFormatError, match="input spec mismatch"):
        mc.Cascade(rewrite_metadata(models["nnet"], tmp_path / "spec.ts", input_spec=spec))
    with pytest.raises(mofeas.FileFormatError, match="format is 'other'"):
        mc.Cascade(rewrite_metadata(models["nnet"], tmp_path / "fmt.ts", format="other"))
    # Not valid JSON at all.
    with zipfile.ZipFile(models["nnet"]) as z:
        names = z.namelist()
    assert any(n.endswith("extra/mofeas.json") for n in names)
    with quiet_jit():
        module = torch.jit.load(str(models["nnet"]))
        torch.jit.save(module, str(tmp_path / "bad.ts"), _extra_files={METADATA_FILE: "{not json"})
    with pytest.raises(mofeas.FileFormatError, match="not valid JSON"):
        mc.Cascade(tmp_path / "bad.ts")
    with pytest.raises(ValueError, match="expected_family"):
        mc.Cascade(models["nnet"], expected_family="resnet")
    with pytest.raises(ValueError, match="prefilter, rank or both"):
        mc.Cascade(models["nnet"], mode="fastest")


@pytest.mark.parametrize(
    "mutate,message",
    [
        (lambda p, s, g: (p[:0], s[:0], g), "scene cloud is empty"),
        (
            lambda p, s, g: (p, s, np.where(np.arange(17) == 5, np.nan, g).astype(np.float32)),
            "field R01 is NaN",
        ),
        (
            lambda p, s, g: (p, s, np.where(np.arange(17) == 13, np.inf, g).astype(np.float32)),
            "field tx is inf",
        ),
        (
            lambda p, s, g: (np.where(np.arange(3) == 1, np.nan, p).astype(np.float32), s, g),
            "point 0 is not finite",
        ),
        (lambda p, s, g: (p, np.where(s == 1, 2, s), g), "no target points"),
        (lambda p, s, g: (p, s * 0 + 3, g), r"segmentation\[0\] = 3"),
        (lambda p, s, g: (p, s, g[:0]), "no grasps"),
        (lambda p, s, g: (p, s, g * 2), "not a rotation"),
    ],
)
def test_bad_inputs_fail_clearly(models, mutate, message):
    cascade = mc.Cascade(models["nnet"])
    p, s, g = mutate(*base_frame_inputs(0, 3))
    with pytest.raises(mofeas.InvalidInputError, match=message):
        cascade.score(p, s, g)


def test_bad_shapes_fail_clearly(models):
    cascade = mc.Cascade(models["nnet"])
    p, s, g = base_frame_inputs(0, 3)
    with pytest.raises(ValueError, match="grasps"):
        cascade.score(p, s, g[:, :16])
    with pytest.raises(ValueError, match="segmentation"):
        cascade.score(p, s[:-1], g)


# ---------------------------------------------------------------------------------------------- orchestration


def test_candidate_order_per_mode(models):
    logits = np.array([0.5, -1.0, 2.0, 0.0, 2.0, -0.2], np.float32)
    order = {m: mc.Cascade(models["nnet"], mode=m, threshold=0.0).candidate_order(logits) for m in mc.MODES}
    assert order["prefilter"] == [0, 2, 3, 4]
    assert order["rank"] == [2, 4, 0, 3, 5, 1]
    assert order["both"] == [2, 4, 0, 3]
    default = mc.Cascade(models["nnet"], mode="prefilter")
    assert default.threshold == default.info.threshold == 0.0


@pytest.fixture(scope="module")
def shard_scene():
    """A toy shard scene (table frame) whose grasps hover over small boxes in front of the Panda, plus three
    top-down grasps on a cube in easy reach (feasible, so the stop-at-k checks have something to stop at)."""
    return reachable_toy_scene()


small_budget = small_label_settings


def test_find_feasible_matches_the_labeller_on_the_same_grasps(models, shard_scene):
    """Rank mode with k = 0 verifies every grasp: each verdict equals the plain labeller's with the
    same per-grasp seed (grasp_seed(run seed, "", "", index)), whatever the verification order."""
    points, ids, base, grasps = shard_scene
    settings = small_budget()
    plane = np.array([0, 0, 1.0, 0])
    cascade = mc.Cascade(models["nnet"], mode="rank", label_settings=settings, seed=5)
    result = cascade.find_feasible(points, ids, grasps, base, table_plane=plane, k=0)
    stats = result.stats
    assert stats.candidates == len(grasps) and stats.candidates_dropped == 0
    assert stats.planner_calls == len(grasps) == len(result.calls)
    assert result.order == cascade.candidate_order(result.logits)
    assert [c.grasp_index for c in result.calls] == result.order
    np.testing.assert_allclose(result.logits, cascade.score_scene(points, ids, grasps, base), atol=0)
    reference = mofeas.label(points, ids, grasps, base, table_plane=plane, settings=settings, seed=5)
    for c in result.calls:
        i = c.grasp_index
        assert c.seed == reference.seed[i]
        assert c.feasible == bool(reference.feasible[i])
        assert c.failure_stage == reference.failure_stage[i]
        assert c.iterations == reference.iterations[i]
    feasible_calls = [c for c in result.calls if c.feasible]
    assert stats.feasible_found == len(feasible_calls) == len(result.feasible)
    for c in feasible_calls:
        assert c.trajectory.shape[1] == 7 and len(c.trajectory) >= 2
    assert stats.planner_seconds > 0 and stats.classifier_seconds > 0
    assert stats.total_seconds >= stats.planner_seconds + stats.classifier_seconds - 1e-6


def test_find_feasible_stops_at_k_and_drops_below_tau(models, shard_scene):
    points, ids, base, grasps = shard_scene
    settings = small_budget()
    plane = np.array([0, 0, 1.0, 0])
    probe = mc.Cascade(models["nnet"], mode="rank", label_settings=settings)
    logits = probe.score_scene(points, ids, grasps, base)
    tau = float(np.median(logits))
    both = mc.Cascade(models["nnet"], mode="both", threshold=tau, label_settings=settings)
    full = both.find_feasible(points, ids, grasps, base, table_plane=plane, k=0)
    kept = int((logits >= tau).sum())
    assert full.stats.candidates_dropped == len(grasps) - kept
    assert full.stats.planner_calls == kept
    assert all(logits[c.grasp_index] >= tau for c in full.calls)
    assert np.all(np.diff([c.logit for c in full.calls]) <= 0)
    assert full.feasible, "the fixture scene must keep a feasible grasp above tau, or k=1 proves nothing"
    first = both.find_feasible(points, ids, grasps, base, table_plane=plane, k=1)
    assert first.stats.feasible_found == 1
    # It stops at the first feasible call of the full run.
    assert first.stats.planner_calls == full.feasible[0] + 1
    empty = both.find_feasible(points, ids, grasps[:0], base, table_plane=plane, k=1)
    assert empty.stats.planner_calls == 0 and len(empty.logits) == 0


def test_find_feasible_rejects_nan_grasps_and_empty_clouds(models, shard_scene):
    points, ids, base, grasps = shard_scene
    cascade = mc.Cascade(models["nnet"])
    bad = grasps.copy()
    bad[2, 14] = np.nan
    with pytest.raises(mofeas.InvalidInputError, match="scene grasp 2 field ty is NaN"):
        cascade.find_feasible(points, ids, bad, base)
    with pytest.raises(mofeas.InvalidInputError, match="scene cloud is empty"):
        cascade.find_feasible(points[:0], ids[:0], grasps, base)
