// SPDX-License-Identifier: Apache-2.0
#include "mofeas/labelling/labeller.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <random>

#include "mofeas/common/error.hpp"
#include "mofeas/common/random.hpp"
#include "mofeas/common/validate.hpp"

namespace mofeas::labelling {
namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

using common::splitmix64;
using common::sub_seed;  // sub-seeds of one grasp seed for its independent streams (IK attempts, planner)

std::string fmt(double value) { return common::format_value(value); }

// What the validity model needs of one grasp (base frame).
GraspContext grasp_context(const LabelSettings& settings, const Grasp& grasp, const Eigen::Vector3d& grasp_point,
                           const Eigen::Isometry3d& tcp_pose, double opening_m) {
  GraspContext context;
  context.rule = settings.target_exclusion;
  context.grasp_point = grasp_point;
  context.tcp_pose = tcp_pose;
  context.opening_m = opening_m;
  context.target_object_id = grasp.object_id;
  context.epsilon_m = settings.epsilon_m;
  context.target_clearance_m = settings.target_clearance_m;
  return context;
}

}  // namespace

Grasp Grasp::from_row(const float* row) {
  Grasp g;
  g.score = row[0];
  g.width = row[1];
  g.height = row[2];
  g.depth = row[3];
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) g.rotation(r, c) = row[4 + 3 * r + c];
  g.translation << row[13], row[14], row[15];
  const float id = row[16];
  g.object_id = std::isfinite(id) ? static_cast<int>(std::lround(id)) : -1;
  return g;
}

std::string Grasp::validation_error(double max_opening_m) const {
  const double fields[4] = {score, width, height, depth};
  const char* names[4] = {"score", "width", "height", "depth"};
  for (int i = 0; i < 4; ++i)
    if (!std::isfinite(fields[i])) return std::string("grasp ") + names[i] + " is not finite";
  if (!rotation.allFinite()) return "grasp rotation has a non-finite entry";
  if (!translation.allFinite()) return "grasp translation has a non-finite entry";
  // float32 storage: allow a loose orthonormality tolerance, then re-orthonormalise in label().
  const double orthogonality = (rotation.transpose() * rotation - Eigen::Matrix3d::Identity()).norm();
  if (orthogonality > 1e-3) return "grasp rotation is not orthonormal (|R^T R - I| = " + fmt(orthogonality) + ")";
  if (rotation.determinant() < 0) return "grasp rotation has determinant " + fmt(rotation.determinant());
  if (width < 0 || width > max_opening_m + 1e-6)
    return "grasp width " + fmt(width) + " m is outside [0, " + fmt(max_opening_m) + "]";
  if (depth < -0.1 || depth > 0.1) return "grasp depth " + fmt(depth) + " m is outside [-0.1, 0.1]";
  return "";
}

Eigen::Matrix3d grasp_to_tcp_rotation() {
  Eigen::Matrix3d r;
  r.col(0) << 0, 0, -1;
  r.col(1) << 0, 1, 0;
  r.col(2) << 1, 0, 0;
  return r;
}

Eigen::Isometry3d tcp_pose(const Eigen::Matrix3d& rotation_in, const Eigen::Vector3d& translation, double depth,
                           double standoff_m) {
  // Re-orthonormalise (float32 rows are orthonormal only to ~1e-7).
  const Eigen::Quaterniond q(rotation_in);
  const Eigen::Matrix3d rotation = q.normalized().toRotationMatrix();
  Eigen::Isometry3d tcp = Eigen::Isometry3d::Identity();
  tcp.linear() = rotation * grasp_to_tcp_rotation();
  tcp.translation() = translation + (depth - kTcpToPadEndM) * rotation.col(0);
  tcp.translation() -= standoff_m * tcp.linear().col(2);  // back off along TCP z (the approach)
  return tcp;
}

Eigen::Isometry3d grasp_tcp_pose(const Grasp& grasp) {
  return tcp_pose(grasp.rotation, grasp.translation, grasp.depth);
}

Eigen::Isometry3d pregrasp_tcp_pose(const Grasp& grasp, double standoff_m) {
  return tcp_pose(grasp.rotation, grasp.translation, grasp.depth, standoff_m);
}

