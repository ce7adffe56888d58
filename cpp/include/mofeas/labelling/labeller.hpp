// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <array>
#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "mofeas/collision/checker.hpp"
#include "mofeas/collision/scene.hpp"
#include "mofeas/io/shard_schema.hpp"
#include "mofeas/planning/rrt_connect.hpp"
#include "mofeas/robot/ik.hpp"
#include "mofeas/robot/kinematics.hpp"
#include "mofeas/robot/robot_model.hpp"

namespace mofeas::labelling {

/// One grasp in GraspNet-1Billion's 17-float layout (docs/shard-format.md), in the table frame.
struct Grasp {
  double score = 0.0, width = 0.0, height = 0.0, depth = 0.0;
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();  ///< Grasp frame -> table; x = approach.
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();   ///< Target point on the object surface.
  int object_id = -1;

  /// Parses a 17-float row. Does not validate (label() reports invalid grasps as kInvalidInput).
  static Grasp from_row(const float* row17);
  /// Checks finiteness, an orthonormal right-handed R, and 0 <= width <= max_opening_m. Returns an
  /// empty string if valid, else a message naming the field and value.
  std::string validation_error(double max_opening_m) const;
};

/// Distance from the Panda TCP (panda_hand_tcp) to the end of its finger pads along the approach (m; the URDF).
constexpr double kTcpToPadEndM = 0.0095;
/// R_gt: the TCP axes in the grasp frame (TCP x = -grasp z, TCP y = grasp y, TCP z = grasp x).
Eigen::Matrix3d grasp_to_tcp_rotation();

/// The grasp -> TCP -> pre-grasp rule, its one home (docs/shard-format.md): the Panda TCP pose of a grasp with
/// rotation R (columns: approach x, closing y, z), target point t and depth, in the grasp's frame,
/// T_tcp = [R' * R_gt, t + (depth - kTcpToPadEndM) * x'] with R' = R re-orthonormalised (float32 rows are
/// orthonormal only to ~1e-7), then moved back by `standoff_m` along the approach (TCP z).
Eigen::Isometry3d tcp_pose(const Eigen::Matrix3d& rotation, const Eigen::Vector3d& translation, double depth,
                           double standoff_m = 0.0);
/// tcp_pose of a parsed grasp row.
Eigen::Isometry3d grasp_tcp_pose(const Grasp& grasp);
/// tcp_pose of a parsed grasp row, moved back by `standoff_m` along the approach (-x of the grasp frame).
Eigen::Isometry3d pregrasp_tcp_pose(const Grasp& grasp, double standoff_m);

/// Why a grasp is infeasible. Values are the label file's `failure_stage` codes.
enum class FailureStage : std::uint8_t {
  kNone = 0,               ///< Feasible.
  kIk = 1,                 ///< No IK solution (within the joint limits) at the grasp TCP pose.
  kPregraspIk = 2,         ///< No collision-free IK solution at the pre-grasp standoff.
  kPath = 3,               ///< RRT-Connect found no path home -> pre-grasp within the budget.
  kApproachCollision = 4,  ///< The linear approach collides or loses IK continuity (grasp pose included).
  kInvalidInput = 5,       ///< Malformed grasp (non-finite, non-rotation R, width beyond the gripper).
};
std::string to_string(FailureStage stage);
static_assert(static_cast<int>(FailureStage::kInvalidInput) + 1 == io::kFailureStageCount,
              "the label file's failure_stage range (io/shard_schema.hpp) is these codes");
constexpr int kStageCount = 4;  ///< Timed stages: ik, pregrasp_ik, path, approach.

/// How a grasp's own target is kept out of its obstacles (docs/labeller.md, "Target exclusion").
enum class TargetExclusion : std::uint8_t {
  /// The paper's rule: every point (any object's) within epsilon_m of the grasp point is removed; the
  /// rest of the cloud, target included, stays as 1 cm voxels.
  kBall = 0,
  /// The default: the target's points inside the jaw region (between the finger pads, fingertips to
  /// palm, at the grasp width; collision::jaw_region) are removed; the target's other points are
  /// obstacles as points with target_clearance_m; distractors stay voxels.
  kJaw = 1,
};
std::string to_string(TargetExclusion rule);
/// "ball" or "jaw"; throws InvalidInput naming the value otherwise.
TargetExclusion target_exclusion_from_string(const std::string& name);

/// What decided an infeasible label: the obstacle class of the deciding contact. Values are the label
/// file's `cause_class` codes.
enum class Cause : std::uint8_t {
  kNone = 0,          ///< Feasible.
  kTarget = 1,        ///< The grasp's own target object.
  kDistractor = 2,    ///< Another object.
  kFixture = 3,       ///< A fixture (shelf, cabinet, bin; cloud points with a fixture object id).
  kTable = 4,         ///< The table (half-space or table points).
  kSelf = 5,          ///< The robot itself.
  kKinematics = 6,    ///< No IK solution, or IK continuity lost on the approach.
  kBudget = 7,        ///< The path stage ran out of its iteration budget, or any stage hit the time cap.
  kInvalidInput = 8,  ///< Malformed grasp.
};
std::string to_string(Cause cause);
static_assert(static_cast<int>(Cause::kInvalidInput) + 1 == io::kCauseClassCount,
              "the label file's cause_class range (io/shard_schema.hpp) is these codes");

/// Object ids at or above this value are fixtures (issue 14's shelves, cabinets, bins), not objects.
constexpr int kFixtureObjectIdBegin = io::kFixtureIdBegin;  // the shard schema's (one home)

/// Every labeller knob. Serialised into the label file's `settings` attribute (settings_json()).
struct LabelSettings {
  planning::RrtConnectSettings planner;  ///< Includes max_iterations (default 10,000).
  robot::IkSettings ik;                  ///< Grasp IK (with restarts).
  double pregrasp_standoff_m = 0.10;
  int approach_steps = 21;  ///< Poses pre-grasp .. grasp inclusive.
  /// Largest change of any joint between consecutive approach steps; a larger jump counts as a loss of
  /// IK continuity (a branch switch), so the approach fails.
  double max_approach_joint_step_rad = 0.25;
  /// Which points of the grasp's target are kept out of its obstacles.
  TargetExclusion target_exclusion = TargetExclusion::kJaw;
  /// kBall: radius of the ball around the grasp point (t) whose cloud points are removed.
  double epsilon_m = 0.03;
  /// kJaw: the target's points outside the jaw region block a robot link that comes within this
  /// distance of them (FCL: link solids against spheres of this radius).
  double target_clearance_m = 0.001;
  /// Grasp IK solutions tried (first from home, then from seeded random starts) to find one with a
  /// collision-free pre-grasp continuation and, preferably, a collision-free grasp configuration.
  int ik_candidates = 3;
  double scene_resolution_m = 0.01;  ///< OctoMap leaf size.
  /// Padding of the collision checker's distance field (its early-out; verdicts do not depend on it).
  /// Each grasp rebuilds its scene without the epsilon ball, so a small field is faster overall.
  double scene_distance_field_margin_m = 0.05;
  bool use_table_plane = true;  ///< Treat the shard's table plane as a solid half-space.
  /// The solid table starts this far below the table plane, so a robot base standing on the table
  /// surface (the usual T_table_base) does not touch it.
  double table_clearance_m = 0.002;
  /// With the table half-space on, drop the cloud's table points (object id -1): the plane models
  /// the table exactly, while 1 cm voxels would thicken it and put voxels under the robot base.
  bool drop_table_points = true;
  bool self_collision = true;
  /// collision::CheckerSettings::leaf_test (a speed setting: labels are the same either way, so it is
  /// not part of to_json()).
  bool leaf_test = true;
  bool keep_trajectory = false;  ///< Store home -> pre-grasp -> grasp joint paths.

