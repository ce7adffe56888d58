// SPDX-License-Identifier: Apache-2.0
// FCL geometry of the robot's links (STL meshes as solid convex hulls, fcl::Convex, or optionally as
// OBBRSS triangle-surface BVHs; URDF primitives as FCL shapes) and the conservative sphere covers the
// checker's early-out tests first.
#include <fcl/geometry/shape/utility.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <limits>
#include <mutex>
#include <set>
#include <sstream>

#include "internal.hpp"
#include "mofeas/common/error.hpp"
#include "mofeas/common/random.hpp"
#include "mofeas/common/validate.hpp"

namespace mofeas::collision {
namespace {

using robot::CollisionShape;

std::vector<Triangle> parse_ascii_stl(const std::string& text, const std::string& path) {
  std::istringstream in(text);
  std::string token;
  std::vector<Eigen::Vector3d> vertices;
  while (in >> token) {
    if (token != "vertex") continue;
    Eigen::Vector3d v;
    if (!(in >> v.x() >> v.y() >> v.z()))
      throw FileError(path + ": malformed ASCII STL: vertex " + std::to_string(vertices.size()) +
                      " does not have three numbers");
    vertices.push_back(v);
  }
  if (vertices.size() % 3 != 0)
    throw FileError(path + ": malformed ASCII STL: " + std::to_string(vertices.size()) +
                    " vertices is not a whole number of triangles");
  std::vector<Triangle> triangles(vertices.size() / 3);
  for (size_t i = 0; i < triangles.size(); ++i)
    triangles[i] = {vertices[3 * i], vertices[3 * i + 1], vertices[3 * i + 2]};
  return triangles;
}

std::vector<Triangle> parse_binary_stl(const std::string& data) {
  std::uint32_t count = 0;
  std::memcpy(&count, data.data() + 80, 4);
  std::vector<Triangle> triangles(count);
  for (std::uint32_t i = 0; i < count; ++i) {
    const char* record = data.data() + 84 + 50 * static_cast<size_t>(i);
    for (int v = 0; v < 3; ++v) {
      float xyz[3];
      std::memcpy(xyz, record + 12 + 12 * v, 12);  // Skip the 12-byte normal.
      triangles[i][v] = Eigen::Vector3d(xyz[0], xyz[1], xyz[2]);
    }
  }
  return triangles;
}

std::vector<Triangle> box_triangles(const Eigen::Vector3d& size, const Eigen::Isometry3d& origin) {
  const Eigen::Vector3d h = 0.5 * size;
  Eigen::Vector3d corner[8];
  for (int i = 0; i < 8; ++i)
    corner[i] = origin * Eigen::Vector3d((i & 1) ? h.x() : -h.x(), (i & 2) ? h.y() : -h.y(), (i & 4) ? h.z() : -h.z());
  static const int faces[6][4] = {{0, 1, 3, 2}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 3, 7, 6}, {0, 2, 6, 4}, {1, 3, 7, 5}};
  std::vector<Triangle> out;
  for (const auto& f : faces) {
    out.push_back({corner[f[0]], corner[f[1]], corner[f[2]]});
    out.push_back({corner[f[0]], corner[f[2]], corner[f[3]]});
  }
  return out;
}

// A prism whose 16-gon circumscribes the cylinder's circles, so it contains the cylinder.
std::vector<Triangle> cylinder_triangles(double radius, double length, const Eigen::Isometry3d& origin) {
  const int sides = 16;
  const double pi = 3.14159265358979323846;
  const double r = radius / std::cos(pi / sides);
  std::vector<Triangle> out;
  for (int i = 0; i < sides; ++i) {
    const double a0 = 2 * pi * i / sides, a1 = 2 * pi * (i + 1) / sides;
    const Eigen::Vector3d b0 = origin * Eigen::Vector3d(r * std::cos(a0), r * std::sin(a0), -0.5 * length);
    const Eigen::Vector3d b1 = origin * Eigen::Vector3d(r * std::cos(a1), r * std::sin(a1), -0.5 * length);
    const Eigen::Vector3d t0 = origin * Eigen::Vector3d(r * std::cos(a0), r * std::sin(a0), 0.5 * length);
    const Eigen::Vector3d t1 = origin * Eigen::Vector3d(r * std::cos(a1), r * std::sin(a1), 0.5 * length);
    const Eigen::Vector3d cb = origin * Eigen::Vector3d(0, 0, -0.5 * length);
    const Eigen::Vector3d ct = origin * Eigen::Vector3d(0, 0, 0.5 * length);
    out.push_back({b0, b1, t1});
    out.push_back({b0, t1, t0});
    out.push_back({cb, b1, b0});
    out.push_back({ct, t0, t1});
  }
  return out;
}

// Sutherland-Hodgman clip of a convex polygon to {x : axis.x >= bound} (keep_above) or <= bound.
void clip(const std::vector<Eigen::Vector3d>& in, const Eigen::Vector3d& axis, double bound, bool keep_above,
          std::vector<Eigen::Vector3d>& out) {
  out.clear();
  const size_t n = in.size();
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d& a = in[i];
    const Eigen::Vector3d& b = in[(i + 1) % n];
    const double da = keep_above ? axis.dot(a) - bound : bound - axis.dot(a);
    const double db = keep_above ? axis.dot(b) - bound : bound - axis.dot(b);
    if (da >= 0) out.push_back(a);
    if ((da >= 0) != (db >= 0)) out.push_back(a + (b - a) * (da / (da - db)));
  }
}

