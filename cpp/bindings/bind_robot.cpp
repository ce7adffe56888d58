// SPDX-License-Identifier: Apache-2.0
// Bindings for mofeas::robot: conversion only.
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "mofeas/common/error.hpp"
#include "mofeas/robot/assets.hpp"
#include "mofeas/robot/ik.hpp"
#include "mofeas/robot/kinematics.hpp"
#include "mofeas/robot/robot_model.hpp"
#include "numpy_convert.hpp"

namespace mofeas::bindings {
namespace {

using robot::IkResult;
using robot::IkSettings;
using robot::Kinematics;
using robot::RobotModel;

}  // namespace

void bind_robot(py::module_& m) {
  py::class_<IkSettings>(m, "IkSettings", "Damped-least-squares IK settings (defaults: 1 mm, 0.01 rad).")
      .def(py::init<>())
      .def_readwrite("position_tolerance_m", &IkSettings::position_tolerance_m)
      .def_readwrite("orientation_tolerance_rad", &IkSettings::orientation_tolerance_rad)
      .def_readwrite("max_iterations", &IkSettings::max_iterations)
      .def_readwrite("max_restarts", &IkSettings::max_restarts)
      .def_readwrite("damping", &IkSettings::damping)
      .def_readwrite("max_step_rad", &IkSettings::max_step_rad);

  py::class_<IkResult>(m, "IkResult")
      .def_property_readonly("success", &IkResult::success)
      .def_property_readonly("status", [](const IkResult& r) { return robot::to_string(r.status); })
      .def_readonly("q", &IkResult::q)
      .def_readonly("iterations", &IkResult::iterations)
      .def_readonly("attempts", &IkResult::attempts)
      .def_readonly("position_error_m", &IkResult::position_error_m)
      .def_readonly("orientation_error_rad", &IkResult::orientation_error_rad)
      .def("__repr__", [](const IkResult& r) {
        return "IkResult(status=" + robot::to_string(r.status) + ", iterations=" + std::to_string(r.iterations) +
               ", attempts=" + std::to_string(r.attempts) + ")";
      });

  py::class_<robot::IkBatchResult>(m, "IkBatchResult",
                                   "RobotModel.ik_batch's results, one row or entry per target in the targets' "
                                   "order (read-only arrays).")
      .def_readonly("q", &robot::IkBatchResult::q, "(N, dof) float64: each item's best configuration.")
      .def_readonly("success", &robot::IkBatchResult::success, "(N,) bool: within both tolerances.")
      .def_readonly("iterations", &robot::IkBatchResult::iterations, "(N,) int32: iterations over all attempts.")
      .def_readonly("attempts", &robot::IkBatchResult::attempts, "(N,) int32: attempts used (1 + restarts).")
      .def_readonly("position_error_m", &robot::IkBatchResult::position_error_m, "(N,) float64, at q.")
      .def_readonly("orientation_error_rad", &robot::IkBatchResult::orientation_error_rad, "(N,) float64, at q.")
      .def("__len__", [](const robot::IkBatchResult& r) { return r.q.rows(); })
      .def("__repr__", [](const robot::IkBatchResult& r) {
        return "IkBatchResult(n=" + std::to_string(r.q.rows()) + ", solved=" + std::to_string(r.success.count()) + ")";
      });

  py::class_<RobotModel, std::shared_ptr<RobotModel>>(m, "RobotModel",
                                                      "A serial-chain robot from URDF (+SRDF); immutable.")
      .def_static(
          "load",
          [](const std::string& urdf, const std::string& srdf, const std::string& tip_link,
             const std::map<std::string, std::string>& package_dirs) {
            robot::RobotLoadOptions options;
            options.srdf_path = srdf;
            options.tip_link = tip_link;
            options.package_dirs = package_dirs;
            return std::make_shared<RobotModel>(RobotModel::load(urdf, options));
          },
          py::arg("urdf"), py::arg("srdf") = "", py::arg("tip_link") = "panda_hand_tcp",
          py::arg("package_dirs") = std::map<std::string, std::string>{})
      .def_static(
          "panda", [](const std::string& dir) { return std::make_shared<RobotModel>(robot::load_panda(dir)); },
          py::arg("description_dir") = "")
      .def_property_readonly("name", &RobotModel::name)
      .def_property_readonly("dof", &RobotModel::dof)
      .def_property_readonly("joint_names", &RobotModel::joint_names)
      .def_property_readonly("lower_limits", &RobotModel::lower_limits)
      .def_property_readonly("upper_limits", &RobotModel::upper_limits)
      .def_property_readonly("home", &RobotModel::home)
      .def_property_readonly("max_opening", &RobotModel::max_opening)
      .def_property_readonly("tip_link", [](const RobotModel& r) { return r.links()[r.tip_index()].name; })
      .def_property_readonly("link_names",
                             [](const RobotModel& r) {
                               std::vector<std::string> names;
                               for (const auto& link : r.links()) names.push_back(link.name);
                               return names;
                             })
      .def_property_readonly("collision_link_names",
                             [](const RobotModel& r) {
                               std::vector<std::string> names;
                               for (const auto& link : r.links())
                                 if (!link.collisions.empty()) names.push_back(link.name);
                               return names;
                             })
      .def_property_readonly("allowed_collision_pairs",
                             [](const RobotModel& r) {
                               std::vector<std::pair<std::string, std::string>> pairs;
                               for (const auto& [a, b] : r.allowed_collision_pairs())
                                 pairs.emplace_back(r.links()[a].name, r.links()[b].name);
                               return pairs;
                             })
      .def("link_index", &RobotModel::link_index, py::arg("name"))
      .def(
          "within_limits",
          [](const RobotModel& r, const py::handle& q) { return r.within_limits(as_vector(q, "q", r.dof())); },
          py::arg("q"))
      .def(
          "link_poses",
          [](const RobotModel& r, const py::handle& q_in, double opening_m) {
            const Eigen::VectorXd q = as_vector(q_in, "q", r.dof());
            if (!(opening_m >= 0.0 && opening_m <= r.max_opening()))
              throw mofeas::InvalidInput("opening_m = " + std::to_string(opening_m) + " is outside [0, " +
                                         std::to_string(r.max_opening()) + "]");
            return poses_to_numpy(Kinematics(r).link_poses(q, opening_m));
          },
          py::arg("q"), py::arg("opening_m") = 0.0, "World pose of every link, shape (L, 4, 4), order of link_names.")
      .def(
          "tcp_pose",
          [](const RobotModel& r, const py::handle& q) {
            return pose_to_numpy(Kinematics(r).tcp_pose(as_vector(q, "q", r.dof())));
          },
          py::arg("q"))
      .def(
          "fk",
          [](const RobotModel& r, const py::handle& q_in) {
            auto q = as_float64(q_in, "q", {-1, r.dof()});
            const Eigen::Map<const robot::ConfigurationMatrix> rows(q.data(), q.shape(0), r.dof());
            std::vector<Eigen::Isometry3d> poses;
            {
              py::gil_scoped_release release;
              poses = Kinematics(r).tcp_poses(rows);
            }
            return poses_to_numpy(poses);
          },
          py::arg("q"), "Batch TCP poses: q (N, dof) -> (N, 4, 4). Releases the GIL.")
      .def(
          "jacobian",
          [](const RobotModel& r, const py::handle& q) {
            return Eigen::MatrixXd(Kinematics(r).jacobian(as_vector(q, "q", r.dof())));
          },
          py::arg("q"), "Geometric TCP Jacobian in the base frame, (6, dof): linear rows first.")
      .def(
          "ik",
          [](const RobotModel& r, const py::handle& target, std::uint64_t seed, const py::object& initial,
             const IkSettings& settings) {
            const Eigen::Isometry3d pose = as_pose(target, "target");
            Eigen::VectorXd init;
            if (!initial.is_none()) init = as_vector(initial, "initial", r.dof());
            py::gil_scoped_release release;
            return robot::solve_ik(Kinematics(r), pose, settings, seed, initial.is_none() ? nullptr : &init);
          },
          py::arg("target"), py::arg("seed") = 0, py::arg("initial") = py::none(),
          py::arg_v("settings", IkSettings{}, "IkSettings()"),
          "IK of one TCP pose (4, 4): the first attempt starts from `initial` (default: home), restarts from "
          "random configurations drawn with `seed`. Releases the GIL.")
      .def(
          "ik_batch",
          [](const RobotModel& r, const py::handle& targets_in, std::uint64_t seed, const IkSettings& settings) {
            const std::vector<Eigen::Isometry3d> targets = as_poses(targets_in, "targets");
            py::gil_scoped_release release;
            return robot::solve_ik_batch(Kinematics(r), targets, settings, seed);
          },
          py::arg("targets"), py::arg("seed") = 0, py::arg_v("settings", IkSettings{}, "IkSettings()"),
          "Batch IK: targets (N, 4, 4) -> IkBatchResult. Item i uses a seed derived from (seed, i). Releases the GIL.");
}

}  // namespace mofeas::bindings
