// SPDX-License-Identifier: Apache-2.0
#include "mofeas/planning/plan_in_scene.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "mofeas/common/error.hpp"
#include "mofeas/common/validate.hpp"

namespace mofeas::planning {

void ScenePlanSettings::validate(const robot::RobotModel& model, const std::string& prefix) const {
  if (!(opening_m >= 0.0 && opening_m <= model.max_opening()))
    common::bad_setting(prefix, "opening_m", opening_m,
                        "in [0, " + common::format_value(model.max_opening()) + "] m (the robot's largest opening)");
  if (blocked_joint.joint < -1 || blocked_joint.joint >= model.dof())
    common::bad_setting(prefix, "blocked_joint.joint", blocked_joint.joint,
                        "-1 (no wall) or a joint index in [0, " + std::to_string(model.dof() - 1) + "]");
  if (blocked_joint.joint >= 0) {
    if (!std::isfinite(blocked_joint.lower))
      common::bad_setting(prefix, "blocked_joint.lower", blocked_joint.lower, "finite");
    if (!(std::isfinite(blocked_joint.upper) && blocked_joint.upper >= blocked_joint.lower))
      common::bad_setting(prefix, "blocked_joint.upper", blocked_joint.upper, "finite and >= blocked_joint.lower");
  }
  planner.validate(prefix + "planner.");
  scene.validate(prefix + "scene.");
  checker.validate(prefix + "checker.");
  geometry.validate(prefix + "geometry.");
}

ScenePlanResult plan_in_scene(const std::shared_ptr<const robot::RobotModel>& model,
                              const collision::PointMatrix& points, const Eigen::VectorXd& start,
                              const Eigen::VectorXd& goal, std::uint64_t seed, const ScenePlanSettings& settings,
                              const Interrupt* interrupt) {
  if (!model) throw InvalidInput("plan_in_scene: model is null");
  settings.validate(*model);
  const int dof = model->dof();
  if (start.size() != dof || goal.size() != dof)
    throw InvalidInput("plan_in_scene: start has " + std::to_string(start.size()) + " and goal " +
                       std::to_string(goal.size()) + " values; robot '" + model->name() + "' has " +
                       std::to_string(dof) + " joints");
  const std::shared_ptr<const collision::RobotGeometry> geometry = collision::shared_geometry(model, settings.geometry);
  const std::shared_ptr<const collision::Scene> scene = collision::Scene::from_points(points, settings.scene);
  collision::CollisionChecker checker(geometry, scene, settings.checker);
  const int blocked = settings.blocked_joint.joint;
  const double blocked_lo = settings.blocked_joint.lower, blocked_hi = settings.blocked_joint.upper;
  const double opening_m = settings.opening_m;
  RrtConnectPlanner planner(
      model->lower_limits(), model->upper_limits(),
      [&](const double* q) {
        if (blocked >= 0 && q[blocked] > blocked_lo && q[blocked] < blocked_hi) return false;
        return checker.is_valid_unchecked(q, opening_m);
      },
      settings.planner,
      [&](const double* q, const double* direction) {
        double wall = std::numeric_limits<double>::infinity();
        if (blocked >= 0) {
          if (q[blocked] > blocked_lo && q[blocked] < blocked_hi) return -1.0;
          // |t| up to the distance to the wall along the direction (either side, conservative)
          const double gap = q[blocked] <= blocked_lo ? blocked_lo - q[blocked] : q[blocked] - blocked_hi;
          if (direction[blocked] != 0.0) wall = gap / std::abs(direction[blocked]);
        }
        const double tau = checker.free_extent_unchecked(q, direction, opening_m);
        return tau < 0 ? tau : std::min(tau, wall);
      });
  ScenePlanResult result;
  result.dof = dof;
  const std::uint64_t exact_before = checker.exact_tests();
  result.plan = planner.plan(start, goal, seed, interrupt);
  result.exact_tests = checker.exact_tests() - exact_before;
  return result;
}

}  // namespace mofeas::planning
