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

/// A convex solid as half-spaces: x is inside iff n.x <= d for every plane (n, d) = (xyz, w).
using ConvexSolid = std::vector<Eigen::Vector4d>;

/// Spheres whose union contains every triangle and every solid in `solids`, each solid given by its
/// half-spaces and by its boundary triangles, which must be among `triangles`.
///
/// Built by cutting space into cells (slabs along the principal axis, or a box grid in the principal
/// frame; outer cells reach to infinity) and bounding, per cell, the vertices of the triangles clipped to
/// the cell plus the cell corners lying inside some solid. Proof of containment for a solid K: K and the
/// cell C are convex, so K n C is the convex hull of its extreme points. An extreme point x of K n C in
/// the interior of K is extreme in C, i.e. a corner of C inside K (slabs have none). One on K's boundary
/// lies in a boundary triangle T, and T n C (a subset of K n C) has x as an extreme point, i.e. x is a
/// vertex of T clipped to C. The sphere's radius is the true maximum distance to all those points and a
/// ball is convex, so it contains K n C; the cells cover space. Rounding: radii carry a 1e-9 m pad.
std::vector<Sphere> cover_with_spheres(const std::vector<Triangle>& triangles, int max_spheres,
                                       const std::vector<ConvexSolid>& solids = {});

/// Half-spaces of a closed convex polytope given by its boundary triangles (any winding).
ConvexSolid solid_of_triangles(const std::vector<Triangle>& triangles);

/// A closed convex polytope: its vertices and outward-oriented (counter-clockwise seen from outside)
/// triangles indexing them. Every vertex is used by some face.
struct ConvexHull {
  std::vector<Eigen::Vector3d> vertices;
  std::vector<std::array<int, 3>> faces;
};

/// The convex hull of `points`, computed with Qhull (triangulated facets, outward counter-clockwise
/// winding). Throws mofeas::FileError naming `what` if the points are degenerate (coplanar, < 4).
ConvexHull convex_hull(const std::vector<Eigen::Vector3d>& points, const std::string& what);

/// Reads a binary or ASCII STL file. Throws mofeas::FileError naming the file.
std::vector<Triangle> read_stl(const std::string& path);

/// Conservative lower bound of the distance from a point to the union of the occupied octree leaves.
///
/// A dense grid (cell = octree resolution times a power of two, aligned with the octree keys) stores,
/// per cell centre c, a lower bound D(c) of the distance from c to every occupied cell box (from an exact
/// EDT to the occupied cell centres, converted to box distances by a table over the integer squared
/// distance). For any point p: dist(p, occupied boxes) >= D(c) - |p - c| for every centre c. Outside
/// the grid, the distance to the bounding box of all occupied leaves is used (the grid has a margin).
class DistanceField {
 public:
  /// Builds from the octree's occupied leaf boxes (min corner, size). `margin_m` pads the grid.
  DistanceField(const std::vector<std::pair<Eigen::Vector3d, double>>& leaves, double resolution_m, double margin_m,
                std::size_t max_cells);

  /// Never larger than the true distance from p to the nearest occupied leaf box.
  double lower_bound(const Eigen::Vector3d& p) const {
    const Eigen::Vector3d outside = (occupied_min_ - p).cwiseMax(p - occupied_max_).cwiseMax(0.0);
    // (inside the occupied box the distance to it is 0: no square root)
    const double box_distance = (outside.array() > 0.0).any() ? outside.norm() : 0.0;
    const Eigen::Vector3d local = (p - origin_) * inverse_cell_;
    const double fx = std::floor(local.x()), fy = std::floor(local.y()), fz = std::floor(local.z());
    if (fx < 0 || fy < 0 || fz < 0 || fx >= nx_ || fy >= ny_ || fz >= nz_) return box_distance;
    const long ix = static_cast<long>(fx), iy = static_cast<long>(fy), iz = static_cast<long>(fz);
    const double stored = distance_[(iz * ny_ + iy) * nx_ + ix];
    const Eigen::Vector3d centre = origin_ + cell_ * Eigen::Vector3d(fx + 0.5, fy + 0.5, fz + 0.5);
    const double bound = stored - (p - centre).norm();
    return bound > box_distance ? bound : box_distance;
  }
  /// A tighter bound at the price of 8 lookups: each of the 8 cell centres around p gives
  /// D(c) - |p - c|, and the largest is used. Still never larger than
  /// the true distance; the checker asks for it only where lower_bound() alone is not enough.
  double tight_lower_bound(const Eigen::Vector3d& p) const {
    const Eigen::Vector3d outside = (occupied_min_ - p).cwiseMax(p - occupied_max_).cwiseMax(0.0);
    const double box_distance = outside.norm();
    // Cell-centre coordinates: centres sit at integer + 0.5 in cell units.
    const Eigen::Vector3d local = (p - origin_) * inverse_cell_ - Eigen::Vector3d::Constant(0.5);
    const double fx = std::floor(local.x()), fy = std::floor(local.y()), fz = std::floor(local.z());
    if (fx < 0 || fy < 0 || fz < 0 || fx + 1 >= nx_ || fy + 1 >= ny_ || fz + 1 >= nz_) return lower_bound(p);
    const long ix = static_cast<long>(fx), iy = static_cast<long>(fy), iz = static_cast<long>(fz);
    double best = box_distance;
    for (int corner = 0; corner < 8; ++corner) {
      const long cx = ix + (corner & 1), cy = iy + ((corner >> 1) & 1), cz = iz + ((corner >> 2) & 1);
      const Eigen::Vector3d centre = origin_ + cell_ * Eigen::Vector3d(cx + 0.5, cy + 0.5, cz + 0.5);
      const double bound = distance_[(cz * ny_ + cy) * nx_ + cx] - (p - centre).norm();
      if (bound > best) best = bound;
    }
    return best;
  }
  double cell_m() const { return cell_; }
  std::size_t cells() const { return distance_.size(); }

