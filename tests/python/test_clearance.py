# SPDX-License-Identifier: Apache-2.0
"""The gripper-clearance features against FCL (the labeller's collision model) and the shipped URDF."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from mofeas.collision import CollisionChecker, Scene, tabletop_cloud  # noqa: E402
from mofeas.labelling import grasp_tcp_pose  # noqa: E402
from mofeas.models import preprocess as pp  # noqa: E402
from mofeas.models.toydata import random_rotation  # noqa: E402
from mofeas.robot import asset_dir, load_panda  # noqa: E402

RES, K, EPS, STANDOFF = 0.01, pp.CLEARANCE_POINTS, 0.03, 0.10


def clearance(points, seg, grasps, rotation=None, k=K):
    """Raw gaps and heights (metres), gaps capped at 5 cm as the encoding sees them."""
    rot = torch.eye(3) if rotation is None else rotation
    raw = pp.gripper_gaps(points, seg, grasps, rot, RES, k, EPS, STANDOFF)
    return torch.cat([raw[:, :9].clamp(max=0.05), raw[:, 9:]], dim=1)


def test_box_table_matches_the_urdf_finger_boxes_and_the_scripted_literals():
    root = ET.parse(asset_dir() / "urdf" / "panda.urdf").getroot()
    joint = next(j for j in root.iter("joint") if j.get("name") == "panda_finger_joint1")
    finger_z = float(joint.find("origin").get("xyz").split()[2])
    housing = pp.GRIPPER_BOX_TABLE[2]
    for side, link_name, rows in ((1.0, "panda_leftfinger", pp.GRIPPER_BOX_TABLE[3:6]), (-1.0, "panda_rightfinger", pp.GRIPPER_BOX_TABLE[6:9])):
        link = next(lk for lk in root.iter("link") if lk.get("name") == link_name)
        boxes = []
        for col in link.iter("collision"):
            if col.find("geometry/box") is None:
                continue
            xyz = [float(v) for v in col.find("origin").get("xyz").split()]
            rpy = [float(v) for v in col.find("origin").get("rpy").split()]
            size = [float(v) for v in col.find("geometry/box").get("size").split()]
            boxes.append([xyz[0], xyz[1], xyz[2] + finger_z] + [v / 2 for v in size] + [rpy[0], side])
        assert len(boxes) == 4
        unmatched = [b for b in boxes if not any(np.allclose(b, r, atol=1e-9) for r in rows)]
        assert len(unmatched) == 1 and all(any(np.allclose(b, r, atol=1e-9) for b in boxes) for r in rows)
        # the box left out (the carriage sledge, unrotated) lies inside the hand's housing slab at any opening
        left_out = unmatched[0]
        assert left_out[6] == 0.0
        for opening in (0.0, 0.08):
            lo = np.array(left_out[0:3]) + [0, side * opening / 2, 0] - left_out[3:6]
            hi = np.array(left_out[0:3]) + [0, side * opening / 2, 0] + left_out[3:6]
            assert np.all(lo >= np.array(housing[0:3]) - housing[3:6]) and np.all(hi <= np.array(housing[0:3]) + housing[3:6])
    # the scripted function carries the same numbers as literals (TorchScript reads no globals)
    g = torch.zeros(1, 17)
    g[0, 3] = 0.1129  # hand origin at the grasp-frame origin
    centres, axes, halves = pp.gripper_boxes(g)
    table = torch.tensor(pp.GRIPPER_BOX_TABLE)
    assert torch.allclose(halves, table[:, 3:6])
    assert torch.allclose(centres[0, :, 0], table[:, 2])  # hand z -> grasp x
    assert torch.allclose(centres[0, :, 2], -table[:, 0])
    assert torch.allclose(axes.transpose(1, 2) @ axes, torch.eye(3).expand(9, 3, 3), atol=1e-6)
    points, seg, grasps = toy_scene(0, 5)
    feats = pp.gripper_clearance(points, seg, grasps, torch.eye(3), RES, K, EPS, STANDOFF)
    raw = clearance(points, seg, grasps)
    assert feats.shape == (5, pp.CLEARANCE_FEATURES)
    assert torch.equal(feats[:, :9], (raw[:, :9] == 0).float())
    assert torch.allclose(feats[:, 9:18], torch.log1p(raw[:, :9] / 0.001) / math.log1p(50.0))
    assert torch.allclose(feats[:, 18:], (raw[:, 9:] / 0.05).clamp(-1, 1))


def toy_scene(seed: int, b: int):
    """Object points of a random tabletop (no table points) and grasps near their surfaces."""
    points, _ = tabletop_cloud(num_points=6000, seed=seed, num_objects=5)
    obj = points[points[:, 2] > 1e-6]
    rng = np.random.default_rng(seed)
    g = np.zeros((b, 17), np.float64)
    for i in range(b):
        g[i, 1] = rng.uniform(0.0, 0.08)
        g[i, 3] = rng.uniform(0.0, 0.04)
        g[i, 4:13] = random_rotation(rng).reshape(-1)
        g[i, 13:16] = obj[rng.integers(len(obj))] + rng.normal(0.0, 0.06, 3)
    seg = np.full(len(obj), 2)
    return torch.from_numpy(obj).float(), torch.from_numpy(seg), torch.from_numpy(g).float()


def test_contact_verdicts_agree_with_fcl_on_the_labellers_voxels():
    robot = load_panda()
    hits, fcl_hits, far_but_fcl = [], [], 0
    for seed in range(3):
        points, seg, grasps = toy_scene(seed, 150)
        feats = clearance(points, seg, grasps).numpy()
        checker = CollisionChecker(robot, Scene.from_points(points.double().numpy(), RES, None))
        for i, row in enumerate(grasps.double().numpy()):
            fcl = checker.gripper_in_collision(grasp_tcp_pose(row), float(row[1]))
            gap = feats[i, 0:6].min()
            hits.append(gap == 0.0)
            fcl_hits.append(fcl)
            far_but_fcl += int(fcl and gap > 0.005)
    hits, fcl_hits = np.array(hits), np.array(fcl_hits)
    assert 0.2 < fcl_hits.mean() < 0.9  # the draw exercises both verdicts
    assert (hits == fcl_hits).mean() >= 0.95
    assert (fcl_hits & ~hits).mean() <= 0.01  # the separating-axis gap is a lower bound but for the hand slabs
    assert far_but_fcl == 0


def test_pregrasp_features_are_the_grasp_features_moved_back_by_the_standoff():
    points, seg, grasps = toy_scene(4, 40)
    moved = grasps.clone()
    moved[:, 3] -= STANDOFF  # fingertips 10 cm further back = the pre-grasp gripper
    # every point a neighbour: the moved gripper's bounding box would select others
    a = clearance(points, seg, grasps, k=points.shape[0])
    b = clearance(points, seg, moved, k=points.shape[0])
    # all points are distractors here: the pre-grasp hand / left / right gaps are the moved grasp's
    assert (b[:, [1, 3, 5]] < 0.05).any()
    assert torch.allclose(a[:, 6:9], b[:, [1, 3, 5]])
    assert torch.allclose(a[:, 10], b[:, 9])


def test_table_height_feature_of_a_top_down_grasp():
    rng = np.random.default_rng(0)
    table = np.c_[rng.uniform(0.3, 0.8, 400), rng.uniform(-0.3, 0.3, 400), np.zeros(400)]
    obj = np.array([0.55, 0.0, 0.03]) + rng.uniform(-0.02, 0.02, (50, 3))
    points = torch.from_numpy(np.r_[table, obj]).float()
    seg = torch.from_numpy(np.r_[np.zeros(400), np.ones(50)].astype(np.int64))
    g = torch.zeros(3, 17)
    down = torch.tensor([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]).t()  # columns: x down, y, z
    g[:, 4:13] = down.reshape(-1)
    g[:, 1] = 0.04
    g[:, 3] = torch.tensor([0.01, 0.02, 0.03])
    g[:, 13:16] = torch.tensor([0.55, 0.0, 0.03])
    feats = clearance(points, seg, g)
    # the lowest gripper point is the fingertips' end, depth below the grasp point; table at z = 0
    assert torch.allclose(feats[:, 9], 0.03 - g[:, 3], atol=1e-6)
    assert torch.allclose(feats[:, 10], 0.03 - g[:, 3] + STANDOFF, atol=1e-6)


def test_target_points_near_the_grasp_point_are_ignored_like_the_labeller():
    points, seg, grasps = toy_scene(5, 30)
    n = points.shape[0]  # every point is a neighbour, so both calls see the same obstacles
    rot = torch.eye(3)
    feats = pp.gripper_gaps(points, torch.ones_like(seg), grasps, rot, RES, n, EPS, STANDOFF)
    assert (feats[:, [0, 2, 4]] < 0.05).any()
    for i in range(grasps.shape[0]):
        # remove the epsilon ball by hand and call the rest distractors: the same minimum gaps
        keep = (points - grasps[i, 13:16]).norm(dim=1) > EPS
        ref = pp.gripper_gaps(points[keep], seg[keep], grasps[i : i + 1], rot, RES, n, EPS, STANDOFF)
        assert torch.allclose(feats[i, [0, 2, 4]], ref[0, [1, 3, 5]], atol=1e-6)
        assert torch.all(feats[i, [1, 3, 5]] == 1e6)  # no distractors in the first call


def test_canonicalised_frame_keeps_the_labellers_voxel_grid():
    points, seg, grasps = toy_scene(6, 40)
    yaw = torch.tensor(0.7)
    rot = pp.yaw_rotation(yaw)
    p2, g2 = pp.rotate_scene(points, grasps, rot)
    a = clearance(points, seg, grasps)
    b = clearance(p2, seg, g2, rotation=rot)
    close = (a - b).abs() < 1e-4
    assert close.float().mean() > 0.99
    # without the grid rotation the voxels would be the rotated frame's: a different answer somewhere
    c = clearance(p2, seg, g2)
    assert not torch.allclose(a, c, atol=1e-4)
    assert math.isfinite(float(b.sum()))


def test_the_nearest_voxels_give_the_contacts_of_the_whole_cloud():
    for seed in (7, 8):
        points, seg, grasps = toy_scene(seed, 60)
        some = clearance(points, seg, grasps)
        every = clearance(points, seg, grasps, k=points.shape[0])
        assert ((some[:, :6] == 0) == (every[:, :6] == 0)).float().mean() >= 0.99
        assert torch.all(some[:, :9] >= every[:, :9] - 1e-7)  # a subset can only see larger gaps


def test_preprocessor_defaults_are_the_labellers_settings():
    from mofeas.labelling import default_settings

    pre = pp.Preprocessor(clearance=True)
    lab = default_settings()
    assert pre.clearance_points == pp.CLEARANCE_POINTS
    assert pre.clearance_resolution == pytest.approx(lab.scene_resolution_m)
    assert pre.clearance_epsilon == pytest.approx(lab.epsilon_m)
    assert pre.clearance_standoff == pytest.approx(lab.pregrasp_standoff_m)