Sphere bound_points(const std::vector<Eigen::Vector3d>& points) {
  Eigen::Vector3d lo = points[0], hi = points[0];
  for (const auto& p : points) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  Eigen::Vector3d centre = 0.5 * (lo + hi);
  // Badoiu-Clarkson steps towards the farthest point shrink the ball; the radius is always recomputed
  // as the true maximum distance, so the result contains every point whatever the iteration count.
  for (int iteration = 1; iteration <= 200; ++iteration) {
    size_t far = 0;
    double far_d = -1;
    for (size_t i = 0; i < points.size(); ++i) {
      const double d = (points[i] - centre).squaredNorm();
      if (d > far_d) far_d = d, far = i;
    }
    centre += (points[far] - centre) / (iteration + 1.0);
  }
  Eigen::Vector3d best_centre = centre;
  double best_radius = 0;
  for (const auto& p : points) best_radius = std::max(best_radius, (p - best_centre).norm());
  double aabb_radius = 0;
  const Eigen::Vector3d aabb_centre = 0.5 * (lo + hi);
  for (const auto& p : points) aabb_radius = std::max(aabb_radius, (p - aabb_centre).norm());
  if (aabb_radius < best_radius) best_centre = aabb_centre, best_radius = aabb_radius;
  // Pad against rounding in the clipping: a few nanometres, far below any query margin.
  return {best_centre, best_radius * (1 + 1e-12) + 1e-9};
}

// Slabs have no corners: every vertex of (solid n slab) is a vertex of a clipped boundary triangle.
std::vector<Sphere> slab_cover(const std::vector<Triangle>& triangles, const Eigen::Vector3d& axis, double t_min,
                               double t_max, int slabs) {
  std::vector<Sphere> out;
  std::vector<Eigen::Vector3d> polygon, half, clipped, collected;
  for (int s = 0; s < slabs; ++s) {
    const double a = (s == 0) ? -std::numeric_limits<double>::infinity() : t_min + (t_max - t_min) * s / slabs;
    const double b =
        (s == slabs - 1) ? std::numeric_limits<double>::infinity() : t_min + (t_max - t_min) * (s + 1) / slabs;
    collected.clear();
    for (const Triangle& tri : triangles) {
      polygon.assign(tri.begin(), tri.end());
      clip(polygon, axis, a, true, half);
      if (half.empty()) continue;
      clip(half, axis, b, false, clipped);
      collected.insert(collected.end(), clipped.begin(), clipped.end());
    }
    if (!collected.empty()) out.push_back(bound_points(collected));
  }
  return out;
}

}  // namespace

