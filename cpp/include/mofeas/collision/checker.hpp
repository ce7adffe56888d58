// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "mofeas/collision/scene.hpp"
#include "mofeas/robot/robot_model.hpp"

namespace mofeas::collision {

/// How the robot's geometry is prepared.
struct GeometrySettings {
  /// Upper bound on the spheres of each link's conservative cover (used only by the early-out).
  int max_spheres_per_link = 8;
};

/// FCL collision geometry of every robot link, built once from the model's meshes and primitives.
/// Immutable: share one between all checkers and threads.
class RobotGeometry {
 public:
  /// Throws mofeas::FileError naming the mesh file if one cannot be read (missing, truncated,
  /// not STL, no triangles, NaN vertices).
  static std::shared_ptr<const RobotGeometry> build(std::shared_ptr<const robot::RobotModel> model,
                                                    const GeometrySettings& settings = {});
  const robot::RobotModel& model() const;
  ~RobotGeometry();

  struct Impl;
  const Impl& impl() const { return *impl_; }

 private:
  explicit RobotGeometry(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

/// One pair in contact. `other` is a robot link name, "scene" (the octree) or "table".
struct Contact {
  std::string link;
  std::string other;
};

struct CheckerSettings {
  bool self_collision = true;  ///< Check link pairs except the model's allowed pairs.
  /// Certify "free" early with conservative sphere covers (against a distance field of the octree, the
  /// table plane and each other) and run the exact FCL test only where a cover comes within
  /// `early_out_margin_m`. The verdict is the same as with the early-out off, only faster.
  bool early_out = true;
  /// Clearance a cover must keep to skip the exact test; absorbs FCL's GJK tolerance and rounding.
  double early_out_margin_m = 1e-4;
};

/// Collision queries of the robot against a Scene.
///
/// Not thread-safe (it keeps per-query FCL objects): use one checker per thread. The RobotGeometry and
/// Scene it points to are shared read-only. Methods without `_unchecked` validate their input
/// (finite, in limits, right size) and throw mofeas::InvalidInput naming the value.
class CollisionChecker {
 public:
  CollisionChecker(std::shared_ptr<const RobotGeometry> geometry, std::shared_ptr<const Scene> scene,
                   CheckerSettings settings = {});
  void set_scene(std::shared_ptr<const Scene> scene);
  const Scene& scene() const;
  const robot::RobotModel& model() const;

  /// True if configuration q with finger opening `opening_m` is free of scene, table and self contact.
  bool is_valid(const Eigen::VectorXd& q, double opening_m = 0.0);
  bool is_valid_unchecked(const double* q, double opening_m);

  /// Every link pair in contact at q.
  std::vector<Contact> contacts(const Eigen::VectorXd& q, double opening_m = 0.0);

  /// The gripper alone (hand and fingers, no arm) placed with its TCP at `tcp_pose`: true if it
  /// touches the scene or table.
  bool gripper_in_collision(const Eigen::Isometry3d& tcp_pose, double opening_m);
  std::vector<Contact> gripper_contacts(const Eigen::Isometry3d& tcp_pose, double opening_m);

  /// Throws mofeas::InvalidInput naming the value if q (size, finite, limits) or the opening
  /// (finite, within [0, model().max_opening()]) is not acceptable; what is_valid checks first.
  void validate(const Eigen::VectorXd& q, double opening_m) const;
  void validate_opening(double opening_m) const;

  /// Number of exact (FCL narrow-phase) tests run so far; for benchmarks.
  std::uint64_t exact_tests() const;
  const CheckerSettings& settings() const;
  ~CollisionChecker();

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace mofeas::collision