  /// Throws mofeas::InvalidInput naming the first bad field.
  void validate() const;
  /// Deterministic JSON of every field but leaf_test (nlohmann::json: sorted keys, no spaces, doubles in
  /// their shortest round-trip form). Label files store it; a resume compares it by value (io).
  std::string to_json() const;
};

/// The label of one grasp.
struct GraspLabel {
  bool feasible = false;
  FailureStage failure_stage = FailureStage::kInvalidInput;
  int iterations = 0;  ///< RRT-Connect iterations (0 if the path stage was not reached).
  std::uint64_t seed = 0;
  /// ik, pregrasp_ik, path, approach; 0 if not reached. Building the grasp's epsilon-ball scene counts
  /// towards the stage whose collision query first needs it.
  std::array<double, kStageCount> stage_seconds{};
  std::vector<Eigen::VectorXd> trajectory;  ///< If keep_trajectory and feasible.
  std::string message;                      ///< Why invalid input (empty otherwise).
  /// The deciding cause (kNone when feasible). For a contact: the robot link (model link index, -1 if
  /// none), the obstacle's object id (-1 if not an object), the configuration that collided and, for
  /// the approach, its step (0 = pre-grasp .. approach_steps - 1 = the grasp; -1 otherwise).
  Cause cause = Cause::kInvalidInput;
  int cause_link = -1;
  int cause_object = -1;
  int cause_step = -1;
  Eigen::VectorXd cause_q;  ///< Empty if no configuration decided; the pre-grasp goal for a path failure.
  /// settings.planner.keep_trees and the path stage reached: the TCP position of every tree vertex (robot
  /// base frame), its parent (-1 a root) and its tree (1 start at home, 2 goal at the pre-grasp).
  std::vector<Eigen::Vector3d> tree_tcp;
  std::vector<int> tree_parent;
  std::vector<int> tree_tag;
  /// The caller's stop flag ended this grasp before a verdict: the label means nothing and must not be
  /// written (label_batch counts it as unfinished, so its shard is redone on resume).
  bool abandoned = false;
  /// The per-grasp wall-clock cap (settings.planner.time_limit_s, over all four stages) ended this grasp:
  /// it is labelled infeasible at the stage it had reached, cause kBudget. Such a label depends on the
  /// machine's speed; mofeas-label counts them in its summary.
  bool capped = false;
  double total_seconds() const { return stage_seconds[0] + stage_seconds[1] + stage_seconds[2] + stage_seconds[3]; }
};

/// One grasp as the validity model needs it (robot base frame).
struct GraspContext {
  TargetExclusion rule = TargetExclusion::kJaw;
  Eigen::Vector3d grasp_point = Eigen::Vector3d::Zero();       ///< t.
  Eigen::Isometry3d tcp_pose = Eigen::Isometry3d::Identity();  ///< The TCP at the grasp.
  double opening_m = 0.0;
  int target_object_id = -1;
  double epsilon_m = 0.03;            ///< kBall.
  double target_clearance_m = 0.001;  ///< kJaw.
};

/// The obstacle behind a collision (see Cause).
struct Blocker {
  Cause cause = Cause::kNone;  ///< kNone: no contact found.
  int link = -1;               ///< Robot model link index.
  int object_id = -1;
};

/// What the labeller asks of collision checking. The production implementation is CheckerValidity
/// (mofeas::collision); tests can plug in analytic obstacles.
class ValidityModel {
 public:
  virtual ~ValidityModel() = default;
  /// Called once per grasp before any query: sets up the grasp's target exclusion.
  virtual void begin_grasp(const GraspContext& grasp) = 0;
  /// True if configuration q (dof doubles, within limits) with finger opening `opening_m` is free.
  virtual bool is_valid(const double* q, double opening_m) = 0;
  /// is_valid with a certificate for the straight motion through q (planning::MotionCertificateFn):
  /// < 0 if invalid, else tau such that q + t * direction is valid for |t| <= tau. It must agree with
  /// is_valid exactly. The default proves nothing beyond q.
  virtual double free_extent(const double* q, const double* direction, double opening_m) {
    return is_valid(q, opening_m) ? 0.0 : -1.0;
  }
  /// For a configuration is_valid rejected: the deciding obstacle. Non-target obstacles are preferred,
  /// so a label is blamed on its target only when nothing else blocks that configuration.
  virtual Blocker explain(const double* q, double opening_m) { return {}; }
  /// The gripper alone (hand and fingers, no arm) with its TCP at `tcp_pose` (base frame), under the
  /// grasp's exclusion: true if it is free. Used by the non-learned baseline (Labeller::cheap_checks).
  virtual bool gripper_free(const Eigen::Isometry3d& tcp_pose, double opening_m) { return true; }
};

/// The labeller's own cheap checks of one grasp (the non-learned baseline of Table 1).
struct CheapChecks {
  bool valid = false;                ///< The grasp row is well formed.
  bool ik = false;                   ///< Grasp IK succeeds (from home, with the IK settings' restarts).
  bool gripper_at_grasp = false;     ///< The gripper alone at the grasp TCP is free.
  bool gripper_at_pregrasp = false;  ///< The gripper alone at the pre-grasp TCP is free.
  bool passed() const { return valid && ik && gripper_at_grasp && gripper_at_pregrasp; }
};

/// One scene's obstacles in the robot base frame: the voxel scene of the cloud, each point's object
/// id, and (built on first use, thread-safe, shared) the scene without one object's points and that
/// object's points alone. Immutable otherwise; share one between threads.
class Obstacles {
 public:
  Obstacles(std::shared_ptr<const collision::Scene> full, std::vector<int> object_ids);
  const std::shared_ptr<const collision::Scene>& full() const { return full_; }
  /// Per point of full()->points(); -1: table or unknown. Empty when the cloud carried no ids.
  const std::vector<int>& object_ids() const { return object_ids_; }
  /// The voxel scene without every point of object `id` (full() itself if it has none).
  std::shared_ptr<const collision::Scene> without_object(int id) const;
  /// Rows of full()->points() that belong to object `id`.
  const std::vector<Eigen::Index>& rows_of(int id) const;
  /// Distinct object ids present (sorted).
  const std::vector<int>& ids() const { return ids_; }

