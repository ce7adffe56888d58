// SPDX-License-Identifier: Apache-2.0
// Bindings for mofeas::planning: settings, and one RRT-Connect query in a point-cloud scene.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <map>
#include <mutex>
#include <tuple>

#include "mofeas/collision/checker.hpp"
#include "mofeas/collision/scene.hpp"
#include "mofeas/planning/rrt_connect.hpp"
#include "mofeas/robot/robot_model.hpp"
#include "numpy_convert.hpp"

namespace mofeas::bindings {

using planning::RrtConnectSettings;

/// One RobotGeometry per model, built on first use (meshes are loaded once per process).
std::shared_ptr<const collision::RobotGeometry> geometry_for(const std::shared_ptr<robot::RobotModel>& model) {
  static std::mutex mutex;
  static std::map<const robot::RobotModel*, std::pair<std::weak_ptr<robot::RobotModel>,
                                                      std::shared_ptr<const collision::RobotGeometry>>> cache;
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
      .def_readwrite("simplify", &RrtConnectSettings::simplify);

  m.def(
      "plan_rrt_connect",
      [](const std::shared_ptr<robot::RobotModel>& model, const py::handle& points, const py::handle& start,
         const py::handle& goal, std::uint64_t seed, const RrtConnectSettings& settings, double opening_m,
         const py::handle& table_plane, double resolution_m, const py::handle& blocked_joint) {
        const collision::PointMatrix cloud = as_points(points, "points");
        const Eigen::VectorXd q0 = as_vector(start, "start", model->dof());
        const Eigen::VectorXd q1 = as_vector(goal, "goal", model->dof());
        if (!(opening_m >= 0.0 && opening_m <= model->max_opening()))
          throw py::value_error("opening_m = " + std::to_string(opening_m) + " is outside [0, " +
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
            throw py::value_error("blocked_joint: joint index " + std::to_string(blocked) + " is out of range");
        }
        planning::PlanResult result;
        {
          py::gil_scoped_release release;
          auto geometry = geometry_for(model);
          auto scene = collision::Scene::from_points(cloud, scene_settings);
          collision::CollisionChecker checker(geometry, scene);
          planning::RrtConnectPlanner planner(
              model->lower_limits(), model->upper_limits(),
              [&](const double* q) {
                if (blocked >= 0 && q[blocked] > blocked_lo && q[blocked] < blocked_hi) return false;
                return checker.is_valid_unchecked(q, opening_m);
              },
              settings);
          result = planner.plan(q0, q1, seed);
        }
        py::array_t<double> path({static_cast<py::ssize_t>(result.path.size()), static_cast<py::ssize_t>(model->dof())});
        for (std::size_t i = 0; i < result.path.size(); ++i)
          for (int j = 0; j < model->dof(); ++j) path.mutable_at(i, j) = result.path[i][j];
        py::dict out;
        out["status"] = planning::to_string(result.status);
        out["success"] = result.success();
        out["iterations"] = result.iterations;
        out["path"] = path;
        out["time_s"] = result.time_s;
        return out;
      },
      py::arg("robot"), py::arg("points"), py::arg("start"), py::arg("goal"), py::arg("seed") = 0,
      py::arg("settings") = RrtConnectSettings{}, py::arg("opening_m") = 0.0, py::arg("table_plane") = py::none(),
      py::arg("resolution_m") = 0.01, py::arg("blocked_joint") = py::none(),
      "RRT-Connect from start to goal among the points (robot base frame). Returns a dict: status, success, "
      "iterations, path [N, dof], time_s. The GIL is released while planning.");
}

}  // namespace mofeas::bindings