std::vector<Triangle> read_stl(const std::string& path) {
  std::ifstream file(path, std::ios::binary);
  if (!file) throw FileError(path + ": cannot open mesh file");
  std::string data((std::istreambuf_iterator<char>(file)), std::istreambuf_iterator<char>());
  std::vector<Triangle> triangles;
  bool binary = false;
  if (data.size() >= 84) {
    std::uint32_t count = 0;
    std::memcpy(&count, data.data() + 80, 4);
    binary = data.size() == 84 + 50 * static_cast<size_t>(count);
  }
  if (binary) {
    triangles = parse_binary_stl(data);
  } else {
    const size_t start = data.find_first_not_of(" \t\r\n");
    if (start == std::string::npos || data.compare(start, 5, "solid") != 0)
      throw FileError(path + ": not an STL file (neither a binary STL of consistent size nor ASCII 'solid ...'); " +
                      std::to_string(data.size()) + " bytes");
    triangles = parse_ascii_stl(data, path);
  }
  if (triangles.empty()) throw FileError(path + ": STL file has no triangles");
  for (size_t i = 0; i < triangles.size(); ++i)
    for (const auto& v : triangles[i])
      if (!v.allFinite()) throw FileError(path + ": triangle " + std::to_string(i) + " has a NaN/inf vertex");
  return triangles;
}

namespace {

// Grid cover: cut the geometry into cells of a box grid in its principal frame (counts per axis) and
// bound each cell's clipped polygons. Outer cells extend to infinity so nothing falls outside.
std::vector<Sphere> grid_cover(const std::vector<Triangle>& triangles, const std::vector<ConvexSolid>& solids,
                               const Eigen::Matrix3d& axes, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi,
                               const int counts[3]) {
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<Sphere> out;
  std::vector<Eigen::Vector3d> a, b, collected;
  for (int i = 0; i < counts[0]; ++i)
    for (int j = 0; j < counts[1]; ++j)
      for (int k = 0; k < counts[2]; ++k) {
        const int index[3] = {i, j, k};
        double from[3], to[3];
        for (int d = 0; d < 3; ++d) {
          from[d] = index[d] == 0 ? -inf : lo[d] + (hi[d] - lo[d]) * index[d] / counts[d];
          to[d] = index[d] == counts[d] - 1 ? inf : lo[d] + (hi[d] - lo[d]) * (index[d] + 1) / counts[d];
        }
        collected.clear();
        for (const Triangle& tri : triangles) {
          a.assign(tri.begin(), tri.end());
          for (int d = 0; d < 3 && !a.empty(); ++d) {
            const Eigen::Vector3d axis = axes.col(d);
            if (std::isfinite(from[d])) {
              clip(a, axis, from[d], true, b);
              a.swap(b);
            }
            if (!a.empty() && std::isfinite(to[d])) {
              clip(a, axis, to[d], false, b);
              a.swap(b);
            }
          }
          collected.insert(collected.end(), a.begin(), a.end());
        }
        // Finite cell corners inside a solid are vertices of (solid n cell) that no clipped triangle
        // has; corners within 1e-9 m of a solid count as inside (more points only grow the sphere).
        for (int corner = 0; corner < 8; ++corner) {
          Eigen::Vector3d t;
          for (int d = 0; d < 3; ++d) t[d] = (corner >> d) & 1 ? to[d] : from[d];
          if (!t.allFinite()) continue;
          const Eigen::Vector3d p = axes * t;
          for (const ConvexSolid& solid : solids) {
            bool inside = true;
            for (const Eigen::Vector4d& plane : solid)
              if (plane.head<3>().dot(p) - plane[3] > 1e-9) {
                inside = false;
                break;
              }
            if (inside) {
              collected.push_back(p);
              break;
            }
          }
        }
        if (!collected.empty()) out.push_back(bound_points(collected));
      }
  return out;
}

// Monte Carlo volume of a union of spheres (deterministic samples): what a cover adds around the link
// is what makes the early-out fail, so the cover with the smallest union wins.
double union_volume(const std::vector<Sphere>& spheres) {
  Eigen::Vector3d lo = spheres[0].center, hi = lo;
  for (const auto& s : spheres) {
    lo = lo.cwiseMin(s.center - Eigen::Vector3d::Constant(s.radius));
    hi = hi.cwiseMax(s.center + Eigen::Vector3d::Constant(s.radius));
  }
  std::uint64_t state = 0x9E3779B97F4A7C15ull;
  auto next = [&state] {
    state ^= state << 13, state ^= state >> 7, state ^= state << 17;
    return common::unit_uniform(state);
  };
  const int samples = 8000;
  int inside = 0;
  for (int n = 0; n < samples; ++n) {
    const Eigen::Vector3d p = lo + (hi - lo).cwiseProduct(Eigen::Vector3d(next(), next(), next()));
    for (const auto& s : spheres)
      if ((p - s.center).squaredNorm() <= s.radius * s.radius) {
        ++inside;
        break;
      }
  }
  return (hi - lo).prod() * inside / samples;
}

}  // namespace