std::string to_string(FailureStage stage) {
  switch (stage) {
    case FailureStage::kNone:
      return "none";
    case FailureStage::kIk:
      return "ik";
    case FailureStage::kPregraspIk:
      return "pregrasp_ik";
    case FailureStage::kPath:
      return "path";
    case FailureStage::kApproachCollision:
      return "approach_collision";
    case FailureStage::kInvalidInput:
      return "invalid_input";
  }
  return "unknown";
}

std::string to_string(TargetExclusion rule) { return rule == TargetExclusion::kBall ? "ball" : "jaw"; }

TargetExclusion target_exclusion_from_string(const std::string& name) {
  if (name == "ball") return TargetExclusion::kBall;
  if (name == "jaw") return TargetExclusion::kJaw;
  throw InvalidInput("target_exclusion '" + name + "': must be 'jaw' (default) or 'ball' (the paper's epsilon-ball)");
}

std::string to_string(Cause cause) {
  switch (cause) {
    case Cause::kNone:
      return "none";
    case Cause::kTarget:
      return "target";
    case Cause::kDistractor:
      return "distractor";
    case Cause::kFixture:
      return "fixture";
    case Cause::kTable:
      return "table";
    case Cause::kSelf:
      return "self";
    case Cause::kKinematics:
      return "kinematics";
    case Cause::kBudget:
      return "budget";
    case Cause::kInvalidInput:
      return "invalid_input";
  }
  return "unknown";
}

void LabelSettings::validate() const {
  auto bad = [](const std::string& field, double value, const std::string& want) {
    common::bad_setting("LabelSettings.", field, value, want);
  };
  if (!(pregrasp_standoff_m >= 0 && pregrasp_standoff_m <= 0.5))
    bad("pregrasp_standoff_m", pregrasp_standoff_m, "in [0, 0.5] m");
  if (approach_steps < 2 || approach_steps > 1000) bad("approach_steps", approach_steps, "an integer in [2, 1000]");
  if (!(max_approach_joint_step_rad > 0)) bad("max_approach_joint_step_rad", max_approach_joint_step_rad, "> 0");
  if (!(epsilon_m >= 0 && epsilon_m <= 0.5)) bad("epsilon_m", epsilon_m, "in [0, 0.5] m");
  if (target_exclusion != TargetExclusion::kBall && target_exclusion != TargetExclusion::kJaw)
    bad("target_exclusion", static_cast<int>(target_exclusion), "0 (ball) or 1 (jaw)");
  if (!(target_clearance_m >= 0) || !(target_clearance_m <= 0.05))
    bad("target_clearance_m", target_clearance_m, "in [0, 0.05]");
  if (ik_candidates < 1 || ik_candidates > 1000) bad("ik_candidates", ik_candidates, "an integer in [1, 1000]");
  if (!(table_clearance_m >= 0 && table_clearance_m <= 0.1))
    bad("table_clearance_m", table_clearance_m, "in [0, 0.1] m");
  planner.validate("LabelSettings.planner.");
  ik.validate("LabelSettings.ik.");
  // the scene's ranges are the scene's own (SceneSettings::validate): "LabelSettings.scene_resolution_m = ..."
  collision::SceneSettings scene;
  scene.resolution_m = scene_resolution_m;
  scene.distance_field_margin_m = scene_distance_field_margin_m;
  scene.validate("LabelSettings.scene_");
}

std::string LabelSettings::to_json() const {
  // nlohmann::json objects keep their keys sorted, and doubles print as their shortest round-trip form:
  // equal settings give equal bytes, and every value parses back exactly.
  nlohmann::json ik_json = {{"damping", ik.damping},
                            {"max_iterations", ik.max_iterations},
                            {"max_restarts", ik.max_restarts},
                            {"max_step_rad", ik.max_step_rad},
                            {"orientation_tolerance_rad", ik.orientation_tolerance_rad},
                            {"position_tolerance_m", ik.position_tolerance_m}};
  nlohmann::json planner_json = {{"max_iterations", planner.max_iterations},
                                 {"motion_check_resolution_rad", planner.motion_check_resolution_rad},
                                 {"path_check_resolution_rad", planner.path_check_resolution_rad},
                                 {"range_rad", planner.range_rad},
                                 {"simplify", planner.simplify},
                                 {"time_limit_s", planner.time_limit_s}};
  const nlohmann::json out = {{"approach_steps", approach_steps},
                              {"drop_table_points", drop_table_points},
                              {"epsilon_m", epsilon_m},
                              {"ik", std::move(ik_json)},
                              {"ik_candidates", ik_candidates},
                              {"keep_trajectory", keep_trajectory},
                              {"max_approach_joint_step_rad", max_approach_joint_step_rad},
                              {"planner", std::move(planner_json)},
                              {"pregrasp_standoff_m", pregrasp_standoff_m},
                              {"scene_distance_field_margin_m", scene_distance_field_margin_m},
                              {"scene_resolution_m", scene_resolution_m},
                              {"self_collision", self_collision},
                              {"table_clearance_m", table_clearance_m},
                              {"target_clearance_m", target_clearance_m},
                              {"target_exclusion", to_string(target_exclusion)},
                              {"use_table_plane", use_table_plane}};
  return out.dump();
}