 private:
  std::shared_ptr<const collision::Scene> full_;
  std::vector<int> object_ids_, ids_;
  std::map<int, std::vector<Eigen::Index>> rows_;
  mutable std::mutex mutex_;
  mutable std::map<int, std::shared_ptr<const collision::Scene>> without_;
};

/// ValidityModel over a mofeas::collision scene (one per thread; the scene is shared read-only).
///
/// Removing obstacles can only turn "in collision" into "free", so a configuration free in the full
/// scene is free in the scene without the epsilon ball. is_valid therefore asks the full scene first
/// and builds the reduced scene (an octree rebuild) only when a query collides there: the verdicts
/// are exactly those of the reduced scene, and grasps whose queries never touch the target's
/// surroundings never pay for the rebuild.
///
/// With TargetExclusion::kJaw the grasp's obstacles are Obstacles::without_object(target) (shared,
/// built once per scene and object) plus the target's points outside the jaw region as
/// collision::PointObstacles; no per-grasp octree is built.
class CheckerValidity : public ValidityModel {
 public:
  CheckerValidity(std::shared_ptr<const collision::RobotGeometry> geometry, std::shared_ptr<const Obstacles> obstacles,
                  collision::CheckerSettings settings = {});
  /// A scene without object ids (every point is a distractor).
  CheckerValidity(std::shared_ptr<const collision::RobotGeometry> geometry,
                  std::shared_ptr<const collision::Scene> scene, collision::CheckerSettings settings = {});
  /// Switches to other obstacles (the next scene of a batch).
  void set_obstacles(std::shared_ptr<const Obstacles> obstacles);
  void set_scene(std::shared_ptr<const collision::Scene> scene);
  void begin_grasp(const GraspContext& grasp) override;
  bool is_valid(const double* q, double opening_m) override;
  double free_extent(const double* q, const double* direction, double opening_m) override;
  Blocker explain(const double* q, double opening_m) override;
  bool gripper_free(const Eigen::Isometry3d& tcp_pose, double opening_m) override;
  /// Reduced scenes built so far (for tests and benchmarks).
  std::size_t reduced_scenes_built() const { return reduced_built_; }
  /// kJaw: the current grasp's target points kept as point obstacles (null otherwise).
  const std::shared_ptr<const collision::PointObstacles>& target_points() const { return target_points_; }

