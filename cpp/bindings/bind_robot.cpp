// SPDX-License-Identifier: Apache-2.0
// Bindings for mofeas::robot: conversion only.
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "mofeas/common/error.hpp"
#include "mofeas/common/random.hpp"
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

// Per-item seeds for batch IK: a splitmix64 step keeps neighbouring items decorrelated.
using common::item_seed;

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
            const auto poses = Kinematics(r).link_poses(q, opening_m);
            py::array_t<double> out({static_cast<py::ssize_t>(poses.size()), py::ssize_t{4}, py::ssize_t{4}});
            auto view = out.mutable_unchecked<3>();
            for (size_t i = 0; i < poses.size(); ++i)
              for (int a = 0; a < 4; ++a)
                for (int b = 0; b < 4; ++b) view(i, a, b) = poses[i].matrix()(a, b);
            return out;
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
            const py::ssize_t n = q.shape(0);
            for (py::ssize_t i = 0; i < n; ++i)
              r.check_configuration(Eigen::Map<const Eigen::VectorXd>(q.data(i, 0), r.dof()));
            py::array_t<double> out({n, py::ssize_t{4}, py::ssize_t{4}});
            double* dst = out.mutable_data();
            const double* src = q.data();
            {
              py::gil_scoped_release release;
              const Kinematics kinematics(r);
              for (py::ssize_t i = 0; i < n; ++i) {
                const Eigen::Isometry3d pose = kinematics.tcp_pose_unchecked(src + i * r.dof());
                Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(dst + 16 * i) = pose.matrix();
              }
            }
            return out;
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
          py::arg("target"), py::arg("seed") = 0, py::arg("initial") = py::none(), py::arg("settings") = IkSettings{})
      .def(
          "ik_batch",
          [](const RobotModel& r, const py::handle& targets_in, std::uint64_t seed, const IkSettings& settings) {
            auto targets = as_float64(targets_in, "targets", {-1, 4, 4});
            const py::ssize_t n = targets.shape(0);
            std::vector<Eigen::Isometry3d> poses(n);
            for (py::ssize_t i = 0; i < n; ++i) {
              poses[i].matrix() = Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(targets.data(i, 0, 0));
              if ((poses[i].matrix().row(3) - Eigen::RowVector4d(0, 0, 0, 1)).norm() > 1e-9)
                throw mofeas::InvalidInput("targets[" + std::to_string(i) +
                                           "]: last row of a 4x4 pose must be [0, 0, 0, 1]");
            }
            settings.validate();
            py::array_t<double> q_out({n, static_cast<py::ssize_t>(r.dof())});
            py::array_t<bool> success(n);
            py::array_t<int> iterations(n);
            py::array_t<double> position_error(n), orientation_error(n);
            {
              py::gil_scoped_release release;
              const Kinematics kinematics(r);
              for (py::ssize_t i = 0; i < n; ++i) {
                const IkResult result = robot::solve_ik(kinematics, poses[i], settings, item_seed(seed, i));
                Eigen::Map<Eigen::VectorXd>(q_out.mutable_data(i, 0), r.dof()) = result.q;
                success.mutable_at(i) = result.success();
                iterations.mutable_at(i) = result.iterations;
                position_error.mutable_at(i) = result.position_error_m;
                orientation_error.mutable_at(i) = result.orientation_error_rad;
              }
            }
            py::dict out;
            out["q"] = q_out;
            out["success"] = success;
            out["iterations"] = iterations;
            out["position_error_m"] = position_error;
            out["orientation_error_rad"] = orientation_error;
            return out;
          },
          py::arg("targets"), py::arg("seed") = 0, py::arg("settings") = IkSettings{},
          "Batch IK: targets (N, 4, 4). Item i uses a seed derived from (seed, i). Releases the GIL.");
}

}  // namespace mofeas::bindings