// ---------------------------------------------------------------------------------------------
std::uint64_t grasp_seed(std::uint64_t run_seed, const std::string& shard_name, const std::string& scene_key,
                         std::uint64_t grasp_index) {
  std::uint64_t h = 0xcbf29ce484222325ull;
  auto mix_byte = [&h](unsigned char b) {
    h ^= b;
    h *= 0x100000001b3ull;
  };
  auto mix_u64 = [&](std::uint64_t v) {
    for (int i = 0; i < 8; ++i) mix_byte(static_cast<unsigned char>(v >> (8 * i)));
  };
  auto mix_string = [&](const std::string& s) {
    mix_u64(s.size());
    for (unsigned char c : s) mix_byte(c);
  };
  mix_u64(run_seed);
  mix_string(shard_name);
  mix_string(scene_key);
  mix_u64(grasp_index);
  return splitmix64(h);
}

// ---------------------------------------------------------------------------------------------
Labeller::Labeller(std::shared_ptr<const robot::RobotModel> model, LabelSettings settings)
    : model_(std::move(model)), settings_(settings), kinematics_(*model_) {
  settings_.validate();
  planner_ = std::make_unique<planning::RrtConnectPlanner>(
      model_->lower_limits(), model_->upper_limits(),
      [this](const double* q) { return validity_->is_valid(q, opening_m_); }, settings_.planner,
      [this](const double* q, const double* direction) { return validity_->free_extent(q, direction, opening_m_); });
}

Labeller::~Labeller() = default;

