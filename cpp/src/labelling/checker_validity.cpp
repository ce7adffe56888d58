// SPDX-License-Identifier: Apache-2.0
// The labeller's link to mofeas::collision: the production ValidityModel and the scene builder.
#include <cmath>
#include <cstdio>

#include "mofeas/common/error.hpp"
#include "mofeas/labelling/labeller.hpp"

namespace mofeas::labelling {
namespace {
std::string fmt(double value) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%.17g", value);
  return buffer;
}
}  // namespace

CheckerValidity::CheckerValidity(std::shared_ptr<const collision::RobotGeometry> geometry,
                                 std::shared_ptr<const collision::Scene> scene, collision::CheckerSettings settings)
    : geometry_(std::move(geometry)),
      settings_(settings),
      full_scene_(scene),
      full_checker_(std::make_unique<collision::CollisionChecker>(geometry_, scene, settings)) {}

void CheckerValidity::set_scene(std::shared_ptr<const collision::Scene> scene) {
  full_scene_ = scene;
  full_checker_->set_scene(std::move(scene));
  reduced_ = Reduced::kSameAsFull;
}

void CheckerValidity::exclude_ball(const Eigen::Vector3d& center, double radius_m) {
  const collision::PointMatrix& points = full_scene_->points();
  bool any_inside = false;
  const double r2 = radius_m * radius_m;
  for (Eigen::Index i = 0; i < points.rows() && !any_inside; ++i)
    any_inside = (points.row(i).transpose() - center).squaredNorm() <= r2;
  ball_center_ = center;
  ball_radius_m_ = radius_m;
  reduced_ = any_inside ? Reduced::kPending : Reduced::kSameAsFull;
}

bool CheckerValidity::is_valid(const double* q, double opening_m) {
  if (full_checker_->is_valid_unchecked(q, opening_m)) return true;  // free with more obstacles: free
  if (reduced_ == Reduced::kSameAsFull) return false;
  if (reduced_ == Reduced::kPending) {
    auto reduced = full_scene_->without_ball(ball_center_, ball_radius_m_);
    if (reduced_checker_)
      reduced_checker_->set_scene(std::move(reduced));
    else
      reduced_checker_ = std::make_unique<collision::CollisionChecker>(geometry_, std::move(reduced), settings_);
    reduced_ = Reduced::kReady;
    ++reduced_built_;
  }
  return reduced_checker_->is_valid_unchecked(q, opening_m);
}

std::shared_ptr<const collision::Scene> build_scene(const SceneInput& input, const LabelSettings& settings) {
  const Eigen::Isometry3d base_from_table = input.base_pose.inverse();
  const bool plane_on = settings.use_table_plane && input.table_plane.has_value();
  const bool drop = plane_on && settings.drop_table_points;
  if (!input.object_ids.empty() && input.object_ids.size() != static_cast<std::size_t>(input.points.rows()))
    throw InvalidInput("object_ids has " + std::to_string(input.object_ids.size()) + " entries for " +
                       std::to_string(input.points.rows()) + " points");
  Eigen::Index kept = 0;
  for (Eigen::Index i = 0; i < input.points.rows(); ++i) kept += !(drop && !input.object_ids.empty() && input.object_ids[i] < 0);
  collision::PointMatrix points(kept, 3);
  for (Eigen::Index i = 0, k = 0; i < input.points.rows(); ++i)
    if (!(drop && !input.object_ids.empty() && input.object_ids[i] < 0))
      points.row(k++) = (base_from_table * input.points.row(i).transpose()).transpose();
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
  return collision::Scene::from_points(points, scene_settings);
}

}  // namespace mofeas::labelling
