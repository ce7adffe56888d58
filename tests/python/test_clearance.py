# SPDX-License-Identifier: Apache-2.0
"""The gripper-clearance features against FCL (the labeller's collision model), the URDF and the hand mesh."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import torch
import trimesh
from mofeas.collision import CollisionChecker, Scene, tabletop_cloud
from mofeas.labelling import default_settings, grasp_tcp_pose
from mofeas.models import preprocess as pp
from mofeas.robot import asset_dir, load_panda
from toys.data import random_rotation

RES, K, KP, EPS, STANDOFF = 0.01, pp.CLEARANCE_POINTS, pp.CLEARANCE_PREGRASP_POINTS, 0.03, 0.10
GRIPPER = pp.gripper_geometry()  # the collision checker's own solids (_core.gripper_solids)


def gaps(points, seg, grasps, rotation=None, k=K, kp=KP):
    """Raw gaps (capped at 5 cm, as the encoding sees them) and table heights, metres."""
    rot = torch.eye(3) if rotation is None else rotation
    raw = pp.gripper_gaps(points, seg, grasps, rot, GRIPPER, RES, k, kp, EPS, STANDOFF)
    return torch.cat([raw[:, :9].clamp(max=0.05), raw[:, 9:]], dim=1)


def test_finger_boxes_match_the_urdf_and_the_buffers():
    root = ET.parse(asset_dir() / "urdf" / "panda.urdf").getroot()
    joint = next(j for j in root.iter("joint") if j.get("name") == "panda_finger_joint1")
    finger_z = float(joint.find("origin").get("xyz").split()[2])
    normals, offsets = GRIPPER[0], GRIPPER[1]
    table = pp.gripper_box_table()
    for side, link_name in ((1.0, "panda_leftfinger"), (-1.0, "panda_rightfinger")):
        rows = [r for r in table if r[7] == side]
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
        unmatched = [b for b in boxes if not any(np.allclose(b, r, atol=1e-7) for r in rows)]
        assert len(unmatched) == 1 and all(any(np.allclose(b, r, atol=1e-7) for b in boxes) for r in rows)
        # the box left out (the carriage sledge, unrotated) lies inside the hand's hull at any opening
        left_out = np.array(unmatched[0])
        assert left_out[6] == 0.0
        for opening in (0.0, 0.08):
            centre = left_out[0:3] + [0.0, side * opening / 2, 0.0]
            corners = (
                centre + left_out[3:6] * np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
            )
            assert np.all(corners @ normals.numpy().T <= offsets.numpy() + 1e-6)
    # the buffers the scripted functions read are this table; the hand origin sits TCP + pad-end behind the grasp
    assert torch.equal(GRIPPER[3], torch.tensor(table))
    tcp_z = float(
        next(j for j in root.iter("joint") if j.get("name") == "panda_hand_tcp_joint")
        .find("origin")
        .get("xyz")
        .split()[2]
    )
    from mofeas.grasp import TCP_TO_PAD_END_M

    assert float(GRIPPER[4][0]) == pytest.approx(tcp_z + TCP_TO_PAD_END_M, abs=1e-7)
    assert float(GRIPPER[4][1]) == pytest.approx(load_panda().max_opening, abs=1e-7)
    g = torch.zeros(1, 17)
    g[0, 3] = GRIPPER[4][0]  # hand origin at the grasp-frame origin
    centres, axes, halves = pp.gripper_boxes(g, GRIPPER)
    t = GRIPPER[3]
    assert torch.allclose(halves, t[:, 3:6])
    assert torch.allclose(centres[0, :, 0], t[:, 2])  # hand z -> grasp x
    assert torch.allclose(centres[0, :, 2], -t[:, 0])
    assert torch.allclose(axes.transpose(1, 2) @ axes, torch.eye(3).expand(len(t), 3, 3), atol=1e-6)


def test_hand_hull_is_the_convex_hull_of_the_shipped_mesh():
    normals, offsets, vertices = (t.double().numpy() for t in GRIPPER[:3])
    mesh = trimesh.load(asset_dir() / "meshes" / "collision" / "hand.stl", force="mesh")
    # every mesh vertex is inside (or on) every plane, and every plane touches the vertex set
    slack = offsets[None, :] - mesh.vertices @ normals.T
    assert slack.min() >= -1e-6
    assert np.abs(slack.min(0)).max() <= 1e-6
    assert np.allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-6)
    # the planes enclose the hull's volume (Monte Carlo against trimesh's closed-mesh volume)
    rng = np.random.default_rng(0)
    lo, hi = mesh.bounds
    pts = rng.uniform(lo, hi, (40000, 3))
    inside = np.all(pts @ normals.T <= offsets, axis=1)
    assert inside.mean() * np.prod(hi - lo) == pytest.approx(mesh.convex_hull.volume, rel=0.03)
    assert len(vertices) == len(mesh.convex_hull.vertices)


def test_encoding_and_feature_count():
    points, seg, grasps = toy_scene(0, 5)
    feats = pp.gripper_clearance(points, seg, grasps, torch.eye(3), GRIPPER, RES, K, KP, EPS, STANDOFF)
    raw = gaps(points, seg, grasps)
    assert feats.shape == (5, pp.CLEARANCE_FEATURES)
    assert torch.equal(feats[:, :9], (raw[:, :9] == 0).float())
    assert torch.allclose(feats[:, 9:18], torch.log1p(raw[:, :9] / 0.001) / math.log1p(50.0))
    assert torch.allclose(feats[:, 18:], (raw[:, 9:] / 0.05).clamp(-1, 1))


def toy_scene(seed: int, b: int, target_object: bool = False):
    """Object points of a random tabletop (no table points) and grasps near their surfaces, all of them
    distractors; with ``target_object`` the points within 6 cm of grasp 0 are the target (segmentation 1)."""
    points, _ = tabletop_cloud(num_points=6000, seed=seed, num_objects=5)
    obj = points[points[:, 2] > 1e-6]
    rng = np.random.default_rng(seed)
    g = np.zeros((b, 17), np.float64)
    for i in range(b):
        g[i, 1] = rng.uniform(0.0, 0.08)
        g[i, 3] = rng.uniform(0.0, 0.04)
        g[i, 4:13] = random_rotation(rng).reshape(-1)
        g[i, 13:16] = obj[rng.integers(len(obj))] + rng.normal(0.0, 0.06 if not target_object else 0.04, 3)
    seg = np.full(len(obj), 2)
    if target_object:  # the points within 6 cm of the first grasp point are the target
        seg[np.linalg.norm(obj - g[0, 13:16], axis=1) < 0.06] = 1
    return torch.from_numpy(obj).float(), torch.from_numpy(seg), torch.from_numpy(g).float()


@pytest.mark.parametrize("target_object", [False, True])
def test_contact_flags_agree_with_fcl_on_the_labellers_voxels(target_object):
    """Per part (hand, left, right finger), against FCL's gripper contacts on the labeller's scene: the cloud's
    voxels less every point within epsilon of the grasp point."""
    robot = load_panda()
    ours, fcl = [], []
    for seed in range(3):
        points, seg, grasps = toy_scene(seed, 100, target_object)
        feats = gaps(points, seg, grasps).numpy()
        base = Scene.from_points(points.double().numpy(), resolution_m=RES)
        for i, row in enumerate(grasps.double().numpy()):
            checker = CollisionChecker(robot, base.without_ball(row[13:16], EPS))
            contacts = checker.gripper_contacts(grasp_tcp_pose(row), float(row[1]))
            links = {link for link, other in contacts if other == "scene"}
            fcl.append(["panda_hand" in links, "panda_leftfinger" in links, "panda_rightfinger" in links])
            ours.append([feats[i, 0:2].min() == 0, feats[i, 2:4].min() == 0, feats[i, 4:6].min() == 0])
    ours, fcl = np.array(ours), np.array(fcl)
    assert 0.2 < fcl.any(1).mean() < 0.9  # the draw exercises both verdicts
    # fingers: the exact separating-axis test on the URDF boxes. A finger contact FCL finds that the boxes do
    # not is the carriage sledge's, which lies inside the hand's hull: it shows as a hand contact.
    assert not (ours[:, 1:] & ~fcl[:, 1:]).any()
    sledge_only = fcl[:, 1:] & ~ours[:, 1:]
    assert np.all(ours[:, 0][sledge_only.any(1)])
    assert sledge_only.mean() <= 0.02
    # hand: the hull's face and grid axes (no edge axes) never miss a contact and rarely add one
    assert not (fcl[:, 0] & ~ours[:, 0]).any()
    assert (ours[:, 0] & ~fcl[:, 0]).mean() <= 0.03


def test_pregrasp_flags_agree_with_fcl():
    robot = load_panda()
    ours, fcl = [], []
    for seed in range(3):
        points, seg, grasps = toy_scene(seed + 10, 100)
        feats = gaps(points, seg, grasps).numpy()
        base = Scene.from_points(points.double().numpy(), resolution_m=RES)
        for i, row in enumerate(grasps.double().numpy()):
            checker = CollisionChecker(robot, base.without_ball(row[13:16], EPS))
            fcl.append(checker.gripper_in_collision(grasp_tcp_pose(row, STANDOFF), float(row[1])))
            ours.append(feats[i, 6:9].min() == 0)
    ours, fcl = np.array(ours), np.array(fcl)
    assert 0.1 < fcl.mean() < 0.9
    assert not (fcl & ~ours).any()
    assert (ours == fcl).mean() >= 0.97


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
    feats = gaps(points, seg, g)
    # the lowest gripper point is the fingertips' end, depth below the grasp point; the labeller's table
    # is the plane z = 0 lowered by its 2 mm clearance
    clearance = default_settings().table_clearance_m
    assert torch.allclose(feats[:, 9], 0.03 - g[:, 3] + clearance, atol=1e-6)
    assert torch.allclose(feats[:, 10], 0.03 - g[:, 3] + STANDOFF + clearance, atol=1e-6)


def test_epsilon_ball_removes_every_class_like_the_labeller():
    points, seg, grasps = toy_scene(5, 30, target_object=True)
    n = points.shape[0]  # every voxel a neighbour, so both calls see the same obstacles
    feats = gaps(points, seg, grasps, k=n, kp=n)
    for i in range(grasps.shape[0]):
        keep = (points - grasps[i, 13:16]).norm(dim=1) > EPS
        ref = gaps(points[keep], seg[keep], grasps[i : i + 1], k=n, kp=n)
        assert torch.allclose(feats[i], ref[0], atol=1e-6)


def test_canonicalised_frame_keeps_the_labellers_voxel_grid():
    points, seg, grasps = toy_scene(6, 40)
    rot = pp.yaw_rotation(torch.tensor(0.7))
    p2, g2 = pp.rotate_scene(points, grasps, rot)
    a = gaps(points, seg, grasps)
    b = gaps(p2, seg, g2, rotation=rot)
    assert ((a - b).abs() < 1e-4).float().mean() > 0.99
    # without the grid rotation the voxels would be the rotated frame's: a different answer somewhere
    assert not torch.allclose(a, gaps(p2, seg, g2), atol=1e-4)


def test_the_nearest_voxels_give_the_contacts_of_the_whole_cloud():
    for seed in (7, 8):
        points, seg, grasps = toy_scene(seed, 60, target_object=True)
        some = gaps(points, seg, grasps)
        n = points.shape[0]
        every = gaps(points, seg, grasps, k=n, kp=n)
        assert ((some[:, :9] == 0) == (every[:, :9] == 0)).float().mean() >= 0.99
        assert (every[:, 6:9] == 0).any()  # the pre-grasp contacts are exercised too
        assert torch.all(some[:, :9] >= every[:, :9] - 1e-7)  # a subset can only see larger gaps


def test_coordinates_beyond_the_key_range_are_refused():
    points, seg, grasps = toy_scene(0, 2)
    with pytest.raises(ValueError, match="2\\^19 voxels"):
        gaps(points * 1e5, seg, grasps)


def test_preprocessor_defaults_are_the_labellers_settings():
    pre = pp.Preprocessor(clearance=True)
    lab = default_settings()
    assert pre.clearance_points == pp.CLEARANCE_POINTS
    assert pre.clearance_pregrasp_points == pp.CLEARANCE_PREGRASP_POINTS
    assert pre.clearance_resolution == pytest.approx(lab.scene_resolution_m)
    assert pre.clearance_epsilon == pytest.approx(lab.epsilon_m)
    assert pre.clearance_standoff == pytest.approx(lab.pregrasp_standoff_m)
    assert pp.TABLE_CLEARANCE_M == pytest.approx(lab.table_clearance_m)
    # TorchScript reads no globals: clearance_cells carries the same number as a literal; its table height is the
    # table points' median lowered by exactly TABLE_CLEARANCE_M
    points = torch.tensor(
        [[0.0, 0.0, 0.010], [0.1, 0.0, 0.012], [0.2, 0.0, 0.014], [0.5, 0.5, 0.1]], dtype=torch.float64
    )
    seg = torch.tensor([0, 0, 0, 1])
    table_z = pp.clearance_cells(points, seg, torch.eye(3, dtype=torch.float64), 0.01)[4]
    assert float(table_z) == pytest.approx(0.012 - pp.TABLE_CLEARANCE_M, abs=1e-12)


def test_jaw_rule_features_agree_with_fcl_on_the_jaw_rules_voxels():
    """With the jaw rule (the labeller's default) the stream removes the target's points inside the jaw region
    and nothing else. Reference: FCL's gripper contacts on the voxels of every point except the target's points
    inside the jaw region, that region computed here from ``jaw_region`` in each grasp's TCP frame."""
    from mofeas import _core

    robot = load_panda()
    jaw = pp.jaw_parameters()
    ours, fcl, removed = [], [], 0
    for seed in range(3):
        points, seg, grasps = toy_scene(seed, 100, True)
        # every grasp at the target: on a target point, approaching the target's centre with a random roll, so
        # its jaw region often holds target points
        rng = np.random.default_rng(seed)
        target = points.numpy()[seg.numpy() == 1]
        centre = target.mean(0)
        for i in range(len(grasps)):
            t = target[rng.integers(len(target))]
            x = centre - t + rng.normal(0.0, 0.005, 3)
            x /= np.linalg.norm(x)
            y = np.cross(x, rng.normal(size=3))
            y /= np.linalg.norm(y)
            grasps[i, 4:13] = torch.from_numpy(np.stack([x, y, np.cross(x, y)], axis=1).reshape(-1)).float()
            grasps[i, 13:16] = torch.from_numpy(t).float()
            grasps[i, 1] = float(rng.uniform(0.05, 0.08))
            grasps[i, 3] = float(rng.uniform(0.0, 0.02))
        raw = pp.gripper_gaps(points, seg, grasps, torch.eye(3), GRIPPER, RES, K, KP, EPS, STANDOFF, jaw)
        feats = raw.numpy()
        pts = points.double().numpy()
        for i, row in enumerate(grasps.double().numpy()):
            region = _core.jaw_region(robot, float(np.clip(row[1], 0.0, 0.08)))
            tcp = grasp_tcp_pose(row)
            local = (pts - tcp[:3, 3]) @ tcp[:3, :3]
            inside = (
                (np.abs(local[:, 0]) <= region.half_breadth_m)
                & (np.abs(local[:, 1]) < region.half_gap_m)
                & (local[:, 2] > region.palm_z_m)
                & (local[:, 2] <= region.tip_z_m)
            )
            drop = inside & (seg.numpy() == 1)
            removed += int(drop.any())
            checker = CollisionChecker(robot, Scene.from_points(pts[~drop], resolution_m=RES))
            links = {link for link, other in checker.gripper_contacts(tcp, float(row[1])) if other == "scene"}
            fcl.append(["panda_hand" in links, "panda_leftfinger" in links, "panda_rightfinger" in links])
            ours.append([feats[i, 0:2].min() == 0, feats[i, 2:4].min() == 0, feats[i, 4:6].min() == 0])
    ours, fcl = np.array(ours), np.array(fcl)
    assert removed > 20  # the jaw region held target points in many grasps
    assert fcl.any(1).sum() >= 20 and (~fcl.any(1)).sum() >= 20  # both verdicts exercised
    assert not (ours[:, 1:] & ~fcl[:, 1:]).any()
    sledge_only = fcl[:, 1:] & ~ours[:, 1:]
    assert np.all(ours[:, 0][sledge_only.any(1)])
    assert not (fcl[:, 0] & ~ours[:, 0]).any()
    assert (ours[:, 0] & ~fcl[:, 0]).mean() <= 0.03
    # and the rule differs from the ball: somewhere the two streams disagree
    ball = pp.gripper_gaps(points, seg, grasps, torch.eye(3), GRIPPER, RES, K, KP, EPS, STANDOFF)
    assert not torch.equal(ball, raw)


def test_new_models_mirror_the_jaw_rule_and_old_files_the_ball():
    from mofeas.models import build_preprocessor, make_config

    assert make_config("nnet").clearance_rule == "jaw"
    pre = build_preprocessor("nnet", make_config("nnet"))
    assert pre.clearance_rule == "jaw" and len(pre.clearance_jaw) == 6
    assert build_preprocessor("nnet", make_config("nnet", {"clearance_rule": "ball"})).clearance_jaw == []
    with pytest.raises(ValueError, match="clearance_rule"):
        pp.Preprocessor(clearance=True, clearance_rule="box")


def test_jaw_region_mask_is_the_labellers_jaw_region():
    """One rule: the stream's jaw region (TorchScript, :func:`preprocess.clearance.jaw_region_mask`) is the labeller's
    (``_core.jaw_region_contains``: the C++ grasp -> TCP rule, the opening capped at the hand's maximum and
    ``JawRegion::contains``), on points scattered around every face of the region, widths 0 to the maximum."""
    from mofeas import _core
    from mofeas.io.shards import pack_grasps

    robot = load_panda()
    jaw = pp.jaw_parameters()
    rng = np.random.default_rng(11)
    n = 40
    rotation = np.stack([random_rotation(rng) for _ in range(n)])
    translation = rng.uniform(-0.3, 0.3, (n, 3))
    width = rng.uniform(0.0, robot.max_opening, n)
    width[:6] = (0.0, *[robot.max_opening] * 5)  # the cap at the maximum opening exercised too
    depth = rng.uniform(0.0, 0.04, n)
    grasps = pack_grasps(rotation, translation, width, depth, np.ones(n), np.ones(n), 0.02).astype(np.float32)
    # points in a box 1.5 cm larger than the widest region on every side, around each grasp's TCP
    wide = _core.jaw_region(robot, robot.max_opening)
    lo = np.array([-wide.half_breadth_m, -wide.half_gap_m, wide.palm_z_m]) - 0.015
    hi = np.array([wide.half_breadth_m, wide.half_gap_m, wide.tip_z_m]) + 0.015
    tcp = np.stack([grasp_tcp_pose(row.astype(np.float64)) for row in grasps])
    local = rng.uniform(lo, hi, (n, 300, 3))
    points = (np.einsum("gij,gpj->gpi", tcp[:, :3, :3], local) + tcp[:, None, :3, 3]).reshape(-1, 3)
    reference = _core.jaw_region_contains(robot, grasps.astype(np.float64), points)
    g = torch.from_numpy(grasps.astype(np.float64))
    r = pp.grasp_rotation(g)
    p = torch.from_numpy(points)
    in_grasp_frame = (
        torch.einsum("pj,gjk->gpk", p, r) - torch.einsum("gj,gjk->gk", pp.grasp_translation(g), r)[:, None]
    )
    ours = pp.jaw_region_mask(in_grasp_frame, g, jaw).numpy()
    assert reference.shape == ours.shape == (n, len(points))
    assert reference.sum() > 500 and (~reference).sum() > 500  # both sides of every face exercised
    assert np.array_equal(ours, reference)
    # and scripted, as the exported models run it
    scripted = torch.jit.script(pp.jaw_region_mask)
    assert np.array_equal(scripted(in_grasp_frame, g, jaw).numpy(), reference)
