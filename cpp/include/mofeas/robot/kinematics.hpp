// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <vector>

#include "mofeas/robot/robot_model.hpp"

namespace mofeas::robot {

using Jacobian = Eigen::Matrix<double, 6, Eigen::Dynamic>;

/// KDL-style forward kinematics over a RobotModel's serial chain.
///
/// Stateless apart from a reference to the model: every method is const and thread-safe.
/// Methods whose name ends in `_unchecked` skip input validation for hot loops (planner, collision).
class Kinematics {
 public:
  explicit Kinematics(const RobotModel& model) : model_(&model) {}
  const RobotModel& model() const { return *model_; }

  /// World (base-frame) pose of every link, indexed like model().links(). `opening_m` is the finger
  /// opening (both fingers together), clamped to [0, max_opening]. Validates q.
  std::vector<Eigen::Isometry3d> link_poses(const Eigen::VectorXd& q, double opening_m = 0.0) const;
  void link_poses_unchecked(const double* q, double opening_m, std::vector<Eigen::Isometry3d>& out) const;

  /// Pose of the tip (TCP) link. Validates q.
  Eigen::Isometry3d tcp_pose(const Eigen::VectorXd& q) const;
  Eigen::Isometry3d tcp_pose_unchecked(const double* q) const;
  /// TCP poses of every row of q (N, dof), in row order. Validates every row first (InvalidInput naming the
  /// row, "q[i]: ...").
  std::vector<Eigen::Isometry3d> tcp_poses(const Eigen::Ref<const ConfigurationMatrix>& q) const;

  /// Geometric Jacobian of the TCP in the base frame: rows 0-2 linear velocity, rows 3-5 angular.
  Jacobian jacobian(const Eigen::VectorXd& q) const;
  void tcp_pose_and_jacobian_unchecked(const double* q, Eigen::Isometry3d& tcp, Jacobian& jac) const;

 private:
  const RobotModel* model_;
};

}  // namespace mofeas::robot
