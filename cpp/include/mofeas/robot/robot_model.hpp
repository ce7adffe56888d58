// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <map>
#include <set>
#include <string>
#include <utility>
#include <vector>

namespace mofeas::robot {

/// Joint configurations, one per row: (N, dof), row-major (numpy's layout).
using ConfigurationMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
/// One verdict per item of a batch.
using BoolVector = Eigen::Array<bool, Eigen::Dynamic, 1>;

/// One collision primitive of a link, in the link frame.
struct CollisionShape {
  enum class Type { kMesh, kBox, kSphere, kCylinder };
  Type type = Type::kMesh;
  std::string mesh_path;  ///< Resolved absolute path (kMesh only).
  Eigen::Vector3d mesh_scale = Eigen::Vector3d::Ones();
  Eigen::Vector3d box_size = Eigen::Vector3d::Zero();  ///< Full extents (kBox).
  double radius = 0.0;                                 ///< kSphere, kCylinder.
  double length = 0.0;                                 ///< kCylinder.
  Eigen::Isometry3d origin = Eigen::Isometry3d::Identity();
};

/// How a link moves relative to its parent.
enum class JointType {
  kFixed,   ///< Rigid.
  kArm,     ///< A revolute joint of the serial arm chain, driven by q[joint_index].
  kFinger,  ///< A prismatic gripper joint, driven by half the finger opening.
};

/// A link and the joint that attaches it to its parent. Links are stored parents first.
struct Link {
  std::string name;
  int parent = -1;                                                 ///< Index into links(), -1 for the root.
  Eigen::Isometry3d joint_origin = Eigen::Isometry3d::Identity();  ///< Parent link -> joint frame.
  JointType joint_type = JointType::kFixed;
  std::string joint_name;
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();  ///< Joint axis in the joint frame.
  int joint_index = -1;                             ///< kArm: index into q.
  double finger_lower = 0.0, finger_upper = 0.0;    ///< kFinger: travel limits (m).
  std::vector<CollisionShape> collisions;
};

/// Options for RobotModel::load.
struct RobotLoadOptions {
  std::string srdf_path;                            ///< Optional: home state and allowed-collision pairs.
  std::string base_link;                            ///< Empty: the URDF root.
  std::string tip_link = "panda_hand_tcp";          ///< The TCP frame; the arm chain ends here.
  std::map<std::string, std::string> package_dirs;  ///< package name -> directory, for package:// URIs.
};

/// A serial-chain robot parsed from URDF (urdfdom) plus optional SRDF.
///
/// The actuated joints from base to tip form the arm chain. Links hanging off the chain through fixed
/// joints or prismatic gripper joints are kept (fingers move with the opening); any other actuated
/// branch is rejected as "not a serial chain". Immutable after loading, so safe to share across threads.
class RobotModel {
 public:
  /// Parses `urdf_path`. Throws mofeas::FileError naming the file and element on any problem.
  static RobotModel load(const std::string& urdf_path, const RobotLoadOptions& options = {});

  const std::string& name() const { return name_; }
  const std::string& urdf_path() const { return urdf_path_; }
  int dof() const { return static_cast<int>(joint_names_.size()); }
  const std::vector<std::string>& joint_names() const { return joint_names_; }
  const Eigen::VectorXd& lower_limits() const { return lower_; }
  const Eigen::VectorXd& upper_limits() const { return upper_; }
  /// SRDF group_state "default" if present, else the midpoint of the limits.
  const Eigen::VectorXd& home() const { return home_; }
  /// Largest finger opening (sum of both fingers' travel), metres.
  double max_opening() const { return max_opening_; }

  const std::vector<Link>& links() const { return links_; }
  /// Index of a link; throws mofeas::InvalidInput naming the link if unknown.
  int link_index(const std::string& name) const;
  int tip_index() const { return tip_index_; }
  /// Links on the base..tip path (indices), base first.
  const std::vector<int>& chain() const { return chain_; }

  /// True if the pair (any order) is exempt from self-collision checking (SRDF disable_collisions).
  bool collision_allowed(int link_a, int link_b) const;
  const std::set<std::pair<int, int>>& allowed_collision_pairs() const { return allowed_pairs_; }

  /// Throws mofeas::InvalidInput if q has the wrong size, a non-finite entry, or leaves the limits
  /// by more than `tolerance` (radians). Names the joint and value.
  void check_configuration(const Eigen::VectorXd& q, double tolerance = 1e-9) const;
  bool within_limits(const Eigen::VectorXd& q, double tolerance = 1e-9) const;

 private:
  std::string name_, urdf_path_;
  std::vector<Link> links_;
  std::map<std::string, int> link_lookup_;
  std::vector<int> chain_;
  int tip_index_ = -1;
  std::vector<std::string> joint_names_;
  Eigen::VectorXd lower_, upper_, home_;
  double max_opening_ = 0.0;
  std::set<std::pair<int, int>> allowed_pairs_;
};

}  // namespace mofeas::robot
