// SPDX-License-Identifier: Apache-2.0
// Bindings for mofeas::planning: settings, and one RRT-Connect query in a point-cloud scene.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <limits>
#include <map>
#include <mutex>
#include <tuple>

#include "mofeas/collision/checker.hpp"
#include "mofeas/collision/scene.hpp"
#include "mofeas/common/error.hpp"
#include "mofeas/planning/rrt_connect.hpp"
#include "mofeas/robot/robot_model.hpp"
#include "numpy_convert.hpp"

namespace mofeas::bindings {

using planning::RrtConnectSettings;

/// One RobotGeometry per model, built on first use (meshes are loaded once per process).
std::shared_ptr<const collision::RobotGeometry> geometry_for(const std::shared_ptr<robot::RobotModel>& model) {
  static std::mutex mutex;
  static std::map<const robot::RobotModel*,
                  std::pair<std::weak_ptr<robot::RobotModel>, std::shared_ptr<const collision::RobotGeometry>>>
      cache;
  std::lock_guard<std::mutex> lock(mutex);
  auto it = cache.find(model.get());
  if (it != cache.end() && !it->second.first.expired()) return it->second.second;
  auto geometry = collision::RobotGeometry::build(model);
  cache[model.get()] = {model, geometry};
  return geometry;
}

collision::PointMatrix as_points(const py::handle& object, const char* name) {
  auto array = as_float64(object, name, {-1, 3});
  return Eigen::Map<const collision::PointMatrix>(array.data(), array.shape(0), 3);
}

void bind_planning(py::module_& m) {
  py::class_<RrtConnectSettings>(m, "RrtConnectSettings", "RRT-Connect settings (iteration budget, resolutions).")
      .def(py::init<>())
      .def_readwrite("max_iterations", &RrtConnectSettings::max_iterations)
      .def_readwrite("time_limit_s", &RrtConnectSettings::time_limit_s)
      .def_readwrite("range_rad", &RrtConnectSettings::range_rad)
      .def_readwrite("motion_check_resolution_rad", &RrtConnectSettings::motion_check_resolution_rad)
      .def_readwrite("path_check_resolution_rad", &RrtConnectSettings::path_check_resolution_rad)
      .def_readwrite("simplify", &RrtConnectSettings::simplify)
      .def_readwrite("certified_edges", &RrtConnectSettings::certified_edges)
      .def_readwrite("remember_valid_states", &RrtConnectSettings::remember_valid_states)
      .def_readwrite("profile", &RrtConnectSettings::profile)
      .def_readwrite("keep_trees", &RrtConnectSettings::keep_trees);

  m.def(
      "plan_rrt_connect",
      [](const std::shared_ptr<robot::RobotModel>& model, const py::handle& points, const py::handle& start,
         const py::handle& goal, std::uint64_t seed, const RrtConnectSettings& settings, double opening_m,
         const py::handle& table_plane, double resolution_m, const py::handle& blocked_joint, bool leaf_test) {
        const collision::PointMatrix cloud = as_points(points, "points");
        const Eigen::VectorXd q0 = as_vector(start, "start", model->dof());
        const Eigen::VectorXd q1 = as_vector(goal, "goal", model->dof());
        if (!(opening_m >= 0.0 && opening_m <= model->max_opening()))
          throw mofeas::InvalidInput("opening_m = " + std::to_string(opening_m) + " is outside [0, " +
                                     std::to_string(model->max_opening()) + "]");
        collision::SceneSettings scene_settings;
        scene_settings.resolution_m = resolution_m;
        if (!table_plane.is_none()) scene_settings.table_plane = as_vector(table_plane, "table_plane", 4);
        // Benchmark aid: configurations with q[joint] strictly inside (lo, hi) also count as invalid, which
        // makes a query with no solution (a wall across joint space) that spends the whole budget.
        int blocked = -1;
        double blocked_lo = 0.0, blocked_hi = 0.0;
        if (!blocked_joint.is_none()) {
          auto spec = blocked_joint.cast<std::tuple<int, double, double>>();
          blocked = std::get<0>(spec);
          blocked_lo = std::get<1>(spec);
          blocked_hi = std::get<2>(spec);
          if (blocked < 0 || blocked >= model->dof())
            throw mofeas::InvalidInput("blocked_joint: joint index " + std::to_string(blocked) + " is out of range");
        }
        planning::PlanResult result;
        std::uint64_t exact_before = 0, exact_tests = 0;
        {
          py::gil_scoped_release release;
          auto geometry = geometry_for(model);
          auto scene = collision::Scene::from_points(cloud, scene_settings);
          collision::CheckerSettings checker_settings;
          checker_settings.leaf_test = leaf_test;
          collision::CollisionChecker checker(geometry, scene, checker_settings);
          planning::RrtConnectPlanner planner(
              model->lower_limits(), model->upper_limits(),
              [&](const double* q) {
                if (blocked >= 0 && q[blocked] > blocked_lo && q[blocked] < blocked_hi) return false;
                return checker.is_valid_unchecked(q, opening_m);
              },
              settings,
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
          exact_before = checker.exact_tests();
          result = planner.plan(q0, q1, seed);
          exact_tests = checker.exact_tests() - exact_before;
        }
        py::array_t<double> path(
            {static_cast<py::ssize_t>(result.path.size()), static_cast<py::ssize_t>(model->dof())});
        for (std::size_t i = 0; i < result.path.size(); ++i)
          for (int j = 0; j < model->dof(); ++j) path.mutable_at(i, j) = result.path[i][j];
        py::dict out;
        out["status"] = planning::to_string(result.status);
        out["success"] = result.success();
        out["iterations"] = result.iterations;
        out["path"] = path;
        out["time_s"] = result.time_s;
        out["cpu_time_s"] = result.cpu_time_s;
        out["validity_queries"] = result.stats.validity_queries;
        out["memo_hits"] = result.stats.memo_hits;
        out["certificate_queries"] = result.stats.certificate_queries;
        out["certified_states"] = result.stats.certified_states;
        out["exact_tests"] = exact_tests;
        out["collision_time_s"] = result.stats.collision_time_s;
        out["nn_time_s"] = result.stats.nn_time_s;
        out["start_tree"] = result.stats.start_tree;
        out["goal_tree"] = result.stats.goal_tree;
        return out;
      },
      py::arg("robot"), py::arg("points"), py::arg("start"), py::arg("goal"), py::arg("seed") = 0,
      py::arg("settings") = RrtConnectSettings{}, py::arg("opening_m") = 0.0, py::arg("table_plane") = py::none(),
      py::arg("resolution_m") = 0.01, py::arg("blocked_joint") = py::none(), py::arg("leaf_test") = true,
      "RRT-Connect from start to goal among the points (robot base frame). Returns a dict: status, success, "
      "iterations, path [N, dof], time_s, and the work counters (validity_queries, memo_hits, certificate_queries, "
      "certified_states, exact_tests; with settings.profile collision_time_s, nn_time_s, start_tree, goal_tree). "
      "The GIL is released while planning.");
}

}  // namespace mofeas::bindings
