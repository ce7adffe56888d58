// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <cmath>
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
  int max_spheres_per_link = 16;
  /// Each STL link mesh becomes the solid convex hull of its vertices (fcl::Convex; the shipped Panda
  /// meshes are convex to within 1 mm), so an obstacle wholly inside a link is a contact. False: the
  /// mesh's triangle surface (fcl::BVHModel), which misses obstacles that touch no triangle; kept for
  /// comparison only.
  bool solid_links = true;

  /// Valid ranges: max_spheres_per_link >= 1. Throws mofeas::InvalidInput naming `prefix` + the field.
  /// RobotGeometry::build() calls it.
  void validate(const std::string& prefix = "GeometrySettings.") const;
  /// Field by field (every field above): shared_geometry() shares a geometry between equal settings.
  bool operator==(const GeometrySettings& other) const {
    return max_spheres_per_link == other.max_spheres_per_link && solid_links == other.solid_links;
  }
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
  const GeometrySettings& settings() const;
  ~RobotGeometry();

  struct Impl;
  const Impl& impl() const { return *impl_; }

 private:
  explicit RobotGeometry(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

/// The one RobotGeometry of (model, settings) in this process: built on first use, then shared by every
/// caller asking for the same model object and settings (the Python bindings, the labeller, the cascade), so
/// a model's meshes are read once. The cache keeps a geometry while its model is in use elsewhere (held by
/// anyone but the geometry itself) and drops it afterwards. Thread-safe; throws what build() throws.
std::shared_ptr<const RobotGeometry> shared_geometry(const std::shared_ptr<const robot::RobotModel>& model,
                                                     const GeometrySettings& settings = {});

/// Obstacles given as points with a clearance: a robot link touches them when it comes within
/// `clearance_m` of a point (FCL: the link's solid against a sphere of that radius; a point inside the
/// link is a contact too). The labeller judges a grasp's own target this way (docs/labeller.md).
/// Immutable: share it read-only between checkers.
class PointObstacles {
 public:
  /// Throws InvalidInput on non-finite points or a clearance that is negative or not finite.
  static std::shared_ptr<const PointObstacles> make(PointMatrix points, double clearance_m);
  const PointMatrix& points() const { return points_; }
  double clearance_m() const { return clearance_m_; }
  /// Axis-aligned bounds of the points (min > max when there are none).
  const Eigen::Vector3d& lower() const { return lower_; }
  const Eigen::Vector3d& upper() const { return upper_; }

 private:
  PointMatrix points_;
  double clearance_m_ = 0.0;
  Eigen::Vector3d lower_, upper_;
};

/// The region the open jaw closes over, in the TCP frame (z = approach, y = finger travel, x = finger
/// breadth) at a given opening, computed from the gripper's collision geometry by forward kinematics:
/// |x| <= half_breadth_m, |y| < half_gap_m, palm_z_m < z <= tip_z_m. half_gap_m is the smallest |y| of
/// any finger vertex (the pads' inner faces), half_breadth_m the largest |x| of any finger vertex,
/// tip_z_m the largest z of any finger vertex (the fingertips) and palm_z_m the largest z of any vertex
/// of the rest of the gripper (the hand's palm). No gripper geometry lies inside it.
struct JawRegion {
  double half_breadth_m = 0.0, half_gap_m = 0.0, palm_z_m = 0.0, tip_z_m = 0.0;
  bool contains(const Eigen::Vector3d& p_tcp) const {
    return std::abs(p_tcp.x()) <= half_breadth_m && std::abs(p_tcp.y()) < half_gap_m && p_tcp.z() > palm_z_m &&
           p_tcp.z() <= tip_z_m;
  }
};
/// Throws InvalidInput on an opening outside [0, max_opening].
JawRegion jaw_region(const RobotGeometry& geometry, double opening_m);

/// The gripper's collision solids in the hand frame, as the checker holds them: what the learned models'
/// clearance features measure (mofeas.models.preprocess.clearance builds its buffers from this, so the two
/// cannot drift apart). The hand is the gripper's one link that no finger joint moves; the fingers' boxes are
/// given at zero opening and move by `travel * opening_m / 2`.
struct GripperSolids {
  struct Box {
    std::string link;                                        ///< The finger link it belongs to.
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();  ///< Box frame in the hand frame, zero opening.
    Eigen::Vector3d half_extents = Eigen::Vector3d::Zero();
    Eigen::Vector3d travel = Eigen::Vector3d::Zero();  ///< Unit direction its finger moves in (hand frame).
    /// Every corner lies inside the hand's hull at zero and at full opening: the box never decides a contact
    /// the hull does not (the Panda's carriage sledges).
    bool inside_hand = false;
  };
  std::string hand_link;
  std::vector<Box> finger_boxes;
  std::vector<Eigen::Vector4d> hand_planes;    ///< The hand's solid hull: n.x <= d, unit n, coplanar faces once.
  std::vector<Eigen::Vector3d> hand_vertices;  ///< The hull's vertices.
  Eigen::Isometry3d tcp_pose = Eigen::Isometry3d::Identity();  ///< The TCP in the hand frame.
};
/// Throws InvalidInput when the gripper is not one solid hand (GeometrySettings::solid_links) plus fingers
/// made of boxes moved by finger joints.
GripperSolids gripper_solids(const RobotGeometry& geometry);

/// One pair in contact. `other` is a robot link name, "scene" (the octree), "table" or "points"
/// (the PointObstacles).
struct Contact {
  std::string link;
  std::string other;
};

struct CheckerSettings {
  bool self_collision = true;  ///< Check link pairs except the model's allowed pairs.
  /// Certify "free" early with conservative sphere covers (against a distance field of the octree, the
  /// table plane and each other) and run the exact test only where a cover comes within
  /// `early_out_margin_m`. The verdict is the same as with the early-out off, only faster (tests compare
  /// them on thousands of configurations). On this path links fixed to the base are tested once per
  /// scene, the table test evaluates FCL's own half-space predicates without its BVH traversal, and
  /// the remaining FCL tests run deepest cover overlap first. Off: every link against FCL's octree and
  /// half-space and every checked pair, on every query (the reference).
  bool early_out = true;
  /// Clearance a cover must keep to skip the exact test; absorbs FCL's GJK tolerance and rounding.
  double early_out_margin_m = 1e-4;
  /// With the early-out: the exact link-vs-octree test runs FCL's own leaf test (OBB overlap, then GJK
  /// on the leaf box FCL's traversal computes) on the occupied leaves within early_out_margin_m of the
  /// link's cover, found through a per-scene grid, instead of FCL's traversal from the octree's root,
  /// which prunes only by the link's loose OBB. Same verdicts (tests compare them on 100,000
  /// configurations near obstacles), fewer GJK calls. False: FCL's traversal (the baseline).
  bool leaf_test = true;

  /// Valid ranges: early_out_margin_m finite and in [0, 0.01] m (a negative margin would make the early-out
  /// unsound). Throws mofeas::InvalidInput naming `prefix` + the field. The checker's constructor calls it.
  void validate(const std::string& prefix = "CheckerSettings.") const;
};

/// Collision queries of the robot against a Scene.
///
/// Contact means FCL reports an intersection: link meshes are solid convex hulls of their STL vertices
/// (with GeometrySettings::solid_links, the default; otherwise triangle surfaces), primitives are solid,
/// the scene is the set of occupied octree voxels (each a resolution-sized box) plus the table half-space.
///
/// Not thread-safe (it keeps per-query FCL objects): use one checker per thread. The RobotGeometry and
/// Scene it points to are shared read-only. Methods without `_unchecked` validate their input
/// (finite, in limits, right size) and throw mofeas::InvalidInput naming the value.
class CollisionChecker {
 public:
  CollisionChecker(std::shared_ptr<const RobotGeometry> geometry, std::shared_ptr<const Scene> scene,
                   CheckerSettings settings = {});
  /// Adds (or, with null, removes) point obstacles with a clearance; they count in every query.
  void set_point_obstacles(std::shared_ptr<const PointObstacles> points);
  /// Switches to another scene (e.g. one from Scene::without_ball); builds its distance field now if the
  /// early-out needs it and it has none yet, so the first query is not slowed down.
  void set_scene(std::shared_ptr<const Scene> scene);
  const Scene& scene() const;
  const robot::RobotModel& model() const;

  /// True if configuration q with finger opening `opening_m` is free of scene, table and self contact.
  bool is_valid(const Eigen::VectorXd& q, double opening_m = 0.0);
  /// As is_valid without validation: q points to model().dof() finite in-limit values.
  bool is_valid_unchecked(const double* q, double opening_m);
  /// is_valid of every row of q (N, dof), in row order. Validates the opening, then every row (InvalidInput
  /// naming the row, "q[i]: ..."), before the first check.
  robot::BoolVector is_valid_batch(const Eigen::Ref<const robot::ConfigurationMatrix>& q, double opening_m = 0.0);

  /// Validity of q with a certificate for the straight motion through it (docs/labeller.md, "Certified
  /// edges"). Returns -1 if q is in contact (the exact verdict of is_valid_unchecked), otherwise the
  /// largest tau >= 0 it can prove: every configuration q + t * direction with |t| <= tau is free by the
  /// same exact test. The proof: every link's sphere cover keeps a clearance c > early_out_margin_m from
  /// the distance field, the table, the point obstacles' bounding box and the other links' covers, and
  /// no point of a link moves by more than sum_j reach_lj |t direction_j| (reach_lj bounds the distance
  /// of the link's cover from joint j's axis over all configurations), so the covers stay clear. tau = 0
  /// when a cover is within the margin (the exact test decided q alone) or with the early-out off.
  /// q and direction point to model().dof() finite values; q within limits.
  double free_extent_unchecked(const double* q, const double* direction, double opening_m);
  /// reach_lj: the bound above, per checked link (rows: collision_link_names order) and joint.
  Eigen::MatrixXd joint_reach() const;

  /// Every contact at q: (link, "scene"), (link, "table") and (link, other link) for checked pairs.
  std::vector<Contact> contacts(const Eigen::VectorXd& q, double opening_m = 0.0);

  /// The gripper alone (hand and fingers, no arm) placed with its TCP at `tcp_pose` (base frame), each
  /// link relative to the TCP as in the robot's FK at that opening: true if it touches the scene or table.
  /// The gripper is the nearest TCP ancestor carrying finger joints (panda_hand) with its subtree.
  /// Throws InvalidInput on a non-finite pose, a rotation block that is not a rotation, or a bad opening.
  bool gripper_in_collision(const Eigen::Isometry3d& tcp_pose, double opening_m);
  /// gripper_in_collision of every pose, in order (InvalidInput naming the pose, "tcp_poses[i]: ...").
  robot::BoolVector gripper_in_collision_batch(const std::vector<Eigen::Isometry3d>& tcp_poses, double opening_m);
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
