# SPDX-License-Identifier: Apache-2.0
"""Inputs that used to be accepted silently (wrong labels or NaN scores) or crashed, found by probing the
bindings: each now gets a clear error naming the field and value, or (an unlimited time cap) works."""

from __future__ import annotations

import json
import pathlib

import mofeas
import numpy as np
import pytest
from labelling_scenes import reachable_toy_scene, small_label_settings

small_settings = small_label_settings


@pytest.fixture(scope="module")
def scene():
    return reachable_toy_scene()


def test_an_unlimited_planner_time_cap_labels_as_the_default(scene):
    points, ids, base, grasps = scene
    plane = np.array([0, 0, 1.0, 0])
    reference = mofeas.label(points, ids, grasps, base, table_plane=plane, settings=small_settings(), seed=5)
    assert reference.feasible.sum() >= 3  # the reachable cube's grasps
    for cap in (float("inf"), 1e10, 1e20):
        s = small_settings()
        s.planner.time_limit_s = cap
        out = mofeas.label(points, ids, grasps, base, table_plane=plane, settings=s, seed=5)
        np.testing.assert_array_equal(out.feasible, reference.feasible)
        np.testing.assert_array_equal(out.iterations, reference.iterations)


@pytest.mark.parametrize(
    "field,value,message",
    [
        ("position_tolerance_m", -1.0, "position_tolerance_m"),
        ("orientation_tolerance_rad", 0.0, "orientation_tolerance_rad"),
        ("damping", float("nan"), "damping"),
        ("max_step_rad", float("inf"), "max_step_rad"),
    ],
)
def test_ik_settings_are_validated(field, value, message, scene):
    panda = mofeas.load_panda()
    target = panda.tcp_pose(mofeas.HOME)
    s = mofeas.IkSettings()
    setattr(s, field, value)
    with pytest.raises(ValueError, match=f"IkSettings.{message}"):
        panda.ik(target, settings=s)
    with pytest.raises(ValueError, match=f"IkSettings.{message}"):
        panda.ik_batch(target[None], settings=s)
    ls = small_settings()
    setattr(ls.ik, field, value)
    points, ids, base, grasps = scene
    with pytest.raises(ValueError, match=f"ik.{message}"):
        mofeas.label(points, ids, grasps, base, settings=ls)


def test_ik_batch_checks_the_last_row():
    panda = mofeas.load_panda()
    t = panda.tcp_pose(mofeas.HOME)
    t[3] = [1, 2, 3, 4]
    with pytest.raises(ValueError, match=r"targets\[0\]: last row"):
        panda.ik_batch(t[None])


def test_opening_is_range_checked():
    panda = mofeas.load_panda()
    for bad in (float("nan"), -1.0, 1e30):
        with pytest.raises(ValueError, match="opening_m"):
            panda.link_poses(mofeas.HOME, bad)
        settings = mofeas.ScenePlanSettings()
        settings.opening_m = bad
        with pytest.raises(ValueError, match="ScenePlanSettings.opening_m"):
            mofeas.plan(panda, np.zeros((1, 3)) + 2.0, mofeas.HOME, mofeas.HOME, 0, settings)


@pytest.mark.parametrize(
    "shift,message",
    [
        (2**32, r"object_ids\[\d+\] = 4294967\d+"),
        (0.4, r"object_ids\[\d+\] = .*must be integers"),
        (-5, "object_ids"),
    ],
)
def test_object_ids_must_be_integers_in_range(scene, shift, message):
    points, ids, base, grasps = scene
    bad = ids.astype(np.float64)
    bad[ids >= 0] += shift
    with pytest.raises(ValueError, match=message):
        mofeas.label(points, bad, grasps, base, settings=small_settings())


def test_base_pose_rotation_is_checked(scene):
    points, ids, base, grasps = scene
    b = base.copy()
    b[:3, :3] *= 2
    with pytest.raises(ValueError, match="base_pose: the rotation is not orthonormal"):
        mofeas.label(points, ids, grasps, b, settings=small_settings())


import torch  # noqa: E402
from mofeas import cascade as mc  # noqa: E402

