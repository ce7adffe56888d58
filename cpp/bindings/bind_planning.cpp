// SPDX-License-Identifier: Apache-2.0
// Bindings for mofeas::planning: settings, and one RRT-Connect query in a point-cloud scene (conversion only).
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <vector>

#include "mofeas/common/error.hpp"
#include "mofeas/planning/plan_in_scene.hpp"
#include "mofeas/planning/rrt_connect.hpp"
#include "mofeas/robot/robot_model.hpp"
#include "numpy_convert.hpp"

namespace mofeas::bindings {

using planning::JointWall;
using planning::RrtConnectSettings;
using planning::ScenePlanResult;
using planning::ScenePlanSettings;

namespace {
py::array_t<int> int_array(const std::vector<int>& v) {
  py::array_t<int> out(static_cast<py::ssize_t>(v.size()));
  std::copy(v.begin(), v.end(), out.mutable_data());
  return out;
}
}  // namespace

void bind_planning(py::module_& m) {
  py::class_<RrtConnectSettings>(m, "RrtConnectSettings", "RRT-Connect settings (iteration budget, resolutions).")
      .def(py::init<>())
      .def_readwrite("max_iterations", &RrtConnectSettings::max_iterations,
                     "Iteration budget: the random samples RRT-Connect may draw.")
      .def_readwrite("time_limit_s", &RrtConnectSettings::time_limit_s,
                     "Wall-clock safety cap (s), OR'd with the budget; >= 1e6 or inf: none.")
      .def_readwrite("range_rad", &RrtConnectSettings::range_rad, "Largest extension step (rad); 0: OMPL's default.")
      .def_readwrite("motion_check_resolution_rad", &RrtConnectSettings::motion_check_resolution_rad,
                     "Edge check spacing while planning (rad).")
      .def_readwrite("path_check_resolution_rad", &RrtConnectSettings::path_check_resolution_rad,
                     "Spacing of the found path's re-validation (rad).")
      .def_readwrite("simplify", &RrtConnectSettings::simplify, "Shortcut the validated path.")
      .def_readwrite("certified_edges", &RrtConnectSettings::certified_edges,
                     "Skip edge states a checked state's certificate covers (same verdicts).")
      .def_readwrite("remember_valid_states", &RrtConnectSettings::remember_valid_states,
                     "Answer repeated validity queries from a memo (same verdicts).")
      .def_readwrite("profile", &RrtConnectSettings::profile, "Collect the timings and tree sizes.")
      .def_readwrite("keep_trees", &RrtConnectSettings::keep_trees, "Keep the last search's trees in the result.")
      .def("validate", &RrtConnectSettings::validate, py::arg("prefix") = "RrtConnectSettings.");

  py::class_<JointWall>(m, "JointWall",
                        "Benchmark aid: configurations with q[joint] strictly inside (lower, upper) count as invalid "
                        "(a query with no solution spends the whole budget). joint -1: no wall.")
      .def(py::init([](int joint, double lower, double upper) { return JointWall{joint, lower, upper}; }),
           py::arg("joint") = JointWall{}.joint, py::arg("lower") = JointWall{}.lower,
           py::arg("upper") = JointWall{}.upper)
      .def_readwrite("joint", &JointWall::joint)
      .def_readwrite("lower", &JointWall::lower)
      .def_readwrite("upper", &JointWall::upper)
      .def("__repr__", [](const JointWall& w) {
        return "JointWall(joint=" + std::to_string(w.joint) + ", lower=" + float_repr(w.lower) +
               ", upper=" + float_repr(w.upper) + ")";
      });

  py::class_<ScenePlanSettings>(m, "ScenePlanSettings",
                                "Every knob of plan(): the planner's, the scene's, the checker's, the robot "
                                "geometry's, the finger opening and an optional joint wall. Nested settings are "
                                "edited in place (s.planner.max_iterations = 500).")
      .def(py::init<>())
      .def_readwrite("planner", &ScenePlanSettings::planner, "RrtConnectSettings")
      .def_readwrite("scene", &ScenePlanSettings::scene, "SceneSettings: resolution, table plane, distance field.")
      .def_readwrite("checker", &ScenePlanSettings::checker, "CheckerSettings: early-out, leaf test, self collision.")
      .def_readwrite("geometry", &ScenePlanSettings::geometry, "GeometrySettings of the robot's shared geometry.")
      .def_readwrite("opening_m", &ScenePlanSettings::opening_m, "Finger opening held during the motion (m).")
      .def_readwrite("blocked_joint", &ScenePlanSettings::blocked_joint, "JointWall (joint -1: none).")
      .def("validate", &ScenePlanSettings::validate, py::arg("robot"), py::arg("prefix") = "ScenePlanSettings.");

  py::class_<ScenePlanResult>(m, "ScenePlanResult", "What plan() found and spent (read-only).")
      .def_property_readonly(
          "status", [](const ScenePlanResult& r) { return planning::to_string(r.plan.status); },
          "solved, invalid_start, invalid_goal, budget_exhausted, timeout, invalid_path or interrupted.")
      .def_property_readonly(
          "success", [](const ScenePlanResult& r) { return r.plan.success(); }, "status == 'solved'.")
      .def_property_readonly(
          "iterations", [](const ScenePlanResult& r) { return r.plan.iterations; },
          "Samples drawn, both searches together.")
      .def_property_readonly(
          "rejected_paths", [](const ScenePlanResult& r) { return r.plan.rejected_paths; },
          "Paths found with coarse edge checks that failed the fine re-validation.")
      .def_property_readonly(
          "path", [](const ScenePlanResult& r) { return rows_to_numpy(r.plan.path, r.dof); },
          "(N, dof) float64, start ... goal; no rows unless solved.")
      .def_property_readonly(
          "time_s", [](const ScenePlanResult& r) { return r.plan.time_s; }, "Wall-clock time of the search.")
      .def_property_readonly(
          "cpu_time_s", [](const ScenePlanResult& r) { return r.plan.cpu_time_s; }, "Its CPU time on its thread.")
      .def_property_readonly(
          "validity_queries", [](const ScenePlanResult& r) { return r.plan.stats.validity_queries; },
          "Validity function calls.")
      .def_property_readonly(
          "memo_hits", [](const ScenePlanResult& r) { return r.plan.stats.memo_hits; },
          "Validity queries answered by the memo of valid states.")
      .def_property_readonly(
          "certificate_queries", [](const ScenePlanResult& r) { return r.plan.stats.certificate_queries; },
          "Motion certificate calls.")
      .def_property_readonly(
          "certified_states", [](const ScenePlanResult& r) { return r.plan.stats.certified_states; },
          "Edge states proven valid by a certificate without a query.")
      .def_readonly("exact_tests", &ScenePlanResult::exact_tests, "FCL narrow-phase tests of this query.")
      .def_property_readonly(
          "collision_time_s", [](const ScenePlanResult& r) { return r.plan.stats.collision_time_s; },
          "settings.planner.profile: time inside the validity and certificate calls.")
      .def_property_readonly(
          "nn_time_s", [](const ScenePlanResult& r) { return r.plan.stats.nn_time_s; },
          "settings.planner.profile: time in nearest-neighbour search.")
      .def_property_readonly(
          "start_tree", [](const ScenePlanResult& r) { return r.plan.stats.start_tree; },
          "settings.planner.profile: start tree size at the end.")
      .def_property_readonly(
          "goal_tree", [](const ScenePlanResult& r) { return r.plan.stats.goal_tree; },
          "settings.planner.profile: goal tree size at the end.")
      .def_property_readonly(
          "tree_states", [](const ScenePlanResult& r) { return rows_to_numpy(r.plan.tree_states, r.dof); },
          "settings.planner.keep_trees: (T, dof) every tree vertex of the last search.")
      .def_property_readonly(
          "tree_parent", [](const ScenePlanResult& r) { return int_array(r.plan.tree_parent); },
          "keep_trees: (T,) each vertex's parent index, -1 for a root.")
      .def_property_readonly(
          "tree_tag", [](const ScenePlanResult& r) { return int_array(r.plan.tree_tag); },
          "keep_trees: (T,) 1 start tree, 2 goal tree.")
      .def("__repr__", [](const ScenePlanResult& r) {
        return "ScenePlanResult(status=" + planning::to_string(r.plan.status) +
               ", iterations=" + std::to_string(r.plan.iterations) + ", path=" + std::to_string(r.plan.path.size()) +
               " states)";
      });

  m.def(
      "plan",
      [](const std::shared_ptr<robot::RobotModel>& model, const py::handle& points_in, const py::handle& start,
         const py::handle& goal, std::uint64_t seed, const ScenePlanSettings& settings) {
        auto points = as_float64(points_in, "points", {-1, 3});
        const collision::PointMatrix cloud =
            Eigen::Map<const collision::PointMatrix>(points.data(), points.shape(0), 3);
        const Eigen::VectorXd q0 = as_vector(start, "start", model->dof());
        const Eigen::VectorXd q1 = as_vector(goal, "goal", model->dof());
        py::gil_scoped_release release;
        return planning::plan_in_scene(model, cloud, q0, q1, seed, settings);
      },
      py::arg("robot"), py::arg("points"), py::arg("start"), py::arg("goal"), py::arg("seed") = 0,
      py::arg_v("settings", ScenePlanSettings{}, "ScenePlanSettings()"),
      R"doc(RRT-Connect from `start` to `goal` (dof,) among `points` (N, 3), in the robot base frame.

The points become a Scene (one occupied voxel each; settings.scene: resolution, table plane), checked
by a CollisionChecker (settings.checker) on the robot's shared geometry (settings.geometry) with the
fingers at settings.opening_m; settings.planner holds the budget and resolutions. The result depends
only on the inputs and `seed`. Returns a ScenePlanResult (status, success, iterations, path (N, dof),
times and work counters). Raises InvalidInputError for bad shapes, values or settings. Releases the GIL.)doc");
}

}  // namespace mofeas::bindings