 private:
  collision::CollisionChecker& active_checker();
  void use_reduced(std::shared_ptr<const collision::Scene> scene);  // the reduced checker, on this scene
  std::shared_ptr<const collision::RobotGeometry> geometry_;
  collision::CheckerSettings settings_;
  std::shared_ptr<const Obstacles> obstacles_;
  std::unique_ptr<collision::CollisionChecker> full_checker_;
  std::unique_ptr<collision::CollisionChecker> reduced_checker_;  // null until needed
  GraspContext grasp_;
  enum class Reduced { kSameAsFull, kPending, kReady } reduced_ = Reduced::kSameAsFull;
  int reduced_target_ = -2;  // kJaw: the object the reduced checker's scene omits
  std::shared_ptr<const collision::PointObstacles> target_points_;
  std::size_t reduced_built_ = 0;
};

/// Stable per-grasp seed from (run seed, shard name, scene key, grasp index): FNV-1a 64 over the
/// fields, then a splitmix64 finaliser. Independent of thread count and order of work.
std::uint64_t grasp_seed(std::uint64_t run_seed, const std::string& shard_name, const std::string& scene_key,
                         std::uint64_t grasp_index);

/// The four-stage oracle for one robot: IK at the grasp TCP pose; IK at the pre-grasp standoff by
/// continuation from the grasp solution (so the approach stays on one IK branch); RRT-Connect from
/// home to the pre-grasp configuration; a linear approach of `approach_steps` poses, each solved from
/// the previous step's solution (no restarts), bounded joint jumps, collision-checked with the finger
/// opening equal to the grasp width.
///
/// Holds a planner, so it is not thread-safe: one Labeller (and one ValidityModel) per thread.
class Labeller {
 public:
  Labeller(std::shared_ptr<const robot::RobotModel> model, LabelSettings settings = {});
  ~Labeller();

