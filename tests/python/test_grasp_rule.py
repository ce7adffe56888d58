# SPDX-License-Identifier: Apache-2.0
"""Issue 17, item 1: the grasp -> TCP -> pre-grasp rule has one home (labelling::tcp_pose in C++), and every
Python path to it (mofeas.grasp, the generator's proposer, mofeas.labelling, the models' constants) agrees with
it and with what the labeller actually plans to. References are independent: the rule as docs/shard-format.md
writes it, with R_gt from its definition and the offsets from the URDF."""

from __future__ import annotations

import pathlib
import xml.etree.ElementTree as ET

import label_digests
import mofeas
import numpy as np
import pytest
from mofeas import grasp, io, labelling
from mofeas.data import grasps as proposer
from mofeas.models import preprocess

URDF = mofeas.asset_dir() / "urdf" / "panda.urdf"


def _urdf_joint_z(name: str) -> float:
    joint = next(j for j in ET.parse(URDF).getroot().iter("joint") if j.get("name") == name)
    return float(joint.find("origin").get("xyz").split()[2])


def _documented_rule(rows: np.ndarray, standoff_m: float) -> np.ndarray:
    """docs/shard-format.md: T_tcp = [R R_gt, t + (depth - 0.0095) x], R_gt: TCP x = -grasp z, y = grasp y,
    z = grasp x; the pre-grasp moves back by the standoff along the approach x."""
    r_gt = np.stack([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]], axis=1)  # columns: TCP axes
    rows = rows.astype(np.float32).astype(np.float64)
    R = rows[:, 4:13].reshape(-1, 3, 3)
    u, _, vt = np.linalg.svd(R)
    R = u @ vt  # the nearest rotation
    T = np.tile(np.eye(4), (len(rows), 1, 1))
    T[:, :3, :3] = R @ r_gt
    T[:, :3, 3] = rows[:, 13:16] + (rows[:, 3] - 0.0095 - standoff_m)[:, None] * R[:, :, 0]
    return T


@pytest.fixture(scope="module")
def rows():
    shard = io.read_shard(label_digests.DATA / "tabletop_novel_0160.h5")
    return np.concatenate([s.grasps for s in shard.scenes.values()]).astype(np.float64)


def test_bound_rule_is_the_documented_one(rows):
    for standoff in (0.0, grasp.PREGRASP_STANDOFF_M):
        np.testing.assert_allclose(
            grasp.grasp_to_tcp(rows, standoff), _documented_rule(rows, standoff), atol=1e-6
        )
    np.testing.assert_allclose(grasp.grasp_to_pregrasp(rows), _documented_rule(rows, 0.10), atol=1e-6)
    one = labelling.grasp_tcp_pose(rows[3], standoff_m=0.05)
    np.testing.assert_array_equal(one, grasp.grasp_to_tcp(rows[3:4], 0.05)[0])


def test_the_offsets_are_the_urdf_and_the_labellers():
    # the pads end where the jaw region's tip is (from the URDF's finger geometry: test_target_exclusion), and
    # the standoff is the labeller's default
    assert grasp.TCP_TO_PAD_END_M == pytest.approx(mofeas._core.jaw_region(mofeas.load_panda(), 0.04).tip_z_m)
    assert grasp.PREGRASP_STANDOFF_M == labelling.default_settings().pregrasp_standoff_m
    # the models' scripted copies (TorchScript cannot call the extension) hold the same numbers
    assert preprocess.SWEPT_STANDOFF_M == grasp.PREGRASP_STANDOFF_M
    assert preprocess.jaw_parameters()[5] == grasp.TCP_TO_PAD_END_M
    # the hand origin's offset behind the grasp point in the models' gripper buffers: hand to TCP (the URDF's
    # joint) plus TCP to pad end
    hand_to_pad_end = float(preprocess.gripper_geometry()[4][0])
    assert hand_to_pad_end == pytest.approx(
        _urdf_joint_z("panda_hand_tcp_joint") + grasp.TCP_TO_PAD_END_M, abs=1e-7
    )


def test_the_proposer_and_the_float64_path_use_the_same_rule(rows):
    g = grasp.unpack_grasps(rows.astype(np.float32))
    parts = grasp.tcp_poses(g.rotation, g.translation, g.depth, 0.07)
    np.testing.assert_allclose(parts, grasp.grasp_to_tcp(rows, 0.07), atol=1e-12)
    np.testing.assert_array_equal(proposer.tcp_poses(g.rotation, g.translation, g.depth, 0.07), parts)
    back = grasp.tcp_to_grasp(grasp.grasp_to_tcp(rows), g.width, g.depth, g.score, g.object_id, g.height)
    np.testing.assert_allclose(back, rows, atol=2e-6)


def test_the_labeller_plans_to_the_bound_pregrasp_and_reaches_the_bound_grasp(rows, panda):
    shard = io.read_shard(label_digests.DATA / "tabletop_novel_0160.h5")
    key, scene = next(iter(shard.scenes.items()))
    settings = labelling.default_settings()
    settings.keep_trajectory = True
    out = labelling.label(
        scene.points,
        scene.object_ids,
        scene.grasps,
        scene.robot_base_pose,
        table_plane=scene.table_plane,
        seed=0,
        shard_name=pathlib.Path(shard.path).stem,
        scene_key=key,
        settings=settings,
        threads=1,
    )
    feasible = np.flatnonzero(out.feasible)[:8]
    assert len(feasible) >= 4, "the regression shard has feasible grasps"
    base_from_table = np.linalg.inv(scene.robot_base_pose)
    offsets, path = out.trajectory_offsets, out.trajectory
    for i in feasible:
        q = path[offsets[i] : offsets[i + 1]]
        tcps = np.stack([panda.tcp_pose(qq) for qq in q.astype(np.float64)])
        grasp_tcp = base_from_table @ grasp.grasp_to_tcp(scene.grasps[i : i + 1])[0]
        pregrasp_tcp = base_from_table @ grasp.grasp_to_pregrasp(scene.grasps[i : i + 1])[0]
        assert np.abs(tcps[-1] - grasp_tcp).max() < 2e-3, i  # the approach ends at the grasp (IK tolerance)
        assert min(np.abs(t - pregrasp_tcp).max() for t in tcps) < 2e-3, i  # the path ends at the pre-grasp
