// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <vector>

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

/// The results of solve_ik_batch, one row or entry per target, in the targets' order.
struct IkBatchResult {
  ConfigurationMatrix q;                  ///< (N, dof): each item's best configuration (IkResult::q).
  BoolVector success;                     ///< (N,)
  Eigen::VectorXi iterations;             ///< (N,): IkResult::iterations.
  Eigen::VectorXi attempts;               ///< (N,): IkResult::attempts.
  Eigen::VectorXd position_error_m;       ///< (N,)
  Eigen::VectorXd orientation_error_rad;  ///< (N,)
};

/// IK of every target from the model's home: item i is solve_ik(kinematics, targets[i], settings,
/// common::item_seed(seed, i)), so an item's result does not depend on the others. Validates the settings
/// first (for an empty batch too); a bad target throws InvalidInput naming it ("targets[i]: ..."). Thread-safe.
IkBatchResult solve_ik_batch(const Kinematics& kinematics, const std::vector<Eigen::Isometry3d>& targets,
                             const IkSettings& settings, std::uint64_t seed);

}  // namespace mofeas::robot
