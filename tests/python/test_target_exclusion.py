# SPDX-License-Identifier: Apache-2.0
"""The target-exclusion rules (docs/labeller.md, "Target exclusion"): known-answer scenes for the jaw rule
(the default) beside the paper's epsilon-ball, the jaw region against the URDF, and the deciding causes."""

from __future__ import annotations

import json
import types
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import trimesh
from labelling_scenes import top_grasp
from mofeas import grasp, io, labelling
from mofeas.robot import load_panda

STAGE = {name: code for code, name in enumerate(io.FAILURE_STAGES)}
TARGET, DISTRACTOR = 3, 5
CAUSE = {
    "none": 0,
    "target": 1,
    "distractor": 2,
    "fixture": 3,
    "table": 4,
    "self": 5,
    "kinematics": 6,
    "budget": 7,
    "invalid_input": 8,
}


def _settings(rule: str = "jaw", **kwargs):
    s = labelling.default_settings()
    s.target_exclusion = rule
    for k, v in kwargs.items():
        setattr(s, k, v)
    return s


def _label(parts, grasp, rule="jaw", **kwargs):
    """parts: list of (points [n, 3], object id). Table plane z = 0, base at the table origin."""
    points = np.concatenate([p for p, _ in parts]) if parts else np.zeros((0, 3))
    ids = np.concatenate([np.full(len(p), i) for p, i in parts]) if parts else np.zeros(0, int)
    out = labelling.label(
        points,
        ids,
        grasp[None],
        np.eye(4),
        table_plane=(0.0, 0.0, 1.0, 0.0),
        settings=_settings(rule, **kwargs),
        seed=2,
    )
    fields = [name for name in dir(out) if not name.startswith("_")]
    values = {k: getattr(out, k) for k in fields}
    return types.SimpleNamespace(
        **{k: (v[0] if hasattr(v, "__len__") and len(v) == 1 else v) for k, v in values.items()}
    )