 private:
  Eigen::Vector3d origin_, occupied_min_, occupied_max_;
  double cell_ = 0.0, inverse_cell_ = 0.0;
  long nx_ = 0, ny_ = 0, nz_ = 0;
  std::vector<float> distance_;
};

/// The octree's occupied leaves as FCL's own traversal sees them, for the checker's exact test near
/// contact. `boxes` are the leaf bounding boxes computed exactly as fcl::OcTree's collision traversal
/// computes them (fcl::computeChildBV from getRootBV(), skipping the subtrees it skips: free inner
/// nodes), so a test on them is bit-for-bit FCL's leaf test. `grid` maps a resolution cell (by the
/// leaf centre) to its leaf, -1 where none.
struct LeafIndex {
  std::vector<fcl::AABB<double>> boxes;
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  double cell = 0.0, inverse_cell = 0.0;
  long nx = 0, ny = 0, nz = 0;
  std::vector<int> grid;
  int at(long x, long y, long z) const { return grid[(z * ny + y) * nx + x]; }
  /// The leaves again, by block of kBlock^3 cells: block b's leaves are block_leaves[block_start[b],
  /// block_start[b + 1]); blocks are indexed like the grid, over bnx x bny x bnz.
  static constexpr long kBlock = 4;
  long bnx = 0, bny = 0, bnz = 0;
  std::vector<int> block_start, block_leaves;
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
  /// A scene made by without_ball() inherits its parent's field instead: removing points only makes
  /// true distances larger, so the parent's lower bound stays a valid (slightly looser) one.
  const DistanceField* distance_field() const { return shared_distance_field().get(); }
  std::shared_ptr<const DistanceField> shared_distance_field() const;
  std::shared_ptr<const DistanceField> inherited_field;
  /// Built on first use (thread-safe), always from this scene's own octree; null without one (or when
  /// the leaves spread over more cells than distance_field_max_cells).
  const LeafIndex* leaf_index() const;

 private:
  mutable std::once_flag leaf_once_;
  mutable std::unique_ptr<const LeafIndex> leaf_index_;
  mutable std::once_flag field_once_;
  mutable std::shared_ptr<const DistanceField> field_;
};

/// One FCL primitive or mesh of a link, with its pose in the link frame.
struct LinkShape {
  std::shared_ptr<fcl::CollisionGeometry<double>> geometry;
  Eigen::Isometry3d origin = Eigen::Isometry3d::Identity();
  /// Meshes: the distinct vertices (of the hull when solid), in the link frame. FCL's verdict against a
  /// half-space is "some vertex has n.x - d <= 0", both for a solid convex mesh (convexHalfspaceIntersect)
  /// and for a triangle surface (halfspaceTriangleIntersect on every triangle), i.e. the same test over
  /// these vertices, which the early-out path evaluates without FCL's traversal.
  std::vector<Eigen::Vector3d> link_vertices;
  /// fcl::computeBV of the geometry at the identity, as FCL's shape-vs-octree collision computes it.
  fcl::AABB<double> local_aabb;
  /// Solid convex shapes (hull meshes, boxes): their faces' half-spaces n.x <= d in the link frame
  /// (unit n, coplanar faces once), for the exact test's separating-plane shortcut. Empty otherwise.
  std::vector<Eigen::Vector4d> planes;
  /// kMesh: an STL mesh, as fcl::Convex (solid links) or as a BVH of triangles.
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
  GeometrySettings settings;
  std::vector<LinkGeometry> links;              ///< Links that have collision geometry, model order.
  std::vector<std::pair<int, int>> self_pairs;  ///< Indices into `links` checked for self-collision.
  std::vector<int> gripper;                     ///< Indices into `links`: the hand and its fingers.
  int total_spheres = 0;
};

}  // namespace mofeas::collision
