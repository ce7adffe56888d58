// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <Eigen/Dense>
#include <cstddef>
#include <memory>
#include <optional>
#include <vector>

namespace fcl {
template <typename S>
class OcTree;
}

namespace mofeas::collision {

class DistanceField;  // Private: the checker's conservative early-out structure.

using PointMatrix = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;

/// How a scene cloud becomes an obstacle.
struct SceneSettings {
  double resolution_m = 0.01;  ///< OctoMap leaf size.
  /// Optional table half-space in the robot base frame: points x with n.x + d <= 0 are solid, where
  /// table_plane = (n, d). A non-unit n is normalised (same half-space); a zero or non-finite one is
  /// InvalidInput. Empty: no table.
  std::optional<Eigen::Vector4d> table_plane;
  /// Padding of the conservative distance field (the checker's early-out) around the occupied leaves.
  /// Sphere centres outside it fall back to the distance to the occupied bounding box.
  double distance_field_margin_m = 0.15;
  /// Cell budget of that field; beyond it the field coarsens by powers of two (still conservative).
  std::size_t distance_field_max_cells = std::size_t{8} << 20;

  /// Valid ranges: resolution_m in [kMinResolutionM, kMaxResolutionM] (2 mm to 10 cm), the distance field's
  /// margin finite and in [0, 1] m, at least 64 field cells, a table plane finite with a non-zero normal.
  /// Throws mofeas::InvalidInput naming `prefix` + the field, the value and the range. Scene::from_points()
  /// calls it.
  void validate(const std::string& prefix = "SceneSettings.") const;
  static constexpr double kMinResolutionM = 0.002;
  static constexpr double kMaxResolutionM = 0.1;
};

/// An obstacle scene: an OctoMap octree built from a point cloud (robot base frame), wrapped for FCL,
/// plus an optional table half-space. Immutable once built: share one Scene read-only between threads.
class Scene {
 public:
  /// Builds the octree: each point marks its own voxel occupied (updateNode on the point's key, then
  /// updateInnerOccupancy; no ray casting, no pruning). Throws mofeas::InvalidInput naming the row on
  /// NaN/inf points or points outside the octree's range, and on a non-positive resolution or a bad
  /// table plane. An empty cloud is allowed only when a table plane is given (otherwise InvalidInput:
  /// empty scene).
  static std::shared_ptr<const Scene> from_points(const PointMatrix& points, const SceneSettings& settings = {});

  /// The same scene with every point within `radius_m` of `center` removed (the labeller's epsilon-ball
  /// around the grasp point). The original is unchanged. The result may be empty (then octree() is null).
  /// Throws InvalidInput on a non-finite centre or a negative/non-finite radius. Cheap (no distance-field rebuild: the
  /// new scene shares this one's conservative field, still a valid bound after removing points).
  std::shared_ptr<const Scene> without_ball(const Eigen::Vector3d& center, double radius_m) const;

  /// The same scene without the points whose entry in `remove` is true (one entry per point; throws
  /// InvalidInput otherwise). Shares this scene's distance field like without_ball().
  std::shared_ptr<const Scene> without_rows(const std::vector<bool>& remove) const;

  const PointMatrix& points() const;
  const SceneSettings& settings() const;
  /// The FCL octree (occupied leaves only); null if the cloud is empty.
  const std::shared_ptr<const fcl::OcTree<double>>& octree() const;
  /// Number of occupied octree leaves (voxels).
  std::size_t occupied_leaf_count() const;
  ~Scene();

  struct Impl;
  const Impl& impl() const;

 private:
  explicit Scene(std::unique_ptr<Impl> impl);
  static std::shared_ptr<const Scene> build(PointMatrix points, SceneSettings settings,
                                            std::shared_ptr<const DistanceField> inherited_field = nullptr);
  std::unique_ptr<Impl> impl_;
};

}  // namespace mofeas::collision