def _box_solid(lo, hi, step=0.004):
    """Points filling an axis-aligned box (surface and inside), as a dense depth-fused cloud would."""
    axes = [np.arange(lo[i], hi[i] + 1e-9, step) for i in range(3)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


# A 4 x 6 x 8 cm box on the table, grasped top-down across its 6 cm side (y) with 5 mm to spare per pad.
BOX = _box_solid([0.48, -0.03, 0.0], [0.52, 0.03, 0.08])
BOX_GRASP = top_grasp([0.5, 0.0, 0.08], width=0.07, depth=0.02, object_id=TARGET)


def test_box_across_its_6cm_side_is_feasible_alone():
    out = _label([(BOX, TARGET)], BOX_GRASP)
    assert out.feasible, io.FAILURE_STAGES[int(out.failure_stage)]
    assert out.cause_class == CAUSE["none"] and out.cause_link == -1


def test_the_paper_rule_blocks_the_same_grasp_on_its_own_target():
    # The artifact the jaw rule removes: the box faces lie just outside the 3 cm ball, and their 1 cm
    # voxels reach the open pads.
    out = _label([(BOX, TARGET)], BOX_GRASP, rule="ball", epsilon_m=0.03)
    assert not out.feasible
    assert out.failure_stage == STAGE["approach_collision"]
    assert out.cause_class == CAUSE["target"] and out.cause_object == TARGET
    assert "finger" in load_panda().link_names[out.cause_link]


def test_a_distractor_5mm_outside_a_finger_blocks_the_box_grasp():
    # The pad's outer face is at y = w/2 + 15.2 mm (URDF: tip box centred 7.58 mm out, 15.2 mm thick).
    outer = 0.07 / 2 + 0.00758 + 0.0076
    wall = _box_solid([0.48, outer + 0.005, 0.06], [0.52, outer + 0.005, 0.08], step=0.004)
    out = _label([(BOX, TARGET), (wall, DISTRACTOR)], BOX_GRASP)
    assert not out.feasible
    assert out.failure_stage == STAGE["approach_collision"]
    assert out.cause_class == CAUSE["distractor"] and out.cause_object == DISTRACTOR
    # The same wall 3 cm further out is clear: the block above was the wall's voxels at the finger.
    far = wall + np.array([0.0, 0.03, 0.0])
    assert _label([(BOX, TARGET), (far, DISTRACTOR)], BOX_GRASP).feasible


def _mug(handle: bool, step=0.003):
    """A mug (r 3.5 cm, 9 cm tall, at x 0.5) with an optional rectangular handle loop on its +y side."""
    angles = np.arange(0.0, 2 * np.pi, step / 0.035)
    zs = np.arange(0.0, 0.09 + 1e-9, step)
    a, z = np.meshgrid(angles, zs, indexing="ij")
    wall = np.stack([0.5 + 0.035 * np.cos(a).ravel(), 0.035 * np.sin(a).ravel(), z.ravel()], axis=1)
    if not handle:
        return wall
    xs = np.arange(0.495, 0.505 + 1e-9, 0.002)
    bar_y = np.arange(0.035, 0.068 + 1e-9, 0.002)
    bar_z = np.arange(0.05, 0.085 + 1e-9, 0.002)
    top = np.stack(np.meshgrid(xs, bar_y, [0.085], indexing="ij"), -1).reshape(-1, 3)
    bottom = np.stack(np.meshgrid(xs, bar_y, [0.05], indexing="ij"), -1).reshape(-1, 3)
    outer = np.stack(np.meshgrid(xs, [0.068], bar_z, indexing="ij"), -1).reshape(-1, 3)
    return np.concatenate([wall, top, bottom, outer])


# Top-down across the mug's +y wall at the rim: one pad inside, one outside, 1 cm to spare each side.
RIM_GRASP = top_grasp([0.5, 0.035, 0.09], width=0.02, depth=0.02, object_id=TARGET)


def test_mug_rim_grasp_is_feasible_without_its_handle():
    out = _label([(_mug(handle=False), TARGET)], RIM_GRASP)
    assert out.feasible, io.FAILURE_STAGES[int(out.failure_stage)]


def test_a_mug_handle_across_the_outer_fingers_path_blocks_it_by_the_target():
    out = _label([(_mug(handle=True), TARGET)], RIM_GRASP)
    assert not out.feasible
    assert out.failure_stage == STAGE["approach_collision"]
    assert out.cause_class == CAUSE["target"] and out.cause_object == TARGET
    assert out.cause_step > 0  # the fingers met the handle on the way down, after the pre-grasp
    assert np.isfinite(out.cause_q).all()


@pytest.mark.parametrize("gap_m, blocked", [(0.004, False), (0.0005, True)])
def test_pads_4mm_from_the_targets_surface_are_not_blocked_but_half_a_mm_is(gap_m, blocked):
    # An L-shaped target: the 6 cm box on a wide ledge whose top sits `gap_m` below the fingertips
    # (t + depth x, z = 0.06). 4 mm is more than the 1 mm clearance; 0.5 mm is less.
    ledge_top = 0.06 - gap_m
    ledge = _box_solid([0.47, -0.07, ledge_top - 0.012], [0.53, 0.07, ledge_top], step=0.003)
    box = BOX[BOX[:, 2] > ledge_top]
    out = _label([(np.concatenate([box, ledge]), TARGET)], BOX_GRASP)
    assert bool(out.feasible) is (not blocked)
    if blocked:
        assert out.cause_class == CAUSE["target"]


def test_jaw_region_matches_the_urdf_geometry():
    import mofeas._core as core
    from mofeas.robot import asset_dir

    root = ET.parse(asset_dir() / "urdf" / "panda.urdf").getroot()
    finger_z = float(
        next(j for j in root.iter("joint") if j.get("name") == "panda_finger_joint1")
        .find("origin")
        .get("xyz")
        .split()[2]
    )
    tcp_z = float(
        next(j for j in root.iter("joint") if j.get("name") == "panda_hand_tcp_joint")
        .find("origin")
        .get("xyz")
        .split()[2]
    )
    boxes = []
    link = next(li for li in root.iter("link") if li.get("name") == "panda_leftfinger")
    for c in link.iter("collision"):
        xyz = np.array([float(v) for v in c.find("origin").get("xyz").split()])
        roll = float(c.find("origin").get("rpy").split()[0])
        size = np.array([float(v) for v in c.find("geometry/box").get("size").split()])
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * size / 2
        rot = np.array([[1, 0, 0], [0, np.cos(roll), -np.sin(roll)], [0, np.sin(roll), np.cos(roll)]])
        boxes.append(corners @ rot.T + xyz)
    finger = np.concatenate(boxes)
    hand_mesh = (
        next(li for li in root.iter("link") if li.get("name") == "panda_hand")
        .find("collision/geometry/mesh")
        .get("filename")
        .split("panda_description/")[1]
    )
    hand = trimesh.load(asset_dir() / hand_mesh, force="mesh")
    for width in (0.0, 0.03, 0.08):
        jaw = core.jaw_region(load_panda(), width)
        # Left finger frame: hand z + finger_z, y + width / 2; TCP frame: hand z - tcp_z (same axes).
        y = finger[:, 1] + width / 2
        z = finger[:, 2] + finger_z - tcp_z
        assert jaw.half_gap_m == pytest.approx(np.abs(y).min(), abs=1e-9)
        assert jaw.half_breadth_m == pytest.approx(np.abs(finger[:, 0]).max(), abs=1e-9)
        assert jaw.tip_z_m == pytest.approx(z.max(), abs=1e-9)
        assert jaw.palm_z_m == pytest.approx(hand.vertices[:, 2].max() - tcp_z, abs=1e-6)
    assert jaw.tip_z_m == pytest.approx(grasp.TCP_TO_PAD_END_M, abs=1e-9)


def test_settings_record_the_rule_and_bad_values_are_named():
    s = _settings("ball", epsilon_m=0.03)
    record = json.loads(s.to_json())
    assert record["target_exclusion"] == "ball" and record["epsilon_m"] == pytest.approx(0.03)
    assert json.loads(_settings().to_json())["target_exclusion"] == "jaw"
    assert json.loads(_settings().to_json())["target_clearance_m"] == pytest.approx(0.001)
    with pytest.raises(Exception, match="target_exclusion 'box'"):
        _settings().target_exclusion = "box"
    for bad in (-0.001, float("nan"), 1.0):
        s = _settings(target_clearance_m=bad)
        with pytest.raises(Exception, match="target_clearance_m"):
            s.validate()


@pytest.fixture(scope="module")
def novel_split(tmp_path_factory):
    """A small synthetic Novel split (4 scenes of 4 clouds, ~580 grasps, ground truth stored; the issue's
    reproduction set), labelled with both rules by mofeas-label."""
    from mofeas.data import synth

    root = tmp_path_factory.mktemp("audit_split")
    for scene_id in synth.scene_ids_for("novel", 4, "small"):
        synth.write_scene("novel", scene_id, 9191, root / "shards", preset="small")
    shards = sorted((root / "shards").rglob("*.h5"))
    out = {}
    for rule, extra in (("jaw", []), ("ball", ["--epsilon-m", "0.03"])):
        dest = root / rule
        rc = labelling.run_label_binary(
            shards, dest, threads=2, extra_args=["--target-exclusion", rule, *extra]
        )
        assert rc == 0
        out[rule] = sorted(dest.glob("*.labels.h5"))
    return root / "shards", out


@pytest.mark.slow
def test_audit_spurious_target_blocks_are_under_1pct_with_the_jaw_rule_and_not_with_the_paper_rule(
    novel_split,
):
    from mofeas import audit

    shards, labels = novel_split
    figures = {}
    for rule, files in labels.items():
        report = audit.audit(files, shards, budget_factors=(10,), max_replans=0)
        (split,) = report["splits"].values()
        blocks = split["target_blocks"]
        figures[rule] = blocks["spurious_fraction_of_labels"]
    assert figures["jaw"] <= 0.01, figures
    assert figures["ball"] >= 0.2, figures  # the paper rule's artifact, measured by the same audit


def test_cheap_checks_on_known_scenes():
    def checks(parts, grasp):
        points = np.concatenate([p for p, _ in parts])
        ids = np.concatenate([np.full(len(p), i) for p, i in parts])
        out = labelling.cheap_checks(points, ids, grasp[None], np.eye(4), settings=_settings())
        names = ("valid", "ik", "gripper_at_grasp", "gripper_at_pregrasp")
        return {k: bool(getattr(out, k)[0]) for k in names}

    assert checks([(BOX, TARGET)], BOX_GRASP) == {
        "valid": True,
        "ik": True,
        "gripper_at_grasp": True,
        "gripper_at_pregrasp": True,
    }
    outer = 0.07 / 2 + 0.00758 + 0.0076
    wall = _box_solid([0.48, outer + 0.005, 0.06], [0.52, outer + 0.005, 0.08], step=0.004)
    blocked = checks([(BOX, TARGET), (wall, DISTRACTOR)], BOX_GRASP)
    assert not blocked["gripper_at_grasp"] and blocked["gripper_at_pregrasp"] and blocked["ik"]
    far = top_grasp([1.4, 0.0, 0.1], object_id=TARGET)
    assert not checks([(BOX, TARGET)], far)["ik"]


def test_the_baseline_passes_every_feasible_label_and_its_auroc_is_reported(novel_split):
    # The cheap checks are necessary conditions of the label up to the IK tolerance (the grasp IK is the
    # labeller's first candidate, and the approach ends with the whole robot, gripper included, at the grasp;
    # the gripper-alone check places the gripper at the exact TCP, the arm reaches it within 1 mm / 0.01 rad),
    # so TPR is 1 but for contacts within that tolerance (99.5-99.9% on the documented splits).
    from mofeas.models.baseline import evaluate_baseline

    shards, labels = novel_split
    result = evaluate_baseline(sorted(shards.rglob("*.h5")), labels_dir=labels["jaw"][0].parent)
    novel = result["splits"]["novel"]
    assert novel["tpr"] >= 0.99
    assert 0.5 < novel["auroc"] < 1.0 and novel["tnr"] < 1.0
    assert result["target_exclusion"] == ["jaw"]
