# SPDX-License-Identifier: Apache-2.0
"""RRT-Connect through the bindings, checked with the independent collision path (is_valid_batch)."""

from __future__ import annotations

import mofeas
import numpy as np
import pytest
from labelling_scenes import blob
from mofeas import _core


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
    out = _core.plan_rrt_connect(panda, points, mofeas.HOME, _goal(), 4)
    assert out["success"], out["status"]
    path = out["path"]
    np.testing.assert_allclose(path[0], mofeas.HOME)
    np.testing.assert_allclose(path[-1], _goal())
    dense = np.concatenate(
        [
            np.linspace(a, b, int(np.ceil(np.abs(b - a).max() / 0.005)) + 1)
            for a, b in zip(path[:-1], path[1:])
        ]
    )
    assert checker.is_valid_batch(dense, 0.0).all()
    again = _core.plan_rrt_connect(panda, points, mofeas.HOME, _goal(), 4)
    np.testing.assert_array_equal(again["path"], path)  # per-query seed


def test_budget_is_exact_and_invalid_goal_is_caught(panda):
    settings = mofeas.RrtConnectSettings()
    settings.max_iterations = 123
    points = np.array([[2.0, 2.0, 2.0]])
    out = _core.plan_rrt_connect(
        panda, points, mofeas.HOME, _goal(), 1, settings, 0.0, None, 0.01, (0, 0.4, 0.6)
    )
    assert out["status"] == "budget_exhausted" and out["iterations"] == 123
    goal_points = panda.fk(_goal()[None])[0][:3, 3][None]
    out = _core.plan_rrt_connect(panda, goal_points, mofeas.HOME, _goal(), 1)
    assert out["status"] == "invalid_goal" and out["iterations"] == 0
    with pytest.raises(ValueError, match="goal"):
        _core.plan_rrt_connect(panda, points, mofeas.HOME, np.zeros(6), 1)
