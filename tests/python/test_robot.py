# SPDX-License-Identifier: Apache-2.0
"""mofeas.robot against independent references: pinocchio for FK, FK round trips for IK."""

from __future__ import annotations

import mofeas
import numpy as np
import pinocchio as pin
import pytest
from conftest import random_configurations


@pytest.fixture(scope="module")
def pinocchio_model(urdf_path):
    model = pin.buildModelFromUrdf(str(urdf_path))
    return model, model.createData()


def _pin_q(model, q7):
    q = pin.neutral(model)
    q[:7] = q7  # finger joints (indices 7, 8) stay closed at 0
    return q


def test_fk_matches_pinocchio_on_every_link(panda, pinocchio_model):
    model, data = pinocchio_model
    assert model.nq == 9 and panda.dof == 7
    configurations = random_configurations(panda, 1000, seed=1)
    names = panda.link_names
    worst_position = worst_rotation = 0.0
    for q in configurations:
        pin.framesForwardKinematics(model, data, _pin_q(model, q))
        ours = panda.link_poses(q, 0.0)
        for index, name in enumerate(names):
            reference = data.oMf[model.getFrameId(name)]
            worst_position = max(worst_position, np.abs(ours[index, :3, 3] - reference.translation).max())
            delta = ours[index, :3, :3] @ reference.rotation.T
            worst_rotation = max(worst_rotation, np.linalg.norm(pin.log3(delta)))
    assert worst_position <= 1e-9
    assert worst_rotation <= 1e-9


def test_batch_fk_equals_single_fk(panda):
    configurations = random_configurations(panda, 64, seed=2)
    batch = panda.fk(configurations)
    assert batch.shape == (64, 4, 4)
    for q, pose in zip(configurations, batch):
        np.testing.assert_array_equal(pose, panda.tcp_pose(q))


def test_jacobian_matches_pinocchio(panda, pinocchio_model):
    model, data = pinocchio_model
    tcp = model.getFrameId("panda_hand_tcp")
    for q in random_configurations(panda, 100, seed=3):
        jac = pin.computeFrameJacobian(model, data, _pin_q(model, q), tcp, pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(panda.jacobian(q), jac[:, :7], atol=1e-9)


def test_ik_round_trip_solves_99_percent_within_tolerance_and_limits(panda):
    configurations = random_configurations(panda, 1000, seed=4)
    targets = panda.fk(configurations)
    settings = mofeas.IkSettings()
    result = panda.ik_batch(targets, seed=0, settings=settings)
    solved = result.success
    assert solved.mean() >= 0.99, f"solved {solved.mean():.3%}"
    q = result.q[solved]
    lower, upper = np.asarray(panda.lower_limits), np.asarray(panda.upper_limits)
    assert np.all(q >= lower) and np.all(q <= upper)
    reached = panda.fk(q)  # independent re-evaluation of the solutions
    position_error = np.linalg.norm(reached[:, :3, 3] - targets[solved, :3, 3], axis=1)
    assert position_error.max() <= settings.position_tolerance_m
    rotation_error = [
        np.linalg.norm(pin.log3(r @ t.T)) for r, t in zip(reached[:, :3, :3], targets[solved, :3, :3])
    ]
    assert max(rotation_error) <= settings.orientation_tolerance_rad
    print(f"IK solved {solved.sum()}/{len(solved)}; mean iterations {result.iterations.mean():.1f}")


def test_ik_is_deterministic_and_seed_dependent(panda):
    targets = panda.fk(random_configurations(panda, 50, seed=5))
    a = panda.ik_batch(targets, seed=7)
    b = panda.ik_batch(targets, seed=7)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.iterations, b.iterations)
    assert not a.q.flags.writeable and len(a) == 50 and a.success.dtype == np.bool_
    prefix = panda.ik_batch(targets[:10], seed=7)  # an item's result does not depend on the others
    for field in ("q", "success", "iterations", "attempts", "position_error_m", "orientation_error_rad"):
        np.testing.assert_array_equal(getattr(prefix, field), getattr(a, field)[:10])
    single = panda.ik(targets[0], seed=3)
    again = panda.ik(targets[0], seed=3)
    np.testing.assert_array_equal(single.q, again.q)


def test_ik_reports_unreachable_target(panda):
    target = np.eye(4)
    target[:3, 3] = [1.5, 0.0, 0.4]
    settings = mofeas.IkSettings()
    settings.max_restarts = 2
    result = panda.ik(target, seed=0, settings=settings)
    assert not result.success and result.status == "not_converged"
    assert result.attempts == 3 and result.iterations > 0
    assert panda.within_limits(result.q)


def test_home_and_assets(panda):
    np.testing.assert_allclose(panda.home, mofeas.HOME, atol=1e-15)
    assert panda.tip_link == "panda_hand_tcp"
    assert set(panda.collision_link_names) >= {f"panda_link{i}" for i in range(8)} | {
        "panda_hand",
        "panda_leftfinger",
        "panda_rightfinger",
    }
    pairs = {frozenset(p) for p in panda.allowed_collision_pairs}
    assert frozenset(("panda_link5", "panda_hand")) in pairs
    assert frozenset(("panda_link1", "panda_hand")) not in pairs


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.array([0, 0, np.nan, -1, 0, 1, 0.0]), "nan"),
        (np.array([0, 0, np.inf, -1, 0, 1, 0.0]), "inf"),
        (np.zeros(6), "shape"),
        (np.array(["a"] * 7), "dtype"),
        (np.array([0, 0, 0, 0.5, 0, 1, 0.0]), "outside the limits"),
    ],
)
def test_bad_configuration_is_rejected_with_a_named_error(panda, bad, match):
    with pytest.raises(ValueError, match=match):
        panda.tcp_pose(bad)
    with pytest.raises(ValueError, match=match):
        panda.fk(np.atleast_2d(bad) if bad.shape == (7,) else bad[None, :])


def test_bad_pose_and_batch_shapes(panda):
    target = panda.tcp_pose(mofeas.HOME)
    target[0, 3] = np.nan
    with pytest.raises(ValueError, match="nan"):
        panda.ik(target)
    with pytest.raises(ValueError, match="shape"):
        panda.ik(np.eye(3))
    with pytest.raises(ValueError, match="orthonormal"):
        panda.ik(np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match="shape"):
        panda.fk(np.zeros((5, 6)))
    with pytest.raises(ValueError, match="shape"):
        panda.ik_batch(np.zeros((2, 3, 4)))


def test_bad_urdf_files_name_the_file(tmp_path):
    with pytest.raises(mofeas.FileFormatError, match="not found"):
        mofeas.RobotModel.load(str(tmp_path / "missing.urdf"))
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(mofeas.FileFormatError, match="broken.urdf"):
        mofeas.RobotModel.load(str(broken))
    with pytest.raises(mofeas.FileFormatError, match="unknown tip link"):
        mofeas.RobotModel.load(str(mofeas.asset_dir() / "urdf" / "panda.urdf"), tip_link="panda_nope")


def test_relative_mesh_paths_resolve(tmp_path):
    import shutil

    shutil.copytree(mofeas.asset_dir() / "meshes", tmp_path / "meshes")
    text = (mofeas.asset_dir() / "urdf" / "panda.urdf").read_text()
    (tmp_path / "panda.urdf").write_text(text.replace("package://panda_description/", ""))
    robot = mofeas.RobotModel.load(str(tmp_path / "panda.urdf"))
    np.testing.assert_allclose(robot.tcp_pose(mofeas.HOME), mofeas.load_panda().tcp_pose(mofeas.HOME))