needs_cascade = pytest.mark.skipif(not mc.HAVE_CASCADE, reason="mofeas._core was built without libtorch")


@pytest.fixture(scope="module")
def nnet(tmp_path_factory):
    from toys.models import export_untrained

    return export_untrained("nnet", tmp_path_factory.mktemp("bad") / "nnet.ts", seed=3)


@needs_cascade
def test_torch_threads_are_capped():
    with pytest.raises(ValueError, match="more than 4x this machine's"):
        mc.Cascade.set_torch_threads(100000)


@needs_cascade
def test_far_coordinates_are_refused_not_scored_as_nan(nnet, scene):
    from toys.models import base_frame_inputs

    cascade = mc.Cascade(nnet)
    p, s, g = base_frame_inputs(0, 3)
    far = p.copy()
    far[4, 1] = 1e30
    with pytest.raises(ValueError, match="scene point 4 lies more than 1000 m"):
        cascade.score(far, s, g)
    gg = g.copy()
    gg[1, 13] = 1e30
    with pytest.raises(ValueError, match="grasp 1 field tx"):
        cascade.score(p, s, gg)
    points, ids, base, grasps = scene
    b = base.copy()
    b[0, 3] = 1e30
    with pytest.raises(ValueError, match="more than 1000 m"):
        cascade.score_scene(points, ids, grasps, b)
    b = base.copy()
    b[:3, :3] *= 2
    with pytest.raises(ValueError, match="base_pose: the rotation"):
        cascade.find_feasible(points, ids, grasps, b)


@needs_cascade
def test_a_model_with_corrupted_weights_is_an_error_not_nan_scores(nnet, tmp_path):
    from mofeas.models.export import METADATA_FILE, quiet_jit, save_exported
    from toys.models import base_frame_inputs

    with quiet_jit():
        extra = {METADATA_FILE: ""}
        module = torch.jit.load(str(nnet), _extra_files=extra)
        with torch.no_grad():
            next(module.parameters()).fill_(float("nan"))
        torch.jit.save(module, str(tmp_path / "edited.ts"), _extra_files=extra)
    meta = json.loads(extra[METADATA_FILE])
    assert meta["family"] == "nnet"
    # weights edited after export: refused at load, naming the file and the tensor
    with pytest.raises(mofeas.FileFormatError, match=r"edited\.ts: tensor .* recorded digest"):
        mc.Cascade(pathlib.Path(tmp_path / "edited.ts"))
    # a model exported with NaN weights (digests recorded after the damage) loads, and its scores are refused
    save_exported(module, tmp_path / "nan.ts", {k: v for k, v in meta.items() if k != "tensor_sha256"})
    p, s, g = base_frame_inputs(0, 3)
    with pytest.raises(mofeas.MofeasError, match="non-finite logit for grasp 0"):
        mc.Cascade(pathlib.Path(tmp_path / "nan.ts")).score(p, s, g)


@needs_cascade
def test_bad_seeds_and_robot_are_named(nnet, scene):
    points, ids, base, grasps = scene
    cascade = mc.Cascade(nnet)
    with pytest.raises(ValueError, match=r"seeds\[1\] = -1"):
        cascade.find_feasible(points, ids, grasps, base, seeds=[0, -1] + [0] * (len(grasps) - 2))
    with pytest.raises(ValueError, match=r"seeds\[0\] = 0.5"):
        cascade.find_feasible(points, ids, grasps, base, seeds=[0.5] * len(grasps))
    with pytest.raises(TypeError, match="robot must be a mofeas.RobotModel"):
        mc.Cascade(nnet, robot=5)
    with pytest.raises(ValueError, match="seed = -3"):
        mc.Cascade(nnet, seed=-3)


@needs_cascade
def test_candidate_order_refuses_nan_logits(nnet):
    cascade = mc.Cascade(nnet, mode="both", threshold=0.0)
    assert cascade.candidate_order([1.0, float("inf"), -2.0]) == [1, 0]
    with pytest.raises(ValueError, match="logit 1 is NaN"):
        cascade.candidate_order([1.0, float("nan"), 2.0])
