// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "mofeas/common/interrupt.hpp"

namespace mofeas::planning {

/// Validity of one joint configuration (pointer to `dof` doubles). Called from the planner's thread only.
using StateValidityFn = std::function<bool(const double* q)>;

/// Validity of q with a certificate for the straight motion through it: < 0 if q is invalid, otherwise
/// tau >= 0 such that q + t * direction is valid for every |t| <= tau (0: q alone). It must be exactly as
/// strict as the StateValidityFn: the planner's verdicts then do not depend on whether it is used.
/// collision::CollisionChecker::free_extent_unchecked is one.
using MotionCertificateFn = std::function<double(const double* q, const double* direction)>;

/// RRT-Connect settings. One knob, one name across C++, Python and the CLI.
struct RrtConnectSettings {
  /// Iteration budget: the number of random samples RRT-Connect may draw (one per iteration), counted
  /// exactly by the planner's own state sampler.
  int max_iterations = 10000;
  /// Wall-clock safety cap, OR'd with the iteration budget. Set it well above the time a full budget
  /// takes: a query stopped by the cap reports kTimeout, which depends on the machine's speed.
  /// kNoTimeLimit or more (infinity included): no cap, the iteration budget alone.
  double time_limit_s = 30.0;
  static constexpr double kNoTimeLimit = 1.0e6;
  /// Largest tree extension step (L2 in joint space, radians). 0: OMPL's default, 0.2 x the space's extent.
  double range_rad = 0.0;
  /// Edge collision-check spacing during planning (L2 in joint space, radians).
  double motion_check_resolution_rad = 0.05;
  /// Spacing at which a found path is re-validated before it is accepted (radians). If the re-validation
  /// fails, the rest of the budget goes to a second search whose edges are checked at this spacing.
  double path_check_resolution_rad = 0.01;
  /// Greedily shortcut the validated path (deterministic; every kept segment is valid at
  /// path_check_resolution_rad). Off by default: labels need the verdict, and shortcutting costs time.
  bool simplify = false;
  /// With a MotionCertificateFn: an edge's discrete states are checked in OMPL's order (end state first,
  /// then bisection) but every state a checked state's certificate covers is skipped. The same states
  /// are judged, so the same verdicts, trees and paths result, with fewer collision queries. False: every
  /// state is queried (the baseline of tools/bench_labeller.py).
  bool certified_edges = false;
  /// Answer a repeated validity query for a configuration found valid earlier in the same plan() (the same
  /// bits) from a memo instead of the validity function: RRT-Connect re-checks tree states (a goal-tree edge
  /// begins by re-checking its tree state). Same verdicts, trees and paths; false: every query is made (the
  /// baseline of tools/bench_labeller.py's lever).
  bool remember_valid_states = true;
  /// Collect PlanResult::stats timings (time in collision queries and nearest-neighbour search, tree
  /// sizes). Counters are always collected. Costs a clock read per query.
  bool profile = false;
  /// Keep the trees of the last search in PlanResult (tree_states, tree_parent, tree_tag), for pictures
  /// of a failure (`mofeas show`). Changes nothing else: same trees, verdicts and counters.
  bool keep_trees = false;