ConvexSolid solid_of_triangles(const std::vector<Triangle>& triangles) {
  // The vertex mean lies inside a convex solid: each plane is oriented to keep it inside, whatever
  // the triangles' winding. Degenerate (zero-area) triangles give no plane.
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const Triangle& tri : triangles) mean += tri[0] + tri[1] + tri[2];
  mean /= 3.0 * static_cast<double>(triangles.size());
  ConvexSolid solid;
  for (const Triangle& tri : triangles) {
    Eigen::Vector3d n = (tri[1] - tri[0]).cross(tri[2] - tri[0]);
    if (!(n.norm() > 1e-15)) continue;
    n.normalize();
    if (n.dot(mean - tri[0]) > 0) n = -n;
    solid.emplace_back(n.x(), n.y(), n.z(), n.dot(tri[0]));
  }
  return solid;
}

std::vector<Sphere> cover_with_spheres(const std::vector<Triangle>& triangles, int max_spheres,
                                       const std::vector<ConvexSolid>& solids) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& tri : triangles)
    for (const auto& v : tri) mean += v;
  mean /= 3.0 * triangles.size();
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
  for (const auto& tri : triangles)
    for (const auto& v : tri) covariance += (v - mean) * (v - mean).transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen(covariance);
  Eigen::Matrix3d axes;  // Principal axes, largest variance first.
  for (int d = 0; d < 3; ++d) axes.col(d) = eigen.eigenvectors().col(2 - d).normalized();
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  for (const auto& tri : triangles)
    for (const auto& v : tri) {
      const Eigen::Vector3d t = axes.transpose() * v;
      lo = lo.cwiseMin(t);
      hi = hi.cwiseMax(t);
    }
  const Eigen::Vector3d extent = (hi - lo).cwiseMax(1e-9);
  // Candidates: slabs along the main axis (1..max) and grids of near-cubic cells of several sizes.
  std::vector<std::vector<Sphere>> candidates;
  for (int slabs = 1; slabs <= max_spheres; ++slabs)
    candidates.push_back(slab_cover(triangles, axes.col(0), lo[0], hi[0], slabs));
  for (double cell : {extent[2], 0.75 * extent[2], 0.5 * extent[2], extent[1], 0.5 * extent[1]}) {
    int counts[3];
    for (int d = 0; d < 3; ++d) counts[d] = std::max(1, static_cast<int>(std::round(extent[d] / cell)));
    if (counts[0] * counts[1] * counts[2] > 4 * max_spheres) continue;
    std::vector<Sphere> cover = grid_cover(triangles, solids, axes, lo, hi, counts);
    if (static_cast<int>(cover.size()) <= max_spheres) candidates.push_back(std::move(cover));
  }
  std::vector<Sphere> best;
  double best_score = std::numeric_limits<double>::infinity();
  for (auto& cover : candidates) {
    // A small price per sphere: each costs a field lookup per query.
    const double score = union_volume(cover) * (1.0 + 0.01 * cover.size());
    if (score < best_score) best_score = score, best = std::move(cover);
  }
  return best;
}

