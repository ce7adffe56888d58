// SPDX-License-Identifier: Apache-2.0
// One RRT-Connect query in a point-cloud scene: the scene, the collision checker and the planner composed.
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <memory>
#include <string>

#include "mofeas/collision/checker.hpp"
#include "mofeas/collision/scene.hpp"
#include "mofeas/common/interrupt.hpp"
#include "mofeas/planning/rrt_connect.hpp"
#include "mofeas/robot/robot_model.hpp"

namespace mofeas::planning {

/// A wall across joint space, for benchmarks: configurations with q[joint] strictly inside (lower, upper)
/// count as invalid too, which makes a query with no solution that spends the whole budget.
struct JointWall {
  int joint = -1;  ///< -1: no wall.
  double lower = 0.0;
  double upper = 0.0;
};

/// Every knob of plan_in_scene().
struct ScenePlanSettings {
  RrtConnectSettings planner;
  collision::SceneSettings scene;        ///< How the points become the obstacle (resolution, table plane).
  collision::CheckerSettings checker;    ///< The collision checker's levers (same verdicts either way).
  collision::GeometrySettings geometry;  ///< The robot's collision geometry (collision::shared_geometry).
  double opening_m = 0.0;                ///< The finger opening held during the motion.
  JointWall blocked_joint;

  /// Valid ranges: opening_m in [0, model.max_opening()], a wall's joint in [-1, dof) with finite
  /// lower <= upper, and the nested structs' own (planner., scene., checker., geometry.). Throws
  /// mofeas::InvalidInput naming `prefix` + the field, the value and the range. plan_in_scene() calls it.
  void validate(const robot::RobotModel& model, const std::string& prefix = "ScenePlanSettings.") const;
};

/// What plan_in_scene() found and spent.
struct ScenePlanResult {
  PlanResult plan;
  int dof = 0;                    ///< The robot's joints: the width of plan.path and plan.tree_states rows.
  std::uint64_t exact_tests = 0;  ///< FCL narrow-phase tests the query ran (CollisionChecker::exact_tests).
};

/// RRT-Connect from `start` to `goal` among `points` (robot base frame, one occupied voxel each): builds the
/// Scene, a CollisionChecker on collision::shared_geometry(model, settings.geometry) and an RrtConnectPlanner
/// whose validity is the checker's (and the wall's), with the checker's free extent as the motion certificate,
/// then runs one plan(start, goal, seed). The result depends only on the inputs and `seed`. Validates the
/// settings and the sizes of start and goal first (InvalidInput). Thread-safe (each call builds its own
/// checker and planner).
ScenePlanResult plan_in_scene(const std::shared_ptr<const robot::RobotModel>& model,
                              const collision::PointMatrix& points, const Eigen::VectorXd& start,
                              const Eigen::VectorXd& goal, std::uint64_t seed, const ScenePlanSettings& settings = {},
                              const Interrupt* interrupt = nullptr);

}  // namespace mofeas::planning
