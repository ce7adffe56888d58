// SPDX-License-Identifier: Apache-2.0
// The labeller's link to mofeas::collision: the production ValidityModel and the scene builder.
#include <algorithm>
#include <cmath>
#include <cstdio>

#include "mofeas/common/error.hpp"
#include "mofeas/common/validate.hpp"
#include "mofeas/labelling/labeller.hpp"

namespace mofeas::labelling {
namespace {
std::string fmt(double value) { return common::format_value(value); }
}  // namespace

// ---------------------------------------------------------------------------------------------
Obstacles::Obstacles(std::shared_ptr<const collision::Scene> full, std::vector<int> object_ids)
    : full_(std::move(full)), object_ids_(std::move(object_ids)) {
  if (!full_) throw InvalidInput("Obstacles: scene is null");
  if (!object_ids_.empty() && object_ids_.size() != static_cast<std::size_t>(full_->points().rows()))
    throw InvalidInput("Obstacles: object_ids has " + std::to_string(object_ids_.size()) + " entries for " +
                       std::to_string(full_->points().rows()) + " points");
  for (std::size_t i = 0; i < object_ids_.size(); ++i) rows_[object_ids_[i]].push_back(static_cast<Eigen::Index>(i));
  for (const auto& [id, rows] : rows_) ids_.push_back(id);
}

const std::vector<Eigen::Index>& Obstacles::rows_of(int id) const {
  static const std::vector<Eigen::Index> none;
  const auto it = rows_.find(id);
  return it == rows_.end() ? none : it->second;
}

std::shared_ptr<const collision::Scene> Obstacles::without_object(int id) const {
  const auto& rows = rows_of(id);
  if (rows.empty()) return full_;
  std::lock_guard<std::mutex> lock(mutex_);
  auto& slot = without_[id];
  if (!slot) {
    std::vector<bool> remove(object_ids_.size(), false);
    for (Eigen::Index r : rows) remove[r] = true;
    slot = full_->without_rows(remove);
  }
  return slot;
}

// ---------------------------------------------------------------------------------------------
CheckerValidity::CheckerValidity(std::shared_ptr<const collision::RobotGeometry> geometry,
                                 std::shared_ptr<const Obstacles> obstacles, collision::CheckerSettings settings)
    : geometry_(std::move(geometry)), settings_(settings) {
  if (!obstacles) throw InvalidInput("CheckerValidity: obstacles are null");
  obstacles_ = std::move(obstacles);
  full_checker_ = std::make_unique<collision::CollisionChecker>(geometry_, obstacles_->full(), settings_);
}

CheckerValidity::CheckerValidity(std::shared_ptr<const collision::RobotGeometry> geometry,
                                 std::shared_ptr<const collision::Scene> scene, collision::CheckerSettings settings)
    : CheckerValidity(std::move(geometry), std::make_shared<const Obstacles>(scene, std::vector<int>{}), settings) {}

void CheckerValidity::set_obstacles(std::shared_ptr<const Obstacles> obstacles) {
  if (!obstacles) throw InvalidInput("CheckerValidity: obstacles are null");
  obstacles_ = std::move(obstacles);
  full_checker_->set_scene(obstacles_->full());
  reduced_ = Reduced::kSameAsFull;
  reduced_target_ = -2;
  target_points_.reset();
}

void CheckerValidity::set_scene(std::shared_ptr<const collision::Scene> scene) {
  set_obstacles(std::make_shared<const Obstacles>(std::move(scene), std::vector<int>{}));
}

void CheckerValidity::begin_grasp(const GraspContext& grasp) {
  grasp_ = grasp;
  target_points_.reset();
  const collision::PointMatrix& points = obstacles_->full()->points();
  if (grasp.rule == TargetExclusion::kBall) {
    // The paper's rule: the full scene answers first; the scene without the ball is built only when a
    // query collides there (removing obstacles can only free a configuration, so this is exact).
    bool any_inside = false;
    const double r2 = grasp.epsilon_m * grasp.epsilon_m;
    for (Eigen::Index i = 0; i < points.rows() && !any_inside; ++i)
      any_inside = (points.row(i).transpose() - grasp.grasp_point).squaredNorm() <= r2;
    reduced_ = any_inside ? Reduced::kPending : Reduced::kSameAsFull;
    reduced_target_ = -2;
    return;
  }
  // kJaw. The target's points inside the jaw region are dropped; its other points become point
  // obstacles with the clearance; every other point stays in the voxel scene.
  const collision::JawRegion jaw = collision::jaw_region(*geometry_, grasp.opening_m);
  const Eigen::Isometry3d tcp_from_base = grasp.tcp_pose.inverse();
  const bool have_ids = !obstacles_->object_ids().empty();
  if (!have_ids) {
    // No ids: no point is known to be the target; every point inside the jaw region is dropped.
    std::vector<bool> remove(points.rows(), false);
    bool any = false;
    for (Eigen::Index i = 0; i < points.rows(); ++i)
      any |= remove[i] = jaw.contains(tcp_from_base * points.row(i).transpose());
    if (!any) {
      reduced_ = Reduced::kSameAsFull;
    } else {
      use_reduced(obstacles_->full()->without_rows(remove));
      ++reduced_built_;
      reduced_ = Reduced::kReady;
    }
    reduced_target_ = -2;
    if (reduced_checker_) reduced_checker_->set_point_obstacles(nullptr);
    return;
  }
  const auto& rows = obstacles_->rows_of(grasp.target_object_id);
  collision::PointMatrix kept(static_cast<Eigen::Index>(rows.size()), 3);
  Eigen::Index count = 0;
  for (Eigen::Index r : rows)
    if (!jaw.contains(tcp_from_base * points.row(r).transpose())) kept.row(count++) = points.row(r);
  kept.conservativeResize(count, 3);
  if (reduced_target_ != grasp.target_object_id || reduced_ != Reduced::kReady) {
    use_reduced(obstacles_->without_object(grasp.target_object_id));
    reduced_target_ = grasp.target_object_id;
  }
  reduced_ = Reduced::kReady;
  if (count > 0) target_points_ = collision::PointObstacles::make(std::move(kept), grasp.target_clearance_m);
  reduced_checker_->set_point_obstacles(target_points_);
}

void CheckerValidity::use_reduced(std::shared_ptr<const collision::Scene> scene) {
  if (reduced_checker_)
    reduced_checker_->set_scene(std::move(scene));
  else
    reduced_checker_ = std::make_unique<collision::CollisionChecker>(geometry_, std::move(scene), settings_);
}

collision::CollisionChecker& CheckerValidity::active_checker() {
  if (grasp_.rule == TargetExclusion::kJaw) return reduced_ == Reduced::kReady ? *reduced_checker_ : *full_checker_;
  if (reduced_ == Reduced::kPending) {
    use_reduced(obstacles_->full()->without_ball(grasp_.grasp_point, grasp_.epsilon_m));
    reduced_checker_->set_point_obstacles(nullptr);
    reduced_ = Reduced::kReady;
    ++reduced_built_;
  }
  return reduced_ == Reduced::kReady ? *reduced_checker_ : *full_checker_;
}

bool CheckerValidity::is_valid(const double* q, double opening_m) {
  if (grasp_.rule == TargetExclusion::kJaw) return active_checker().is_valid_unchecked(q, opening_m);
  if (full_checker_->is_valid_unchecked(q, opening_m)) return true;  // free with more obstacles: free
  if (reduced_ == Reduced::kSameAsFull) return false;
  return active_checker().is_valid_unchecked(q, opening_m);
}

double CheckerValidity::free_extent(const double* q, const double* direction, double opening_m) {
  if (grasp_.rule == TargetExclusion::kJaw) return active_checker().free_extent_unchecked(q, direction, opening_m);
  // Ball rule: a motion free among more obstacles is free among fewer, so the full scene's certificate
  // holds; where the full scene collides, the reduced scene decides (as in is_valid).
  const double full = full_checker_->free_extent_unchecked(q, direction, opening_m);
  if (full >= 0 || reduced_ == Reduced::kSameAsFull) return full;
  return active_checker().free_extent_unchecked(q, direction, opening_m);
}

bool CheckerValidity::gripper_free(const Eigen::Isometry3d& tcp_pose, double opening_m) {
  if (grasp_.rule == TargetExclusion::kBall && !full_checker_->gripper_in_collision(tcp_pose, opening_m)) return true;
  if (grasp_.rule == TargetExclusion::kBall && reduced_ == Reduced::kSameAsFull) return false;
  return !active_checker().gripper_in_collision(tcp_pose, opening_m);
}

Blocker CheckerValidity::explain(const double* q_raw, double opening_m) {
  const robot::RobotModel& model = geometry_->model();
  const Eigen::VectorXd q = Eigen::Map<const Eigen::VectorXd>(q_raw, model.dof());
  collision::CollisionChecker& checker = active_checker();
  const std::vector<collision::Contact> contacts = checker.contacts(q, opening_m);
  const int target = grasp_.target_object_id;
  auto class_of = [&](int id) {
    if (id < 0) return Cause::kTable;
    if (id >= kFixtureObjectIdBegin) return Cause::kFixture;
    return id == target ? Cause::kTarget : Cause::kDistractor;
  };
  // Voxel contacts: find the object whose own voxels (the points the grasp's rule keeps) the link
  // touches, non-target objects first.
  std::vector<std::string> scene_links;
  for (const auto& c : contacts)
    if (c.other == "scene") scene_links.push_back(c.link);
  if (!scene_links.empty()) {
    const collision::PointMatrix& points = obstacles_->full()->points();
    std::vector<int> order = obstacles_->ids();
    if (order.empty()) order.push_back(-1);  // no ids: one group of every point
    std::stable_partition(order.begin(), order.end(), [&](int id) { return id != target; });
    collision::CheckerSettings exact = settings_;
    exact.early_out = false;
    collision::SceneSettings scene_settings = obstacles_->full()->settings();
    scene_settings.table_plane.reset();
    const double r2 = grasp_.epsilon_m * grasp_.epsilon_m;
    for (int id : order) {
      if (grasp_.rule == TargetExclusion::kJaw && id == target && !obstacles_->object_ids().empty()) continue;
      std::vector<Eigen::Index> rows;
      if (obstacles_->object_ids().empty()) {
        for (Eigen::Index i = 0; i < points.rows(); ++i) rows.push_back(i);
      } else {
        rows = obstacles_->rows_of(id);
      }
      collision::PointMatrix mine(static_cast<Eigen::Index>(rows.size()), 3);
      Eigen::Index n = 0;
      for (Eigen::Index r : rows) {
        const Eigen::Vector3d p = points.row(r).transpose();
        if (grasp_.rule == TargetExclusion::kBall && (p - grasp_.grasp_point).squaredNorm() <= r2) continue;
        mine.row(n++) = p.transpose();
      }
      if (n == 0) continue;
      mine.conservativeResize(n, 3);
      collision::CollisionChecker single(geometry_, collision::Scene::from_points(mine, scene_settings), exact);
      for (const auto& c : single.contacts(q, opening_m))
        if (c.other == "scene" && std::find(scene_links.begin(), scene_links.end(), c.link) != scene_links.end())
          return {obstacles_->object_ids().empty() ? Cause::kDistractor : class_of(id), model.link_index(c.link),
                  obstacles_->object_ids().empty() ? -1 : id};
    }
  }
  for (const auto& c : contacts)
    if (c.other == "table") return {Cause::kTable, model.link_index(c.link), -1};
  for (const auto& c : contacts)
    if (c.other != "scene" && c.other != "table" && c.other != "points")
      return {Cause::kSelf, model.link_index(c.link), -1};
  for (const auto& c : contacts)
    if (c.other == "points") return {Cause::kTarget, model.link_index(c.link), target};
  return {};
}

std::shared_ptr<const collision::Scene> build_scene(const SceneInput& input, const LabelSettings& settings) {
  return build_obstacles(input, settings)->full();
}

std::shared_ptr<const Obstacles> build_obstacles(const SceneInput& input, const LabelSettings& settings) {
  const Eigen::Isometry3d base_from_table = input.base_pose.inverse();
  const bool plane_on = settings.use_table_plane && input.table_plane.has_value();
  const bool drop = plane_on && settings.drop_table_points;
  if (!input.object_ids.empty() && input.object_ids.size() != static_cast<std::size_t>(input.points.rows()))
    throw InvalidInput("object_ids has " + std::to_string(input.object_ids.size()) + " entries for " +
                       std::to_string(input.points.rows()) + " points");
  Eigen::Index kept = 0;
  for (Eigen::Index i = 0; i < input.points.rows(); ++i)
    kept += !(drop && !input.object_ids.empty() && input.object_ids[i] < 0);
  collision::PointMatrix points(kept, 3);
  std::vector<int> ids;
  if (!input.object_ids.empty()) ids.reserve(kept);
  for (Eigen::Index i = 0, k = 0; i < input.points.rows(); ++i)
    if (!(drop && !input.object_ids.empty() && input.object_ids[i] < 0)) {
      points.row(k++) = (base_from_table * input.points.row(i).transpose()).transpose();
      if (!input.object_ids.empty()) ids.push_back(input.object_ids[i]);
    }
  collision::SceneSettings scene_settings;
  scene_settings.resolution_m = settings.scene_resolution_m;
  scene_settings.distance_field_margin_m = settings.scene_distance_field_margin_m;
  if (plane_on) {
    // n.x_t + d <= 0 with x_t = R x_b + p  =>  (R^T n).x_b + (n.p + d) <= 0.
    const Eigen::Vector3d n = input.table_plane->head<3>();
    const double norm = n.norm();
    if (!(norm > 0) || !input.table_plane->allFinite())
      throw InvalidInput("table_plane " + fmt((*input.table_plane)[0]) + "," + fmt((*input.table_plane)[1]) + "," +
                         fmt((*input.table_plane)[2]) + "," + fmt((*input.table_plane)[3]) +
                         " has a zero or non-finite normal");
    Eigen::Vector4d plane;
    plane.head<3>() = input.base_pose.linear().transpose() * n / norm;
    plane[3] = (n.dot(input.base_pose.translation()) + (*input.table_plane)[3]) / norm + settings.table_clearance_m;
    scene_settings.table_plane = plane;
  }
  if (points.rows() == 0 && !scene_settings.table_plane) {
    // Nothing at all to collide with: a half-space 1 km below the base stands for "no obstacles"
    // (a Scene needs either points or a plane).
    scene_settings.table_plane = Eigen::Vector4d(0, 0, 1, 1000.0);
  }
  return std::make_shared<const Obstacles>(collision::Scene::from_points(points, scene_settings), std::move(ids));
}

}  // namespace mofeas::labelling