namespace {
// The solid's planes with (near-)duplicates of coplanar triangles dropped.
std::vector<Eigen::Vector4d> distinct_planes(const ConvexSolid& solid) {
  std::vector<Eigen::Vector4d> out;
  for (const Eigen::Vector4d& plane : solid) {
    bool seen = false;
    for (const Eigen::Vector4d& kept : out) seen |= (kept - plane).cwiseAbs().maxCoeff() < 1e-12;
    if (!seen) out.push_back(plane);
  }
  return out;
}

fcl::AABB<double> local_aabb_of(const fcl::CollisionGeometry<double>& geometry) {
  fcl::AABB<double> out;
  const fcl::Transform3<double> identity = fcl::Transform3<double>::Identity();
  switch (geometry.getNodeType()) {
    case fcl::GEOM_CONVEX:
      fcl::computeBV(static_cast<const fcl::Convex<double>&>(geometry), identity, out);
      break;
    case fcl::GEOM_BOX:
      fcl::computeBV(static_cast<const fcl::Box<double>&>(geometry), identity, out);
      break;
    case fcl::GEOM_SPHERE:
      fcl::computeBV(static_cast<const fcl::Sphere<double>&>(geometry), identity, out);
      break;
    case fcl::GEOM_CYLINDER:
      fcl::computeBV(static_cast<const fcl::Cylinder<double>&>(geometry), identity, out);
      break;
    default:
      out = geometry.aabb_local;
  }
  return out;
}
}  // namespace

void GeometrySettings::validate(const std::string& prefix) const {
  if (max_spheres_per_link < 1) common::bad_setting(prefix, "max_spheres_per_link", max_spheres_per_link, ">= 1");
}

std::shared_ptr<const RobotGeometry> shared_geometry(const std::shared_ptr<const robot::RobotModel>& model,
                                                     const GeometrySettings& settings) {
  if (!model) throw InvalidInput("shared_geometry: model is null");
  struct Entry {
    const robot::RobotModel* key;
    GeometrySettings settings;
    std::weak_ptr<const robot::RobotModel> model;  ///< Its use count: the geometry's reference + everyone else's.
    std::shared_ptr<const RobotGeometry> geometry;
  };
  static std::mutex mutex;
  static std::vector<Entry> cache;
  const std::lock_guard<std::mutex> lock(mutex);
  // An entry nobody can ask for again: its geometry is held only here and its model only by that geometry.
  // (Copies of a cached geometry are made only under this lock, so the counts cannot rise meanwhile.)
  cache.erase(std::remove_if(cache.begin(), cache.end(),
                             [](const Entry& e) { return e.geometry.use_count() == 1 && e.model.use_count() == 1; }),
              cache.end());
  for (const Entry& e : cache)
    if (e.key == model.get() && e.settings == settings) return e.geometry;
  std::shared_ptr<const RobotGeometry> geometry = RobotGeometry::build(model, settings);
  cache.push_back({model.get(), settings, model, geometry});
  return geometry;
}