GraspLabel Labeller::label(const Grasp& grasp, const Eigen::Isometry3d& base_pose, ValidityModel& validity,
                           std::uint64_t seed, const std::atomic<bool>* stop) {
  GraspLabel label;
  // The whole grasp shares one wall-clock cap (planner.time_limit_s) and the caller's stop flag.
  const double cap_s = settings_.planner.time_limit_s;
  const Interrupt interrupt(
      stop, cap_s >= planning::RrtConnectSettings::kNoTimeLimit
                ? Interrupt::Clock::time_point::max()
                : Interrupt::Clock::now() +
                      std::chrono::duration_cast<Interrupt::Clock::duration>(std::chrono::duration<double>(cap_s)));
  // Ends the grasp early: abandoned on a stop request (no verdict), else capped at `stage`.
  auto cut = [&](FailureStage stage) -> GraspLabel& {
    if (interrupt.stop_requested()) {
      label.abandoned = true;
      return label;
    }
    label.capped = true;
    label.feasible = false;
    label.failure_stage = stage;
    label.cause = Cause::kBudget;
    label.cause_link = label.cause_object = label.cause_step = -1;
    label.cause_q.resize(0);
    return label;
  };
  label.seed = seed;
  label.failure_stage = FailureStage::kInvalidInput;
  label.message = grasp.validation_error(model_->max_opening());
  if (label.message.empty() && !base_pose.matrix().allFinite()) label.message = "robot_base_pose is not finite";
  if (!label.message.empty()) return label;

  validity_ = &validity;
  opening_m_ = std::min(grasp.width, model_->max_opening());
  const Eigen::Isometry3d base_from_table = base_pose.inverse();
  const Eigen::Isometry3d grasp_tcp = base_from_table * grasp_tcp_pose(grasp);
  const Eigen::Isometry3d pregrasp_tcp = base_from_table * pregrasp_tcp_pose(grasp, settings_.pregrasp_standoff_m);
  auto t_stage = Clock::now();
  validity.begin_grasp(grasp_context(settings_, grasp, base_from_table * grasp.translation, grasp_tcp, opening_m_));
  auto blame = [&](const Eigen::VectorXd& q, int step) {
    const Blocker b = validity.explain(q.data(), opening_m_);
    label.cause = b.cause == Cause::kNone ? Cause::kKinematics : b.cause;
    label.cause_link = b.link;
    label.cause_object = b.object_id;
    label.cause_step = step;
    label.cause_q = q;
  };
  Eigen::VectorXd q_pregrasp_blocked;  // the first candidate whose pre-grasp IK succeeded but collided

  const int dof = model_->dof();
  robot::IkSettings local = settings_.ik;
  local.max_restarts = 0;  // continuation: stay on the branch of the initial guess

  // Stages 1 and 2: grasp IK candidates, each continued to the pre-grasp. The first candidate starts
  // from home (closest to the planner's start); later ones from seeded random configurations.
  std::mt19937_64 rng(sub_seed(seed, 1));
  bool any_grasp_ik = false;
  bool have_choice = false, choice_grasp_free = false;
  Eigen::VectorXd q_pregrasp;
  double ik_seconds = 0.0, pregrasp_seconds = 0.0;
  for (int candidate = 0; candidate < settings_.ik_candidates; ++candidate) {
    if (interrupt.requested()) {
      label.stage_seconds[0] = ik_seconds;
      label.stage_seconds[1] = pregrasp_seconds;
      return cut(any_grasp_ik ? FailureStage::kPregraspIk : FailureStage::kIk);
    }
    Eigen::VectorXd initial = model_->home();
    if (candidate > 0)
      for (int j = 0; j < dof; ++j) {
        const double u = common::unit_uniform(rng);
        initial[j] = model_->lower_limits()[j] + u * (model_->upper_limits()[j] - model_->lower_limits()[j]);
      }
    const robot::IkResult ik =
        robot::solve_ik(kinematics_, grasp_tcp, settings_.ik, sub_seed(seed, 100 + candidate), &initial);
    const auto t_pre = Clock::now();
    ik_seconds += std::chrono::duration<double>(t_pre - t_stage).count();
    if (!ik.success()) {
      t_stage = Clock::now();
      if (candidate == 0) break;  // restarts already exhausted: the pose is out of reach
      continue;
    }
    any_grasp_ik = true;
    const bool grasp_free = validity.is_valid(ik.q.data(), opening_m_);
    const robot::IkResult pre = robot::solve_ik(kinematics_, pregrasp_tcp, local, 0, &ik.q);
    const bool pre_ok = pre.success() && validity.is_valid(pre.q.data(), opening_m_);
    if (pre.success() && !pre_ok && q_pregrasp_blocked.size() == 0) q_pregrasp_blocked = pre.q;
    t_stage = Clock::now();
    pregrasp_seconds += std::chrono::duration<double>(t_stage - t_pre).count();
    if (pre_ok && (!have_choice || (grasp_free && !choice_grasp_free))) {
      have_choice = true;
      choice_grasp_free = grasp_free;
      q_pregrasp = pre.q;
    }
    if (have_choice && choice_grasp_free) break;
  }
  label.stage_seconds[0] = ik_seconds;
  label.stage_seconds[1] = pregrasp_seconds;
  if (!any_grasp_ik) {
    label.failure_stage = FailureStage::kIk;
    label.cause = Cause::kKinematics;
    return label;
  }
  if (!have_choice) {
    label.failure_stage = FailureStage::kPregraspIk;
    label.cause = Cause::kKinematics;
    if (q_pregrasp_blocked.size() > 0) blame(q_pregrasp_blocked, -1);
    return label;
  }

  // Stage 3: RRT-Connect home -> pre-grasp (fingers at the grasp width throughout).
  if (interrupt.requested()) return cut(FailureStage::kPath);
  const planning::PlanResult plan = planner_->plan(model_->home(), q_pregrasp, sub_seed(seed, 2), &interrupt);
  label.iterations = plan.iterations;
  label.stage_seconds[2] = plan.time_s;
  if (plan.status == planning::PlanStatus::kInterrupted) {
    label.abandoned = true;
    return label;
  }
  label.capped = plan.status == planning::PlanStatus::kTimeout;
  if (settings_.planner.keep_trees) {
    label.tree_tcp.reserve(plan.tree_states.size());
    for (const Eigen::VectorXd& q : plan.tree_states) label.tree_tcp.push_back(kinematics_.tcp_pose(q).translation());
    label.tree_parent = plan.tree_parent;
    label.tree_tag = plan.tree_tag;
  }
  if (!plan.success()) {
    label.failure_stage = FailureStage::kPath;
    label.cause = Cause::kBudget;
    label.cause_q = q_pregrasp;  // the goal the budget did not reach
    if (!validity.is_valid(model_->home().data(), opening_m_)) blame(model_->home(), -1);
    return label;
  }

  // Stage 4: linear approach, each step solved from the previous one (no restarts).
  const auto t_approach = Clock::now();
  std::vector<Eigen::VectorXd> approach;
  approach.reserve(settings_.approach_steps);
  approach.push_back(q_pregrasp);
  bool approach_ok = true;
  const int steps = settings_.approach_steps;
  int failed_step = -1;
  bool failed_kinematics = false;
  Eigen::VectorXd failed_q;
  for (int k = 1; k < steps && approach_ok; ++k) {
    if (interrupt.requested()) {
      label.stage_seconds[3] = seconds_since(t_approach);
      return cut(FailureStage::kApproachCollision);
    }
    const double s = static_cast<double>(k) / (steps - 1);
    Eigen::Isometry3d target = grasp_tcp;
    target.translation() = (1.0 - s) * pregrasp_tcp.translation() + s * grasp_tcp.translation();
    const robot::IkResult step = robot::solve_ik(kinematics_, target, local, 0, &approach.back());
    const bool continuous =
        step.success() && (step.q - approach.back()).cwiseAbs().maxCoeff() <= settings_.max_approach_joint_step_rad;
    approach_ok = continuous && validity.is_valid(step.q.data(), opening_m_);
    if (approach_ok) {
      approach.push_back(step.q);
    } else {
      failed_step = k;
      failed_kinematics = !continuous;
      failed_q = step.q;
    }
  }
  label.stage_seconds[3] = seconds_since(t_approach);
  if (!approach_ok) {
    label.failure_stage = FailureStage::kApproachCollision;
    if (failed_kinematics) {
      label.cause = Cause::kKinematics;
      label.cause_step = failed_step;
      if (failed_q.size() == dof && failed_q.allFinite()) label.cause_q = failed_q;
    } else {
      blame(failed_q, failed_step);
    }
    return label;
  }
  label.feasible = true;
  label.failure_stage = FailureStage::kNone;
  label.cause = Cause::kNone;
  if (settings_.keep_trajectory) {
    label.trajectory = plan.path;
    label.trajectory.insert(label.trajectory.end(), approach.begin() + 1, approach.end());
  }
  return label;
}

