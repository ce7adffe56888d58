# SPDX-License-Identifier: Apache-2.0
"""RRT-Connect in a scene (mofeas.plan), checked with the independent collision path (is_valid_batch)."""

from __future__ import annotations

import mofeas
import numpy as np
import pytest
from labelling_scenes import blob


def _goal():
    goal = np.array(mofeas.HOME)
    goal[[0, 1, 3]] += [1.2, 0.4, 0.5]
    return goal


def test_plan_around_a_blob_is_valid_at_fine_resolution(panda):
    # A ball of points where the hand passes on the straight joint-space line.
    middle = 0.5 * (np.array(mofeas.HOME) + _goal())
    center = panda.fk(middle[None])[0][:3, 3]
    points = blob(center, 0.05)
    scene = mofeas.Scene.from_points(points)
    checker = mofeas.CollisionChecker(panda, scene)
    line = np.linspace(mofeas.HOME, _goal(), 200)
    assert not checker.is_valid_batch(line, 0.0).all()  # the straight line is blocked
    out = mofeas.plan(panda, points, mofeas.HOME, _goal(), 4)
    assert out.success, out.status
    path = out.path
    np.testing.assert_allclose(path[0], mofeas.HOME)
    np.testing.assert_allclose(path[-1], _goal())
    dense = np.concatenate(
        [
            np.linspace(a, b, int(np.ceil(np.abs(b - a).max() / 0.005)) + 1)
            for a, b in zip(path[:-1], path[1:])
        ]
    )
    assert checker.is_valid_batch(dense, 0.0).all()
    again = mofeas.plan(panda, points, mofeas.HOME, _goal(), 4)
    np.testing.assert_array_equal(again.path, path)  # per-query seed
    assert again.exact_tests == out.exact_tests and again.validity_queries == out.validity_queries > 0


def test_budget_is_exact_and_invalid_goal_is_caught(panda):
    settings = mofeas.ScenePlanSettings()
    settings.planner.max_iterations = 123
    settings.blocked_joint = mofeas.JointWall(0, 0.4, 0.6)
    points = np.array([[2.0, 2.0, 2.0]])
    out = mofeas.plan(panda, points, mofeas.HOME, _goal(), 1, settings)
    assert out.status == "budget_exhausted" and out.iterations == 123
    assert out.path.shape == (0, panda.dof)
    goal_points = panda.fk(_goal()[None])[0][:3, 3][None]
    out = mofeas.plan(panda, goal_points, mofeas.HOME, _goal(), 1)
    assert out.status == "invalid_goal" and out.iterations == 0
    with pytest.raises(ValueError, match="goal"):
        mofeas.plan(panda, points, mofeas.HOME, np.zeros(6), 1)


def test_plan_settings_are_validated_with_their_names(panda):
    points = np.array([[2.0, 2.0, 2.0]])
    for edit, match in (
        (
            lambda s: setattr(s.blocked_joint, "joint", panda.dof),
            r"ScenePlanSettings\.blocked_joint\.joint = 7",
        ),
        (
            lambda s: setattr(s.planner, "max_iterations", 0),
            r"ScenePlanSettings\.planner\.max_iterations = 0",
        ),
        (lambda s: setattr(s.scene, "resolution_m", 0.5), r"ScenePlanSettings\.scene\.resolution_m = 0\.5"),
        (lambda s: setattr(s.checker, "early_out_margin_m", -1.0), r"checker\.early_out_margin_m = -1"),
        (lambda s: setattr(s.geometry, "max_spheres_per_link", 0), r"geometry\.max_spheres_per_link = 0"),
    ):
        settings = mofeas.ScenePlanSettings()
        edit(settings)
        with pytest.raises(mofeas.InvalidInputError, match=match):
            mofeas.plan(panda, points, mofeas.HOME, _goal(), 1, settings)


def test_plan_keeps_its_trees_when_asked(panda):
    settings = mofeas.ScenePlanSettings()
    settings.planner.keep_trees = True
    settings.planner.max_iterations = 50
    settings.blocked_joint = mofeas.JointWall(0, 0.4, 0.6)
    out = mofeas.plan(panda, np.array([[2.0, 2.0, 2.0]]), mofeas.HOME, _goal(), 1, settings)
    states, parent, tag = out.tree_states, out.tree_parent, out.tree_tag
    assert states.shape[1] == panda.dof and len(states) == len(parent) == len(tag) > 2
    assert set(tag.tolist()) == {1, 2} and (parent < np.arange(len(parent))).all()
    assert not ((states[:, 0] > 0.4) & (states[:, 0] < 0.6)).any()  # nothing inside the wall