RobotGeometry::RobotGeometry(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
RobotGeometry::~RobotGeometry() = default;
const robot::RobotModel& RobotGeometry::model() const { return *impl_->model; }
const GeometrySettings& RobotGeometry::settings() const { return impl_->settings; }

std::shared_ptr<const RobotGeometry> RobotGeometry::build(std::shared_ptr<const robot::RobotModel> model,
                                                          const GeometrySettings& settings) {
  if (!model) throw InvalidInput("RobotGeometry::build: model is null");
  settings.validate();
  auto impl = std::make_unique<Impl>();
  impl->model = model;
  impl->settings = settings;
  const auto& links = model->links();
  std::vector<int> geometry_of_link(links.size(), -1);
  for (size_t li = 0; li < links.size(); ++li) {
    const robot::Link& link = links[li];
    if (link.collisions.empty()) continue;
    LinkGeometry geometry;
    geometry.link_index = static_cast<int>(li);
    geometry.name = link.name;
    geometry.is_static = true;
    for (int at = static_cast<int>(li); at >= 0; at = links[at].parent)
      if (links[at].joint_type != robot::JointType::kFixed) geometry.is_static = false;
    std::vector<Triangle> cover_triangles;
    std::vector<ConvexSolid> cover_solids;  // Solid pieces, so that the cover holds their insides too.
    std::vector<Sphere> exact_spheres;
    for (const CollisionShape& shape : link.collisions) {
      LinkShape fcl_shape;
      fcl_shape.origin = shape.origin;
      switch (shape.type) {
        case CollisionShape::Type::kMesh: {
          std::vector<Triangle> triangles = read_stl(shape.mesh_path);
          // Link-frame vertices; `triangles` itself goes to the link frame below.
          std::vector<Eigen::Vector3d> vertices;
          vertices.reserve(3 * triangles.size());
          for (auto& tri : triangles)
            for (auto& v : tri) {
              v = v.cwiseProduct(shape.mesh_scale);
              vertices.push_back(v);
            }
          fcl_shape.kind = LinkShape::Kind::kMesh;
          if (settings.solid_links) {
            // The solid convex hull of the mesh's vertices. The cover is built from the hull's own
            // triangles, so it contains the hull (see cover_with_spheres), not only the STL surface.
            ConvexHull hull = convex_hull(vertices, shape.mesh_path);
            auto hull_vertices = std::make_shared<std::vector<Eigen::Vector3d>>(hull.vertices);
            auto encoded = std::make_shared<std::vector<int>>();
            for (const auto& f : hull.faces) encoded->insert(encoded->end(), {3, f[0], f[1], f[2]});
            const int face_count = static_cast<int>(hull.faces.size());
            // throw_if_invalid: FCL checks that the faces form a closed manifold (its edge walking needs it).
            try {
              fcl_shape.geometry = std::make_shared<fcl::Convex<double>>(hull_vertices, face_count, encoded, true);
            } catch (const std::exception& e) {
              throw FileError(shape.mesh_path + ": its convex hull is not a closed polytope for FCL: " + e.what());
            }
            triangles.clear();
            for (const auto& f : hull.faces)
              triangles.push_back({hull.vertices[f[0]], hull.vertices[f[1]], hull.vertices[f[2]]});
            fcl_shape.link_vertices = std::move(hull.vertices);
          } else {
            auto bvh = std::make_shared<fcl::BVHModel<fcl::OBBRSS<double>>>();
            std::vector<fcl::Triangle> indices;
            for (size_t t = 0; t < triangles.size(); ++t) indices.emplace_back(3 * t, 3 * t + 1, 3 * t + 2);
            bvh->beginModel(static_cast<int>(indices.size()), static_cast<int>(vertices.size()));
            bvh->addSubModel(vertices, indices);
            bvh->endModel();
            fcl_shape.geometry = bvh;
            std::sort(vertices.begin(), vertices.end(), [](const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
              return std::lexicographical_compare(a.data(), a.data() + 3, b.data(), b.data() + 3);
            });
            vertices.erase(std::unique(vertices.begin(), vertices.end()), vertices.end());
            fcl_shape.link_vertices = std::move(vertices);
          }
          for (auto& tri : triangles)
            for (auto& v : tri) v = shape.origin * v;
          for (auto& v : fcl_shape.link_vertices) v = shape.origin * v;
          if (settings.solid_links) {
            cover_solids.push_back(solid_of_triangles(triangles));
            fcl_shape.planes = distinct_planes(cover_solids.back());
          }
          cover_triangles.insert(cover_triangles.end(), triangles.begin(), triangles.end());
          break;
        }
        case CollisionShape::Type::kBox: {
          fcl_shape.geometry = std::make_shared<fcl::Box<double>>(shape.box_size);
          fcl_shape.kind = LinkShape::Kind::kBox;
          const auto triangles = box_triangles(shape.box_size, shape.origin);
          cover_solids.push_back(solid_of_triangles(triangles));
          fcl_shape.planes = distinct_planes(cover_solids.back());
          cover_triangles.insert(cover_triangles.end(), triangles.begin(), triangles.end());
          break;
        }
        case CollisionShape::Type::kSphere:
          fcl_shape.geometry = std::make_shared<fcl::Sphere<double>>(shape.radius);
          exact_spheres.push_back({shape.origin.translation(), shape.radius * (1 + 1e-12) + 1e-9});
          break;
        case CollisionShape::Type::kCylinder: {
          fcl_shape.geometry = std::make_shared<fcl::Cylinder<double>>(shape.radius, shape.length);
          const auto triangles = cylinder_triangles(shape.radius, shape.length, shape.origin);
          cover_solids.push_back(solid_of_triangles(triangles));
          cover_triangles.insert(cover_triangles.end(), triangles.begin(), triangles.end());
          break;
        }
      }
      fcl_shape.geometry->computeLocalAABB();
      fcl_shape.local_aabb = local_aabb_of(*fcl_shape.geometry);
      geometry.shapes.push_back(std::move(fcl_shape));
    }
    if (!cover_triangles.empty())
      geometry.spheres = cover_with_spheres(cover_triangles, settings.max_spheres_per_link, cover_solids);
    geometry.spheres.insert(geometry.spheres.end(), exact_spheres.begin(), exact_spheres.end());
    // One bounding sphere around the cover, for quick self-collision pair rejection.
    Eigen::Vector3d lo = geometry.spheres[0].center, hi = lo;
    for (const auto& s : geometry.spheres) {
      lo = lo.cwiseMin(s.center - Eigen::Vector3d::Constant(s.radius));
      hi = hi.cwiseMax(s.center + Eigen::Vector3d::Constant(s.radius));
    }
    geometry.bound.center = 0.5 * (lo + hi);
    for (const auto& s : geometry.spheres)
      geometry.bound.radius = std::max(geometry.bound.radius, (s.center - geometry.bound.center).norm() + s.radius);
    impl->total_spheres += static_cast<int>(geometry.spheres.size());
    geometry_of_link[li] = static_cast<int>(impl->links.size());
    impl->links.push_back(std::move(geometry));
  }
  for (size_t a = 0; a < impl->links.size(); ++a)
    for (size_t b = a + 1; b < impl->links.size(); ++b)
      if (!model->collision_allowed(impl->links[a].link_index, impl->links[b].link_index))
        impl->self_pairs.emplace_back(static_cast<int>(a), static_cast<int>(b));

  // The gripper: the nearest ancestor of the TCP that carries finger joints (the hand), with everything
  // below it. Without fingers, the TCP link's parent and its subtree.
  int root = model->tip_index();
  for (int at = root; at >= 0; at = links[at].parent) {
    bool has_finger = false;
    for (const auto& link : links)
      if (link.parent == at && link.joint_type == robot::JointType::kFinger) has_finger = true;
    if (has_finger) {
      root = at;
      break;
    }
    if (links[at].parent < 0) {
      root = links[model->tip_index()].parent >= 0 ? links[model->tip_index()].parent : model->tip_index();
      break;
    }
  }
  for (size_t li = 0; li < links.size(); ++li) {
    if (geometry_of_link[li] < 0) continue;
    for (int at = static_cast<int>(li); at >= 0; at = links[at].parent)
      if (at == root) {
        impl->gripper.push_back(geometry_of_link[li]);
        break;
      }
  }
  return std::shared_ptr<const RobotGeometry>(new RobotGeometry(std::move(impl)));
}

}  // namespace mofeas::collision
