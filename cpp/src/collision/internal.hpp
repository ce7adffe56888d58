// SPDX-License-Identifier: Apache-2.0
// Private to src/collision: the Impl structs shared by scene.cpp, robot_geometry.cpp and checker.cpp.
#pragma once

#include <fcl/fcl.h>
#include <fcl/geometry/octree/octree.h>
#include <octomap/OcTree.h>

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <array>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "mofeas/collision/checker.hpp"
#include "mofeas/collision/scene.hpp"

namespace mofeas::collision {

/// A sphere in some frame (link frame for the robot's covers).
struct Sphere {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  double radius = 0.0;
};

using Triangle = std::array<Eigen::Vector3d, 3>;

/// Spheres whose union contains every triangle (and, for convex geometry, the solid it bounds).
/// Built by cutting the triangles into slabs along their principal axis and bounding each slab's
/// clipped polygons; the radius is always the true maximum distance, so the cover is exact-conservative.
std::vector<Sphere> cover_with_spheres(const std::vector<Triangle>& triangles, int max_spheres);

/// Reads a binary or ASCII STL file. Throws mofeas::FileError naming the file.
std::vector<Triangle> read_stl(const std::string& path);

/// Conservative lower bound of the distance from a point to the union of the occupied octree leaves.
///
/// A dense grid (cell = octree resolution times a power of two, aligned with the octree keys) stores,
/// per cell centre, the exact Euclidean distance to the nearest occupied cell centre. For any point p in
/// cell c: dist(p, occupied boxes) >= D(c) - |p - c| - cell*sqrt(3)/2. Outside the grid, the distance
/// to the bounding box of all occupied leaves is used (the grid has a margin, so that bound is large).
class DistanceField {
 public:
  /// Builds from the octree's occupied leaf boxes (min corner, size). `margin_m` pads the grid.
  DistanceField(const std::vector<std::pair<Eigen::Vector3d, double>>& leaves, double resolution_m,
                double margin_m, std::size_t max_cells);

  /// Never larger than the true distance from p to the nearest occupied leaf box.
  double lower_bound(const Eigen::Vector3d& p) const {
    const Eigen::Vector3d outside = (occupied_min_ - p).cwiseMax(p - occupied_max_).cwiseMax(0.0);
    const double box_distance = outside.norm();
    const Eigen::Vector3d local = (p - origin_) * inverse_cell_;
    const double fx = std::floor(local.x()), fy = std::floor(local.y()), fz = std::floor(local.z());
    if (fx < 0 || fy < 0 || fz < 0 || fx >= nx_ || fy >= ny_ || fz >= nz_) return box_distance;
    const long ix = static_cast<long>(fx), iy = static_cast<long>(fy), iz = static_cast<long>(fz);
    const double stored = distance_[(iz * ny_ + iy) * nx_ + ix];
    const Eigen::Vector3d centre = origin_ + cell_ * Eigen::Vector3d(fx + 0.5, fy + 0.5, fz + 0.5);
    const double bound = stored - (p - centre).norm() - half_diagonal_;
    return bound > box_distance ? bound : box_distance;
  }
  double cell_m() const { return cell_; }
  std::size_t cells() const { return distance_.size(); }

 private:
  Eigen::Vector3d origin_, occupied_min_, occupied_max_;
  double cell_ = 0.0, inverse_cell_ = 0.0, half_diagonal_ = 0.0;
  long nx_ = 0, ny_ = 0, nz_ = 0;
  std::vector<float> distance_;
};

struct Scene::Impl {
  PointMatrix points;
  SceneSettings settings;
  std::shared_ptr<const octomap::OcTree> octomap_tree;
  std::shared_ptr<const fcl::OcTree<double>> octree;
  std::shared_ptr<const fcl::Halfspace<double>> table;
  /// Occupied leaves: (min corner, edge length).
  std::vector<std::pair<Eigen::Vector3d, double>> leaves;

  /// Built on first use (thread-safe): scenes that are only ever checked exactly never pay for it.
  const DistanceField* distance_field() const;

 private:
  mutable std::once_flag field_once_;
  mutable std::unique_ptr<DistanceField> field_;
};

/// One FCL primitive or mesh of a link, with its pose in the link frame.
struct LinkShape {
  std::shared_ptr<fcl::CollisionGeometry<double>> geometry;
  Eigen::Isometry3d origin = Eigen::Isometry3d::Identity();
  /// Meshes: the distinct vertices, in the link frame. FCL's mesh-vs-half-space verdict is "some
  /// triangle has a vertex with n.x - d <= 0" (halfspaceTriangleIntersect), i.e. the same test over
  /// these vertices, which the early-out path evaluates without FCL's BVH traversal.
  std::vector<Eigen::Vector3d> link_vertices;
  enum class Kind { kMesh, kBox, kOther } kind = Kind::kOther;
};

/// All collision geometry of one link.
struct LinkGeometry {
  int link_index = -1;
  std::string name;
  std::vector<LinkShape> shapes;
  std::vector<Sphere> spheres;  ///< Cover in the link frame.
  Sphere bound;                 ///< One sphere containing all of `spheres`.
  /// The link's pose depends on neither q nor the opening (the base and links fixed to it): its
  /// verdicts against a scene are computed once per scene, exactly, and reused.
  bool is_static = false;
};

struct RobotGeometry::Impl {
  std::shared_ptr<const robot::RobotModel> model;
  std::vector<LinkGeometry> links;              ///< Links that have collision geometry, model order.
  std::vector<std::pair<int, int>> self_pairs;  ///< Indices into `links` checked for self-collision.
  std::vector<int> gripper;                     ///< Indices into `links`: the hand and its fingers.
  int total_spheres = 0;
};

}  // namespace mofeas::collision
