// SPDX-License-Identifier: Apache-2.0
#include "mofeas/robot/ik.hpp"

#include <cmath>
#include <cstdio>
#include <random>
#include <string>

#include "mofeas/common/error.hpp"
#include "mofeas/common/random.hpp"
#include "mofeas/common/validate.hpp"

namespace mofeas::robot {
namespace {

// Pose error as a 6-vector in the base frame: position difference, then the rotation vector of
// R_target * R^T.
Eigen::Matrix<double, 6, 1> pose_error(const Eigen::Isometry3d& target, const Eigen::Isometry3d& current) {
  Eigen::Matrix<double, 6, 1> error;
  error.head<3>() = target.translation() - current.translation();
  const Eigen::AngleAxisd delta(target.linear() * current.linear().transpose());
  error.tail<3>() = delta.angle() * delta.axis();
  return error;
}

// Uniform double in [0, 1) from the top 53 bits, independent of the standard library's distributions.
using common::unit_uniform;

}  // namespace

std::string to_string(IkStatus status) {
  switch (status) {
    case IkStatus::kSuccess:
      return "success";
    case IkStatus::kNotConverged:
      return "not_converged";
  }
  return "unknown";
}

void IkSettings::validate(const std::string& prefix) const {
  auto bad = [&](const char* field, double value, const char* want) {
    common::bad_setting(prefix, field, value, want);
  };
  if (!(position_tolerance_m > 0) || !std::isfinite(position_tolerance_m))
    bad("position_tolerance_m", position_tolerance_m, "finite and > 0");
  if (!(orientation_tolerance_rad > 0) || !std::isfinite(orientation_tolerance_rad))
    bad("orientation_tolerance_rad", orientation_tolerance_rad, "finite and > 0");
  if (max_iterations < 1 || max_iterations > kMaxIterations)
    bad("max_iterations", max_iterations, "an integer in [1, 100000]");
  if (max_restarts < 0 || max_restarts > kMaxRestarts) bad("max_restarts", max_restarts, "an integer in [0, 10000]");
  if (!(damping >= 0) || !std::isfinite(damping)) bad("damping", damping, "finite and >= 0");
  if (!(max_step_rad > 0) || !std::isfinite(max_step_rad)) bad("max_step_rad", max_step_rad, "finite and > 0");
}

IkResult solve_ik(const Kinematics& kinematics, const Eigen::Isometry3d& target, const IkSettings& settings,
                  std::uint64_t seed, const Eigen::VectorXd* initial) {
  settings.validate();
  const RobotModel& model = kinematics.model();
  if (!target.matrix().allFinite()) throw InvalidInput("IK target pose has a non-finite entry");
  const Eigen::Matrix3d rotation = target.linear();
  if ((rotation.transpose() * rotation - Eigen::Matrix3d::Identity()).norm() > 1e-6 ||
      std::abs(rotation.determinant() - 1.0) > 1e-6)
    throw InvalidInput("IK target rotation is not orthonormal (|R^T R - I| > 1e-6 or det != 1)");
  if (initial) model.check_configuration(*initial, 1e-9);

  const int dof = model.dof();
  const Eigen::VectorXd& lower = model.lower_limits();
  const Eigen::VectorXd& upper = model.upper_limits();
  std::mt19937_64 rng(seed);

  IkResult best;
  best.q = initial ? *initial : model.home();
  double best_cost = std::numeric_limits<double>::infinity();
  const double position_scale = 1.0 / settings.position_tolerance_m;
  const double orientation_scale = 1.0 / settings.orientation_tolerance_rad;

  Eigen::VectorXd q(dof), candidate(dof);
  Eigen::Isometry3d tcp;
  Jacobian jac(6, dof);
  for (int attempt = 0; attempt <= settings.max_restarts; ++attempt) {
    if (attempt == 0) {
      q = best.q;
    } else {
      for (int j = 0; j < dof; ++j) q[j] = lower[j] + unit_uniform(rng) * (upper[j] - lower[j]);
    }
    ++best.attempts;
    double lambda = settings.damping;
    kinematics.tcp_pose_and_jacobian_unchecked(q.data(), tcp, jac);
    Eigen::Matrix<double, 6, 1> error = pose_error(target, tcp);
    // Cost in units of the tolerances, so both parts count equally.
    auto cost_of = [&](const Eigen::Matrix<double, 6, 1>& e) {
      return std::max(e.head<3>().norm() * position_scale, e.tail<3>().norm() * orientation_scale);
    };
    double cost = cost_of(error);
    for (int iteration = 0; iteration < settings.max_iterations; ++iteration) {
      if (cost <= 1.0) break;
      ++best.iterations;
      // Levenberg-Marquardt step on the tolerance-weighted error.
      Eigen::Matrix<double, 6, 1> weights;
      weights << position_scale, position_scale, position_scale, orientation_scale, orientation_scale,
          orientation_scale;
      const Eigen::Matrix<double, 6, Eigen::Dynamic> wj = weights.asDiagonal() * jac;
      const Eigen::Matrix<double, 6, 1> we = weights.asDiagonal() * error;
      Eigen::MatrixXd normal = wj.transpose() * wj;
      const Eigen::VectorXd gradient = wj.transpose() * we;
      normal.diagonal().array() += lambda * (1.0 + normal.diagonal().array());
      Eigen::VectorXd step = normal.ldlt().solve(gradient);
      const double step_norm = step.cwiseAbs().maxCoeff();
      if (step_norm > settings.max_step_rad) step *= settings.max_step_rad / step_norm;
      candidate = (q + step).cwiseMax(lower).cwiseMin(upper);
      Eigen::Isometry3d candidate_tcp;
      Jacobian candidate_jac(6, dof);
      kinematics.tcp_pose_and_jacobian_unchecked(candidate.data(), candidate_tcp, candidate_jac);
      const Eigen::Matrix<double, 6, 1> candidate_error = pose_error(target, candidate_tcp);
      const double candidate_cost = cost_of(candidate_error);
      if (candidate_cost < cost) {
        q = candidate;
        tcp = candidate_tcp;
        jac = candidate_jac;
        error = candidate_error;
        cost = candidate_cost;
        lambda = std::max(lambda * 0.3, 1e-9);
      } else {
        lambda = std::min(lambda * 10.0, 1e6);
        if (lambda >= 1e6) break;  // Stuck (typically against a limit): restart.
      }
    }
    if (cost < best_cost) {
      best_cost = cost;
      best.q = q;
      best.position_error_m = error.head<3>().norm();
      best.orientation_error_rad = error.tail<3>().norm();
    }
    if (cost <= 1.0) {
      best.status = IkStatus::kSuccess;
      return best;
    }
  }
  best.status = IkStatus::kNotConverged;
  return best;
}

IkBatchResult solve_ik_batch(const Kinematics& kinematics, const std::vector<Eigen::Isometry3d>& targets,
                             const IkSettings& settings, std::uint64_t seed) {
  settings.validate();
  const Eigen::Index n = static_cast<Eigen::Index>(targets.size());
  const int dof = kinematics.model().dof();
  IkBatchResult out;
  out.q.resize(n, dof);
  out.success.resize(n);
  out.iterations.resize(n);
  out.attempts.resize(n);
  out.position_error_m.resize(n);
  out.orientation_error_rad.resize(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    IkResult result;
    try {
      result = solve_ik(kinematics, targets[static_cast<std::size_t>(i)], settings,
                        common::item_seed(seed, static_cast<std::uint64_t>(i)));
    } catch (const InvalidInput& error) {
      throw InvalidInput("targets[" + std::to_string(i) + "]: " + error.what());
    }
    out.q.row(i) = result.q.transpose();
    out.success[i] = result.success();
    out.iterations[i] = result.iterations;
    out.attempts[i] = result.attempts;
    out.position_error_m[i] = result.position_error_m;
    out.orientation_error_rad[i] = result.orientation_error_rad;
  }
  return out;
}

}  // namespace mofeas::robot