  /// Labels one grasp given in the table frame, with the robot base at `base_pose` (T_table_base).
  /// Never throws on a bad grasp: it is labelled kInvalidInput with a message.
  ///
  /// Every wait is bounded: settings.planner.time_limit_s caps the whole grasp (all four stages, edge
  /// checks included; GraspLabel::capped), and `stop` (optional, e.g. set by a signal handler) abandons it
  /// within milliseconds (GraspLabel::abandoned).
  GraspLabel label(const Grasp& grasp, const Eigen::Isometry3d& base_pose, ValidityModel& validity, std::uint64_t seed,
                   const std::atomic<bool>* stop = nullptr);

  /// The baseline's checks: grasp IK, and the gripper alone at the grasp and at the pre-grasp, under
  /// the settings' target exclusion. No planning. Never throws on a bad grasp (valid = false).
  CheapChecks cheap_checks(const Grasp& grasp, const Eigen::Isometry3d& base_pose, ValidityModel& validity,
                           std::uint64_t seed);

  const LabelSettings& settings() const { return settings_; }
  const robot::RobotModel& model() const { return *model_; }

 private:
  std::shared_ptr<const robot::RobotModel> model_;
  LabelSettings settings_;
  robot::Kinematics kinematics_;
  ValidityModel* validity_ = nullptr;  // the current grasp's, used by the planner's callback
  double opening_m_ = 0.0;
  std::unique_ptr<planning::RrtConnectPlanner> planner_;
};

/// One scene's inputs, as read from a shard (table frame).
struct SceneInput {
  collision::PointMatrix points;                                ///< [P, 3], table frame.
  Eigen::Isometry3d base_pose = Eigen::Isometry3d::Identity();  ///< T_table_base.
  std::optional<Eigen::Vector4d> table_plane;                   ///< (n, d) in the table frame.
  std::vector<int> object_ids;  ///< [P] per point (-1 table), or empty (then no point is a table point).
  std::vector<Grasp> grasps;
};

/// Builds the obstacle scene of a SceneInput in the robot base frame (points and plane mapped by
/// inv(base_pose)). Throws mofeas::InvalidInput on NaN points.
std::shared_ptr<const collision::Scene> build_scene(const SceneInput& input, const LabelSettings& settings);
/// The same scene with each kept point's object id (what CheckerValidity needs for the target rules).
std::shared_ptr<const Obstacles> build_obstacles(const SceneInput& input, const LabelSettings& settings);

}  // namespace mofeas::labelling
