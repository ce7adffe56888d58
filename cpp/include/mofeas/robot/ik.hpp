// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <cstdint>
#include <string>

#include "mofeas/robot/kinematics.hpp"

namespace mofeas::robot {

/// Settings of the damped-least-squares (Levenberg-Marquardt) IK solver.
struct IkSettings {
  double position_tolerance_m = 1e-3;
  double orientation_tolerance_rad = 0.01;
  int max_iterations = 150;   ///< Per attempt.
  int max_restarts = 30;      ///< Random restarts after the first attempt (0: only the initial guess).
  double damping = 1e-3;      ///< Initial LM damping (lambda^2).
  double max_step_rad = 0.5;  ///< Per-iteration joint step cap.

  /// Throws mofeas::InvalidInput naming `prefix` + the field, the value and the range (tolerances and the
  /// step cap finite and > 0, damping finite and >= 0, max_iterations in [1, kMaxIterations], max_restarts
  /// in [0, kMaxRestarts]: one solve stays bounded). solve_ik() and LabelSettings::validate() call it.
  void validate(const std::string& prefix = "IkSettings.") const;
  static constexpr int kMaxIterations = 100000;
  static constexpr int kMaxRestarts = 10000;
};

enum class IkStatus { kSuccess, kNotConverged };
std::string to_string(IkStatus status);

struct IkResult {
  IkStatus status = IkStatus::kNotConverged;
  Eigen::VectorXd q;              ///< Best configuration found (within the limits).
  int iterations = 0;             ///< Total iterations over all attempts.
  int attempts = 0;               ///< Attempts used (1 + restarts).
  double position_error_m = 0.0;  ///< At q.
  double orientation_error_rad = 0.0;
  bool success() const { return status == IkStatus::kSuccess; }
};

/// Solves IK for a 6-D TCP pose. Joint limits are enforced by projection at every step.
///
/// The first attempt starts from `initial` (or the model's home when null); later attempts start from
/// uniform random configurations drawn from a generator seeded with `seed`, so the result depends only
/// on (target, settings, seed, initial). Thread-safe. Throws mofeas::InvalidInput on a non-finite
/// target or an invalid initial configuration.
IkResult solve_ik(const Kinematics& kinematics, const Eigen::Isometry3d& target, const IkSettings& settings,
                  std::uint64_t seed, const Eigen::VectorXd* initial = nullptr);

}  // namespace mofeas::robot
