// SPDX-License-Identifier: Apache-2.0
#include "mofeas/robot/kinematics.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "mofeas/common/error.hpp"

namespace mofeas::robot {
namespace {

inline Eigen::Isometry3d joint_motion(const Link& link, const double* q, double opening_m) {
  Eigen::Isometry3d motion = Eigen::Isometry3d::Identity();
  switch (link.joint_type) {
    case JointType::kFixed:
      break;
    case JointType::kArm:
      motion.linear() = Eigen::AngleAxisd(q[link.joint_index], link.axis).toRotationMatrix();
      break;
    case JointType::kFinger: {
      const double travel = std::clamp(0.5 * opening_m, link.finger_lower, link.finger_upper);
      motion.translation() = travel * link.axis;
      break;
    }
  }
  return motion;
}

}  // namespace

void Kinematics::link_poses_unchecked(const double* q, double opening_m, std::vector<Eigen::Isometry3d>& out) const {
  const auto& links = model_->links();
  out.resize(links.size());
  for (size_t i = 0; i < links.size(); ++i) {
    const Link& link = links[i];
    // joint_origin * joint_motion(...), without the products by zeros and ones (bit-identical: a fixed
    // joint's motion is the identity, an arm joint's has no translation).
    Eigen::Isometry3d local;
    if (link.joint_type == JointType::kFixed) {
      local = link.joint_origin;
    } else if (link.joint_type == JointType::kArm) {
      if (link.axis == Eigen::Vector3d::UnitZ()) {
        // Eigen's AngleAxis(q, z).toRotationMatrix() is [[c, -s, 0], [s, c, 0], [0, 0, (1 - c) + c]] (its
        // terms with the axis' zeros vanish exactly), and a product with it needs only its non-zero
        // entries: the same values, bit for bit (tests/cpp/test_robot.cpp compares them).
        const double angle = q[link.joint_index];
        const double s = std::sin(angle), c = std::cos(angle), d = (1.0 - c) + c;
        const Eigen::Matrix3d& a = link.joint_origin.linear();
        Eigen::Matrix3d r;
        r.col(0) = a.col(0) * c + a.col(1) * s;
        r.col(1) = a.col(0) * -s + a.col(1) * c;
        r.col(2) = a.col(2) * d;
        local.linear() = r;
      } else {
        local.linear() =
            link.joint_origin.linear() * Eigen::AngleAxisd(q[link.joint_index], link.axis).toRotationMatrix();
      }
      local.translation() = link.joint_origin.translation();
      local.makeAffine();
    } else {
      local = link.joint_origin * joint_motion(link, q, opening_m);
    }
    out[i] = link.parent < 0 ? local : out[link.parent] * local;
  }
}

std::vector<Eigen::Isometry3d> Kinematics::link_poses(const Eigen::VectorXd& q, double opening_m) const {
  model_->check_configuration(q);
  std::vector<Eigen::Isometry3d> out;
  link_poses_unchecked(q.data(), opening_m, out);
  return out;
}

Eigen::Isometry3d Kinematics::tcp_pose_unchecked(const double* q) const {
  const auto& links = model_->links();
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  for (int index : model_->chain()) {
    const Link& link = links[index];
    if (link.parent < 0) continue;
    pose = pose * link.joint_origin * joint_motion(link, q, 0.0);
  }
  return pose;
}

Eigen::Isometry3d Kinematics::tcp_pose(const Eigen::VectorXd& q) const {
  model_->check_configuration(q);
  return tcp_pose_unchecked(q.data());
}

std::vector<Eigen::Isometry3d> Kinematics::tcp_poses(const Eigen::Ref<const ConfigurationMatrix>& q) const {
  if (q.cols() != model_->dof())
    throw InvalidInput("q: configurations have " + std::to_string(q.cols()) + " values, robot '" + model_->name() +
                       "' has " + std::to_string(model_->dof()) + " joints");
  for (Eigen::Index i = 0; i < q.rows(); ++i) {
    try {
      model_->check_configuration(q.row(i).transpose());
    } catch (const InvalidInput& error) {
      throw InvalidInput("q[" + std::to_string(i) + "]: " + error.what());
    }
  }
  std::vector<Eigen::Isometry3d> out(static_cast<std::size_t>(q.rows()));
  for (Eigen::Index i = 0; i < q.rows(); ++i) out[static_cast<std::size_t>(i)] = tcp_pose_unchecked(q.row(i).data());
  return out;
}

void Kinematics::tcp_pose_and_jacobian_unchecked(const double* q, Eigen::Isometry3d& tcp, Jacobian& jac) const {
  const auto& links = model_->links();
  const int dof = model_->dof();
  jac.setZero(6, dof);
  Eigen::Matrix<double, 3, Eigen::Dynamic> axes(3, dof), origins(3, dof);
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  for (int index : model_->chain()) {
    const Link& link = links[index];
    if (link.parent < 0) continue;
    const Eigen::Isometry3d joint_frame = pose * link.joint_origin;
    if (link.joint_type == JointType::kArm) {
      axes.col(link.joint_index) = joint_frame.linear() * link.axis;
      origins.col(link.joint_index) = joint_frame.translation();
    }
    pose = joint_frame * joint_motion(link, q, 0.0);
  }
  tcp = pose;
  for (int j = 0; j < dof; ++j) {
    jac.block<3, 1>(0, j) = axes.col(j).cross(tcp.translation() - origins.col(j));
    jac.block<3, 1>(3, j) = axes.col(j);
  }
}

Jacobian Kinematics::jacobian(const Eigen::VectorXd& q) const {
  model_->check_configuration(q);
  Eigen::Isometry3d tcp;
  Jacobian jac;
  tcp_pose_and_jacobian_unchecked(q.data(), tcp, jac);
  return jac;
}

}  // namespace mofeas::robot