CheapChecks Labeller::cheap_checks(const Grasp& grasp, const Eigen::Isometry3d& base_pose, ValidityModel& validity,
                                   std::uint64_t seed) {
  CheapChecks out;
  if (!grasp.validation_error(model_->max_opening()).empty() || !base_pose.matrix().allFinite()) return out;
  out.valid = true;
  const double opening = std::min(grasp.width, model_->max_opening());
  const Eigen::Isometry3d base_from_table = base_pose.inverse();
  const Eigen::Isometry3d grasp_tcp = base_from_table * grasp_tcp_pose(grasp);
  const Eigen::Isometry3d pregrasp_tcp = base_from_table * pregrasp_tcp_pose(grasp, settings_.pregrasp_standoff_m);
  validity.begin_grasp(grasp_context(settings_, grasp, base_from_table * grasp.translation, grasp_tcp, opening));
  const Eigen::VectorXd home = model_->home();
  // The labeller's first IK candidate: from home with the settings' restarts, the same sub-seed.
  out.ik = robot::solve_ik(kinematics_, grasp_tcp, settings_.ik, sub_seed(seed, 100), &home).success();
  out.gripper_at_grasp = validity.gripper_free(grasp_tcp, opening);
  out.gripper_at_pregrasp = validity.gripper_free(pregrasp_tcp, opening);
  return out;
}

}  // namespace mofeas::labelling