  /// Valid ranges (physical, not the type's): max_iterations in [1, kMaxIterations]; time_limit_s > 0
  /// (infinity: no cap); range_rad 0 (OMPL's default) or in [kMinResolutionRad, 100]; both resolutions in
  /// [kMinResolutionRad, 1] rad, which keeps every edge's step count far from overflow. Throws
  /// mofeas::InvalidInput naming `prefix` + the field, the value and the range.
  void validate(const std::string& prefix = "RrtConnectSettings.") const;
  static constexpr int kMaxIterations = 100000000;
  static constexpr double kMinResolutionRad = 1e-4;
};

/// What one plan() spent its work on (both searches together).
struct PlanStats {
  long validity_queries = 0;           ///< StateValidityFn calls.
  long memo_hits = 0;                  ///< validity queries answered by the plan's memo of valid states (no call).
  long certificate_queries = 0;        ///< MotionCertificateFn calls.
  long certified_states = 0;           ///< Edge states proven valid by a certificate without a query.
  double collision_time_s = 0.0;       ///< profile: time inside both callbacks.
  double nn_time_s = 0.0;              ///< profile: time in the trees' nearest-neighbour structure (add + query).
  long start_tree = 0, goal_tree = 0;  ///< profile: tree sizes when the last search ended.
};

enum class PlanStatus {
  kSolved,           ///< An exact path that passed the fine re-validation.
  kInvalidStart,     ///< The start is outside the limits or invalid.
  kInvalidGoal,      ///< The goal is outside the limits or invalid.
  kBudgetExhausted,  ///< max_iterations samples drawn without connecting the trees.
  kTimeout,          ///< The wall-clock cap stopped the search first.
  kInvalidPath,      ///< The last path found failed the fine re-validation and no budget was left.
  kInterrupted,      ///< The caller's Interrupt asked to stop (its stop flag): no verdict.
};
std::string to_string(PlanStatus status);

struct PlanResult {
  PlanStatus status = PlanStatus::kBudgetExhausted;
  int iterations = 0;                 ///< Samples drawn (RRT-Connect iterations), both searches together.
  int rejected_paths = 0;             ///< Paths found with coarse edge checks that failed the re-validation.
  std::vector<Eigen::VectorXd> path;  ///< start ... goal, only when solved.
  double time_s = 0.0;                ///< Wall-clock time of plan().
  double cpu_time_s = 0.0;            ///< CPU time of plan() on its thread (unmoved by other load).
  PlanStats stats;
  /// keep_trees: every tree vertex of the last search, its parent's index (-1 for a root) and its tree
  /// (1 the start tree, 2 the goal tree).
  std::vector<Eigen::VectorXd> tree_states;
  std::vector<int> tree_parent;
  std::vector<int> tree_tag;
  bool success() const { return status == PlanStatus::kSolved; }
};

/// OMPL RRT-Connect in a box-bounded joint space (RealVectorStateSpace with the given limits).
///
/// Each plan() is seeded on its own: the planner's state sampler uses a local seed, so the result
/// depends only on (start, goal, validity, settings, seed) and never on OMPL's process-global RNG,
/// other planners or the order of queries. Not thread-safe: use one planner per thread (each with its
/// own validity function / collision checker). OMPL's log is set to warnings on construction.
class RrtConnectPlanner {
 public:
  RrtConnectPlanner(const Eigen::VectorXd& lower_limits, const Eigen::VectorXd& upper_limits, StateValidityFn validity,
                    RrtConnectSettings settings = {}, MotionCertificateFn certificate = nullptr);
  ~RrtConnectPlanner();
  RrtConnectPlanner(const RrtConnectPlanner&) = delete;
  RrtConnectPlanner& operator=(const RrtConnectPlanner&) = delete;

  /// Plans from start to goal. Checks both (limits, then validity) before searching; accepts only
  /// exact solutions, re-validated at settings().path_check_resolution_rad. Throws mofeas::InvalidInput
  /// on a wrong size or non-finite entry.
  ///
  /// `interrupt` (optional) ends the search within milliseconds: it is polled at every iteration and
  /// inside every edge check (an edge then counts as blocked, so no path can be accepted through it). A stop
  /// request gives kInterrupted, a passed deadline kTimeout, and neither keeps a path.
  PlanResult plan(const Eigen::VectorXd& start, const Eigen::VectorXd& goal, std::uint64_t seed,
                  const Interrupt* interrupt = nullptr);

  /// True if the straight segment a -> b is valid at `resolution_rad` spacing (endpoints included).
  bool segment_valid(const Eigen::VectorXd& a, const Eigen::VectorXd& b, double resolution_rad);

  const RrtConnectSettings& settings() const;
  int dof() const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace mofeas::planning
