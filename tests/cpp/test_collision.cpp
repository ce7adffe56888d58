// SPDX-License-Identifier: Apache-2.0
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <thread>

#include "collision/internal.hpp"  // White-box checks of the early-out's building blocks.
#include "mofeas/collision/checker.hpp"
#include "mofeas/collision/scene.hpp"
#include "mofeas/common/error.hpp"
#include "mofeas/robot/assets.hpp"
#include "mofeas/robot/kinematics.hpp"

namespace fs = std::filesystem;
using namespace mofeas;
using namespace mofeas::collision;
using robot::Kinematics;
using robot::RobotModel;

namespace {

std::shared_ptr<const RobotModel> panda() {
  static const auto model =
      std::make_shared<const RobotModel>(robot::load_panda(std::string(MOFEAS_TEST_ASSET_DIR) + "/panda_description"));
  return model;
}

std::shared_ptr<const RobotGeometry> geometry() {
  static const auto g = RobotGeometry::build(panda());
  return g;
}

// The old representation: link meshes as triangle surfaces (GeometrySettings::solid_links = false).
std::shared_ptr<const RobotGeometry> surface_geometry() {
  static const auto g = [] {
    GeometrySettings settings;
    settings.solid_links = false;
    return RobotGeometry::build(panda(), settings);
  }();
  return g;
}

// The solid convex mesh piece of a link (as built by RobotGeometry) and its half-spaces, link frame.
const fcl::Convex<double>& link_convex(const RobotGeometry& g, const std::string& name, Eigen::Isometry3d* origin) {
  for (const auto& link : g.impl().links)
    if (link.name == name)
      for (const auto& shape : link.shapes)
        if (shape.kind == LinkShape::Kind::kMesh) {
          if (origin) *origin = shape.origin;
          return dynamic_cast<const fcl::Convex<double>&>(*shape.geometry);
        }
  throw std::runtime_error("no mesh on " + name);
}

std::vector<Triangle> convex_triangles(const fcl::Convex<double>& convex, const Eigen::Isometry3d& origin) {
  std::vector<Triangle> out;
  const auto& v = convex.getVertices();
  const auto& f = convex.getFaces();
  for (size_t at = 0; at < f.size(); at += f[at] + 1)
    out.push_back({origin * v[f[at + 1]], origin * v[f[at + 2]], origin * v[f[at + 3]]});
  return out;
}

double signed_distance(const ConvexSolid& solid, const Eigen::Vector3d& p) {
  double d = -std::numeric_limits<double>::infinity();
  for (const auto& plane : solid) d = std::max(d, plane.head<3>().dot(p) - plane[3]);
  return d;  // < 0 inside; for points inside, minus the distance to the boundary
}

Eigen::VectorXd random_configuration(const RobotModel& model, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  Eigen::VectorXd q(model.dof());
  for (int j = 0; j < model.dof(); ++j)
    q[j] = model.lower_limits()[j] + unit(rng) * (model.upper_limits()[j] - model.lower_limits()[j]);
  return q;
}

// A table surface in front of the robot (z = 0, x in [0.25, 0.95]) with a few boxes standing on it.
PointMatrix tabletop_cloud(int count, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  struct Box {
    Eigen::Vector3d lo, hi;
  };
  std::vector<Box> boxes;
  for (int b = 0; b < 5; ++b) {
    const Eigen::Vector3d centre(0.35 + 0.5 * unit(rng), -0.4 + 0.8 * unit(rng), 0.0);
    const Eigen::Vector3d half(0.02 + 0.05 * unit(rng), 0.02 + 0.05 * unit(rng), 0.0);
    const double height = 0.05 + 0.2 * unit(rng);
    boxes.push_back({centre - half, centre + half + Eigen::Vector3d(0, 0, height)});
  }
  PointMatrix points(count, 3);
  for (int i = 0; i < count; ++i) {
    if (i < count / 2) {
      points.row(i) << 0.25 + 0.7 * unit(rng), -0.5 + unit(rng), 0.0;
      continue;
    }
    const Box& box = boxes[i % boxes.size()];
    Eigen::Vector3d p = box.lo + (box.hi - box.lo).cwiseProduct(Eigen::Vector3d(unit(rng), unit(rng), unit(rng)));
    const int face = static_cast<int>(unit(rng) * 5);  // 4 sides and the top.
    if (face == 4)
      p.z() = box.hi.z();
    else if (face < 2)
      p[0] = face == 0 ? box.lo.x() : box.hi.x();
    else
      p[1] = face == 2 ? box.lo.y() : box.hi.y();
    points.row(i) = p.transpose();
  }
  return points;
}

Eigen::Vector3d link_centroid_world(const std::string& link_name, const Eigen::VectorXd& q) {
  const RobotModel& model = *panda();
  const int index = model.link_index(link_name);
  const auto triangles = read_stl(model.links()[index].collisions.at(0).mesh_path);
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (const auto& tri : triangles)
    for (const auto& v : tri) sum += v;
  const Eigen::Vector3d local = sum / (3.0 * triangles.size());
  return Kinematics(model).link_poses(q)[index] * local;
}

PointMatrix filled_cube(const Eigen::Vector3d& centre, double half, double step) {
  std::vector<Eigen::Vector3d> points;
  for (double x = -half; x <= half + 1e-12; x += step)
    for (double y = -half; y <= half + 1e-12; y += step)
      for (double z = -half; z <= half + 1e-12; z += step) points.push_back(centre + Eigen::Vector3d(x, y, z));
  PointMatrix out(points.size(), 3);
  for (size_t i = 0; i < points.size(); ++i) out.row(i) = points[i].transpose();
  return out;
}

bool has_contact(const std::vector<Contact>& contacts, const std::string& link, const std::string& other) {
  for (const auto& c : contacts)
    if ((c.link == link && c.other == other) || (c.link == other && c.other == link)) return true;
  return false;
}

std::string write_temp(const std::string& name, const std::string& text) {
  fs::create_directories(MOFEAS_TEST_TMP_DIR);
  const std::string path = std::string(MOFEAS_TEST_TMP_DIR) + "/" + name;
  std::ofstream(path, std::ios::binary) << text;
  return path;
}

}  // namespace

TEST(Scene, BuildsOneLeafPerOccupiedVoxel) {
  PointMatrix points(4, 3);
  points << 0.001, 0.001, 0.001,  //
      0.009, 0.002, 0.003,        // same 1 cm voxel as the first
      0.015, 0.0, 0.0,            //
      -0.001, 0.0, 0.0;
  const auto scene = Scene::from_points(points);
  EXPECT_EQ(scene->occupied_leaf_count(), 3u);
  ASSERT_TRUE(scene->octree());
  EXPECT_EQ(scene->points().rows(), 4);
  EXPECT_DOUBLE_EQ(scene->settings().resolution_m, 0.01);
}

TEST(Scene, DistanceFieldNeverOverestimates) {
  const auto scene = Scene::from_points(tabletop_cloud(4000, 3));
  const DistanceField* field = scene->impl().distance_field();
  ASSERT_NE(field, nullptr);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const auto& leaves = scene->impl().leaves;
  // Gap bound: exact - bound <= 2|p - c| + s <= 3 s, with s = cell * sqrt(3) / 2.
  const double max_gap = 1.5 * std::sqrt(3.0) * field->cell_m() + 1e-9;
  int near = 0;
  double tight_sum = 0;
  for (int trial = 0; trial < 6000; ++trial) {
    // Half anywhere, half within a few voxels of an occupied one (where the early-out decides).
    const Eigen::Vector3d p =
        trial % 2 ? Eigen::Vector3d(-0.2 + 1.4 * unit(rng), -0.8 + 1.6 * unit(rng), -0.3 + 0.8 * unit(rng))
                  : Eigen::Vector3d(leaves[trial % leaves.size()].first +
                                    0.06 * Eigen::Vector3d(unit(rng) - 0.4, unit(rng) - 0.4, unit(rng) - 0.4));
    double exact = std::numeric_limits<double>::infinity();
    for (const auto& [corner, size] : leaves) {
      const Eigen::Vector3d hi = corner + Eigen::Vector3d::Constant(size);
      exact = std::min(exact, (corner - p).cwiseMax(p - hi).cwiseMax(0.0).norm());
    }
    const double bound = field->lower_bound(p);
    ASSERT_LE(bound, exact + 1e-12) << p.transpose();
    const double tight = field->tight_lower_bound(p);
    ASSERT_LE(tight, exact + 1e-12) << p.transpose();
    ASSERT_GE(tight, bound - 1e-12) << p.transpose();
    tight_sum += tight - bound;
    // Useful, not just safe: near the cloud (inside the field's margin) the gap is at most 3 s.
    if (exact < scene->settings().distance_field_margin_m) {
      ASSERT_GE(bound, exact - max_gap) << p.transpose();
      ++near;
    }
  }
  EXPECT_GT(near, 3000);
  EXPECT_GT(tight_sum / 6000, 0.0003);  // The 8-corner bound is tighter on average (under a millimetre).
}

TEST(Scene, CoarsensTheFieldWhenTheBudgetIsSmall) {
  SceneSettings settings;
  settings.distance_field_max_cells = 20000;
  const auto scene = Scene::from_points(tabletop_cloud(4000, 3), settings);
  const DistanceField* field = scene->impl().distance_field();
  EXPECT_GT(field->cell_m(), 0.01);
  EXPECT_LE(field->cells(), 20000u);
  const auto& leaves = scene->impl().leaves;
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (int trial = 0; trial < 500; ++trial) {
    const Eigen::Vector3d p(-0.2 + 1.4 * unit(rng), -0.8 + 1.6 * unit(rng), -0.3 + 0.8 * unit(rng));
    double exact = std::numeric_limits<double>::infinity();
    for (const auto& [corner, size] : leaves)
      exact = std::min(exact, (corner - p).cwiseMax(p - corner - Eigen::Vector3d::Constant(size)).cwiseMax(0.0).norm());
    ASSERT_LE(field->lower_bound(p), exact + 1e-12);
    ASSERT_LE(field->tight_lower_bound(p), exact + 1e-12);
  }
}

TEST(RobotGeometry, SphereCoversContainEveryLinkSurfacePoint) {
  const auto& impl = geometry()->impl();
  ASSERT_EQ(impl.links.size(), 11u);  // link0..7, hand, two fingers
  EXPECT_EQ(impl.self_pairs.size(), 20u);
  ASSERT_EQ(impl.gripper.size(), 3u);
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const RobotModel& model = *panda();
  for (const auto& link : impl.links) {
    std::vector<Triangle> triangles;
    for (const auto& shape : model.links()[link.link_index].collisions) {
      if (shape.type == robot::CollisionShape::Type::kMesh) {
        for (auto tri : read_stl(shape.mesh_path)) {
          for (auto& v : tri) v = shape.origin * v.cwiseProduct(shape.mesh_scale);
          triangles.push_back(tri);
        }
      } else if (shape.type == robot::CollisionShape::Type::kBox) {
        // Sample the solid box: the cover must hold the solid, since FCL treats boxes as solids.
        for (int s = 0; s < 2000; ++s) {
          const Eigen::Vector3d local =
              (Eigen::Vector3d(unit(rng), unit(rng), unit(rng)) - Eigen::Vector3d::Constant(0.5))
                  .cwiseProduct(shape.box_size);
          const Eigen::Vector3d p = shape.origin * local;
          bool inside = false;
          for (const auto& sphere : link.spheres) inside |= (p - sphere.center).norm() <= sphere.radius;
          ASSERT_TRUE(inside) << link.name;
        }
      }
    }
    for (const auto& tri : triangles) {
      for (int s = 0; s < 20; ++s) {
        double a = unit(rng), b = unit(rng);
        if (a + b > 1) a = 1 - a, b = 1 - b;
        const Eigen::Vector3d p = tri[0] + a * (tri[1] - tri[0]) + b * (tri[2] - tri[0]);
        bool inside = false;
        for (const auto& sphere : link.spheres) inside |= (p - sphere.center).norm() <= sphere.radius;
        ASSERT_TRUE(inside) << link.name;
      }
      for (const auto& v : tri) {
        bool inside = false;
        for (const auto& sphere : link.spheres) inside |= (v - sphere.center).norm() <= sphere.radius;
        ASSERT_TRUE(inside) << link.name;
      }
    }
    for (const auto& sphere : link.spheres)
      EXPECT_LE((sphere.center - link.bound.center).norm() + sphere.radius, link.bound.radius + 1e-12);
  }
}

TEST(RobotGeometry, ConvexHullOfACubeCloudIsTheCube) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < 500; ++i) points.emplace_back(unit(rng), unit(rng), unit(rng));
  for (int c = 0; c < 8; ++c) points.emplace_back(c & 1, (c >> 1) & 1, (c >> 2) & 1);
  for (int i = 0; i < 50; ++i) points.emplace_back(unit(rng), unit(rng), 1.0);  // coplanar with a face
  const ConvexHull hull = convex_hull(points, "cube");
  // Every corner is a vertex; other vertices may only be points on the cube's faces (coplanar ones
  // inserted before the corners stay, which leaves the solid unchanged).
  for (int c = 0; c < 8; ++c) {
    const Eigen::Vector3d corner(c & 1, (c >> 1) & 1, (c >> 2) & 1);
    EXPECT_TRUE(std::any_of(hull.vertices.begin(), hull.vertices.end(),
                            [&](const Eigen::Vector3d& v) { return (v - corner).norm() == 0; }));
  }
  for (const auto& v : hull.vertices) EXPECT_NEAR(std::min(v.minCoeff(), 1 - v.maxCoeff()), 0.0, 1e-15);
  EXPECT_EQ(hull.vertices.size() - hull.faces.size() / 2, 2u);  // Euler, closed triangulated surface
  double volume = 0;                                            // Divergence theorem with outward faces.
  for (const auto& f : hull.faces)
    volume += hull.vertices[f[0]].dot(hull.vertices[f[1]].cross(hull.vertices[f[2]])) / 6.0;
  EXPECT_NEAR(volume, 1.0, 1e-12);
  std::vector<Eigen::Vector3d> flat = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}, {0.5, 0.5, 0}};
  try {
    convex_hull(flat, "flat.stl");
    FAIL() << "coplanar points must be rejected";
  } catch (const FileError& e) {
    EXPECT_NE(std::string(e.what()).find("flat.stl"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("coplanar"), std::string::npos);
  }
}

TEST(RobotGeometry, SolidLinkMeshesAreTheHullsOfTheirStlVertices) {
  // Each mesh link is a closed convex polytope (FCL validated its topology) that contains every STL
  // vertex, uses only STL vertices, and has about the STL's volume (the meshes are nearly convex).
  const RobotModel& model = *panda();
  int meshes = 0;
  for (const auto& link : geometry()->impl().links) {
    const auto& shapes = model.links()[link.link_index].collisions;
    for (size_t s = 0; s < shapes.size(); ++s) {
      if (shapes[s].type != robot::CollisionShape::Type::kMesh) continue;
      ++meshes;
      Eigen::Isometry3d origin;
      const auto& convex = link_convex(*geometry(), link.name, &origin);
      const auto faces = convex_triangles(convex, Eigen::Isometry3d::Identity());
      const ConvexSolid solid = solid_of_triangles(faces);
      double hull_volume = 0, mesh_volume = 0;
      for (const auto& t : faces) hull_volume += t[0].dot(t[1].cross(t[2])) / 6.0;
      const auto stl = read_stl(shapes[s].mesh_path);
      for (auto t : stl) {
        for (auto& v : t) {
          v = v.cwiseProduct(shapes[s].mesh_scale);
          EXPECT_LE(signed_distance(solid, v), 1e-9) << link.name;
        }
        mesh_volume += t[0].dot(t[1].cross(t[2])) / 6.0;
      }
      for (const auto& v : convex.getVertices()) {
        bool found = false;
        for (const auto& t : stl)
          for (const auto& w : t) found |= (w.cwiseProduct(shapes[s].mesh_scale) - v).norm() < 1e-12;
        EXPECT_TRUE(found) << link.name;
      }
      EXPECT_GT(hull_volume, 0.0) << link.name << ": faces must point outwards";
      EXPECT_GE(hull_volume, std::abs(mesh_volume) * (1 - 1e-9)) << link.name;
      EXPECT_LE(hull_volume, std::abs(mesh_volume) * 1.05) << link.name;
    }
  }
  EXPECT_EQ(meshes, 9);  // link0..7 and the hand
}

TEST(RobotGeometry, SphereCoversContainTheSolidLinks) {
  // The early-out's proof needs the union of a link's spheres to hold its whole solid: sample the
  // interior of every convex piece (mesh hulls and boxes) uniformly, and points just inside the surface.
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  int samples = 0;
  for (const auto& link : geometry()->impl().links) {
    for (const auto& shape : link.shapes) {
      std::vector<Triangle> faces;
      if (shape.kind == LinkShape::Kind::kMesh)
        faces = convex_triangles(dynamic_cast<const fcl::Convex<double>&>(*shape.geometry), shape.origin);
      else if (shape.kind == LinkShape::Kind::kBox) {
        const Eigen::Vector3d h = 0.5 * static_cast<const fcl::Box<double>&>(*shape.geometry).side;
        for (int axis = 0; axis < 3; ++axis)
          for (double sign : {-1.0, 1.0}) {  // Two triangles per face.
            Eigen::Vector3d c[4];
            for (int k = 0; k < 4; ++k) {
              Eigen::Vector3d v;
              v[axis] = sign * h[axis];
              v[(axis + 1) % 3] = (k == 1 || k == 2) ? h[(axis + 1) % 3] : -h[(axis + 1) % 3];
              v[(axis + 2) % 3] = (k >= 2) ? h[(axis + 2) % 3] : -h[(axis + 2) % 3];
              c[k] = shape.origin * v;
            }
            faces.push_back({c[0], c[1], c[2]});
            faces.push_back({c[0], c[2], c[3]});
          }
      }
      ASSERT_FALSE(faces.empty()) << link.name;
      const ConvexSolid solid = solid_of_triangles(faces);
      Eigen::Vector3d lo = faces[0][0], hi = lo;
      for (const auto& t : faces)
        for (const auto& v : t) lo = lo.cwiseMin(v), hi = hi.cwiseMax(v);
      const auto covered = [&](const Eigen::Vector3d& p) {
        for (const auto& sphere : link.spheres)
          if ((p - sphere.center).norm() <= sphere.radius) return true;
        return false;
      };
      int inside = 0;
      for (int n = 0; n < 40000 && inside < 8000; ++n) {
        const Eigen::Vector3d p = lo + (hi - lo).cwiseProduct(Eigen::Vector3d(unit(rng), unit(rng), unit(rng)));
        if (signed_distance(solid, p) > 0) continue;
        ++inside;
        ASSERT_TRUE(covered(p)) << link.name << " interior point " << p.transpose();
      }
      EXPECT_GT(inside, 2000) << link.name;
      for (const auto& t : faces)  // Points on the boundary and just inside it.
        for (int k = 0; k < 20; ++k) {
          double a = unit(rng), b = unit(rng);
          if (a + b > 1) a = 1 - a, b = 1 - b;
          const Eigen::Vector3d p = t[0] + a * (t[1] - t[0]) + b * (t[2] - t[0]);
          ASSERT_TRUE(covered(p)) << link.name;
        }
      samples += inside;
    }
  }
  EXPECT_GT(samples, 80000);
}

namespace {

// A few voxels lying strictly inside `link`'s solid hull at q (clear of its surface by > 2 mm): the
// cloud of points at their centres, checked against the hull's planes.
PointMatrix cluster_inside(const std::string& link, const Eigen::VectorXd& q, double opening, double resolution) {
  Eigen::Isometry3d origin;
  const auto& convex = link_convex(*geometry(), link, &origin);
  const int index = panda()->link_index(link);
  const Eigen::Isometry3d pose = Kinematics(*panda()).link_poses(q, opening)[index] * origin;
  const ConvexSolid solid = solid_of_triangles(convex_triangles(convex, pose));
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& v : convex.getVertices()) mean += pose * v;
  mean /= static_cast<double>(convex.getVertices().size());
  std::vector<Eigen::Vector3d> points;
  const Eigen::Vector3d base = (mean / resolution).array().floor().matrix();
  for (int dx = -1; dx <= 1; ++dx)
    for (int dy = -1; dy <= 1; ++dy)
      for (int dz = -1; dz <= 1; ++dz) {
        const Eigen::Vector3d lo = (base + Eigen::Vector3d(dx, dy, dz)) * resolution;
        bool clear = true;  // Every corner of the voxel box well inside.
        for (int c = 0; c < 8; ++c) {
          const Eigen::Vector3d corner = lo + resolution * Eigen::Vector3d(c & 1, (c >> 1) & 1, (c >> 2) & 1);
          clear &= signed_distance(solid, corner) < -0.002;
        }
        if (clear) points.push_back(lo + Eigen::Vector3d::Constant(0.5 * resolution));
      }
  PointMatrix out(points.size(), 3);
  for (size_t i = 0; i < points.size(); ++i) out.row(i) = points[i].transpose();
  return out;
}

}  // namespace

TEST(CollisionChecker, AClusterEngulfedByALinkIsAContact) {
  // Voxels wholly inside the hand (or a link), touching none of its triangles: a contact for the solid
  // links with and without the early-out, arm and gripper-only queries alike; the triangle-surface
  // geometry (the old representation) misses them, which shows the cluster is really inside.
  const Eigen::VectorXd q = panda()->home();
  const double opening = 0.04;
  const Eigen::Isometry3d tcp = Kinematics(*panda()).tcp_pose(q);
  for (const std::string link : {"panda_hand", "panda_link5", "panda_link3"}) {
    const PointMatrix points = cluster_inside(link, q, opening, 0.01);
    ASSERT_GE(points.rows(), 1) << link;
    const auto scene = Scene::from_points(points);
    ASSERT_EQ(scene->impl().leaves.size(), static_cast<size_t>(points.rows()));
    for (bool early_out : {true, false}) {
      CheckerSettings settings;
      settings.early_out = early_out;
      CollisionChecker solid(geometry(), scene, settings);
      CollisionChecker surface(surface_geometry(), scene, settings);
      EXPECT_FALSE(solid.is_valid(q, opening)) << link;
      const auto contacts = solid.contacts(q, opening);
      EXPECT_TRUE(has_contact(contacts, link, "scene")) << link;
      for (const auto& c : contacts) EXPECT_EQ(c.other, "scene") << c.link << " " << c.other;
      EXPECT_TRUE(surface.is_valid(q, opening)) << link << ": the cluster touches the surface";
      const bool gripper_link = link == "panda_hand";
      EXPECT_EQ(solid.gripper_in_collision(tcp, opening), gripper_link) << link;
      EXPECT_FALSE(surface.gripper_in_collision(tcp, opening)) << link;
      if (gripper_link) {
        const auto g = solid.gripper_contacts(tcp, opening);
        ASSERT_EQ(g.size(), 1u);
        EXPECT_EQ(g[0].link, "panda_hand");
      }
    }
  }
}

TEST(CollisionChecker, SolidAndSurfaceLinksAgreeWhereNothingIsEngulfed) {
  // Away from engulfing, solid and surface meshes give the same verdicts except where the hull adds
  // volume (the meshes are convex to within 1 mm): every solid-only contact must lie within that.
  SceneSettings settings;
  settings.table_plane = Eigen::Vector4d(0, 0, 1, 0.005);
  const auto scene = Scene::from_points(tabletop_cloud(20000, 31), settings);
  CollisionChecker solid(geometry(), scene), surface(surface_geometry(), scene);
  std::mt19937_64 rng(12);
  int differ = 0, colliding = 0;
  const int n = 3000;
  for (int i = 0; i < n; ++i) {
    const Eigen::VectorXd q = random_configuration(*panda(), rng);
    const bool vs = solid.is_valid(q, 0.03), vf = surface.is_valid(q, 0.03);
    EXPECT_FALSE(vs && !vf) << "a surface contact must be a solid contact: " << q.transpose();
    differ += vs != vf;
    colliding += !vs;
  }
  std::printf("solid vs surface links: %d of %d verdicts differ (%d colliding with solid links)\n", differ, n,
              colliding);
  EXPECT_LT(differ, n / 50);
  EXPECT_GT(colliding, n / 10);
}

TEST(RobotGeometry, ReadsAsciiAndBinaryStlAlike) {
  const std::string ascii =
      "solid tetra\n"
      " facet normal 0 0 -1\n  outer loop\n   vertex 0 0 0\n   vertex 0.1 0 0\n   vertex 0 0.1 0\n  endloop\n "
      "endfacet\n"
      " facet normal 0 -1 0\n  outer loop\n   vertex 0 0 0\n   vertex 0 0 0.1\n   vertex 0.1 0 0\n  endloop\n "
      "endfacet\n"
      "endsolid tetra\n";
  const auto a = read_stl(write_temp("tetra_ascii.stl", ascii));
  std::string binary(80, ' ');
  binary.replace(0, 5, "solid");  // Binary files may start with "solid" too; the size decides.
  const std::uint32_t count = 2;
  binary.append(reinterpret_cast<const char*>(&count), 4);
  const float tris[2][12] = {{0, 0, -1, 0, 0, 0, 0.1f, 0, 0, 0, 0.1f, 0}, {0, -1, 0, 0, 0, 0, 0, 0, 0.1f, 0.1f, 0, 0}};
  for (const auto& t : tris) {
    binary.append(reinterpret_cast<const char*>(t), 48);
    binary.append(2, '\0');
  }
  const auto b = read_stl(write_temp("tetra_binary.stl", binary));
  ASSERT_EQ(a.size(), 2u);
  ASSERT_EQ(b.size(), 2u);
  for (int t = 0; t < 2; ++t)
    for (int v = 0; v < 3; ++v) EXPECT_LT((a[t][v] - b[t][v]).norm(), 1e-7);
}

TEST(RobotGeometry, UnreadableMeshNamesTheFile) {
  const std::string bad = write_temp("broken_link.stl", "this is not a mesh");
  const std::string urdf = write_temp("broken.urdf", R"(<?xml version="1.0"?>
<robot name="broken">
  <link name="base"><collision><geometry><mesh filename="broken_link.stl"/></geometry></collision></link>
  <link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="tip"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>)");
  robot::RobotLoadOptions options;
  options.tip_link = "tip";
  const auto model = std::make_shared<const RobotModel>(RobotModel::load(urdf, options));
  try {
    RobotGeometry::build(model);
    FAIL() << "expected FileError";
  } catch (const FileError& error) {
    EXPECT_NE(std::string(error.what()).find(bad), std::string::npos) << error.what();
  }
  const std::string truncated = write_temp("truncated.stl", std::string(84, '\0').replace(80, 1, "\x05") + "xx");
  EXPECT_THROW(read_stl(truncated), FileError);
  EXPECT_THROW(read_stl(std::string(MOFEAS_TEST_TMP_DIR) + "/does_not_exist.stl"), FileError);
}

TEST(CollisionChecker, HomeIsValidAgainstATableAndAnEmptyCloud) {
  SceneSettings settings;
  settings.table_plane = Eigen::Vector4d(0, 0, 1, 0.05);  // Solid below z = -0.05.
  for (bool early_out : {true, false}) {
    CheckerSettings checker_settings;
    checker_settings.early_out = early_out;
    CollisionChecker checker(geometry(), Scene::from_points(PointMatrix(0, 3), settings), checker_settings);
    EXPECT_TRUE(checker.is_valid(panda()->home(), 0.0));
    EXPECT_TRUE(checker.is_valid(panda()->home(), 0.08));
    EXPECT_TRUE(checker.contacts(panda()->home()).empty());
    CollisionChecker cloud_checker(geometry(), Scene::from_points(tabletop_cloud(20000, 1)), checker_settings);
    EXPECT_TRUE(cloud_checker.is_valid(panda()->home(), 0.04));
  }
}

TEST(CollisionChecker, TableAboveTheBaseCollidesWithLinkZero) {
  SceneSettings settings;
  settings.table_plane = Eigen::Vector4d(0, 0, 1, -0.1);  // solid below z = 0.1, where link0 stands
  CollisionChecker checker(geometry(), Scene::from_points(PointMatrix(0, 3), settings));
  EXPECT_FALSE(checker.is_valid(panda()->home()));
  const auto contacts = checker.contacts(panda()->home());
  EXPECT_TRUE(has_contact(contacts, "panda_link0", "table"));
  for (const auto& c : contacts) EXPECT_EQ(c.other, "table");
  // A non-unit normal describes the same half-space.
  settings.table_plane = Eigen::Vector4d(0, 0, 3, -0.3);
  CollisionChecker scaled(geometry(), Scene::from_points(PointMatrix(0, 3), settings));
  EXPECT_FALSE(scaled.is_valid(panda()->home()));
  settings.table_plane = Eigen::Vector4d(0, 0, 3, 0.03);  // below z = -0.01: free
  CollisionChecker below(geometry(), Scene::from_points(PointMatrix(0, 3), settings));
  EXPECT_TRUE(below.is_valid(panda()->home()));
}

TEST(CollisionChecker, BoxOfPointsAroundALinkIsNamed) {
  const Eigen::VectorXd q = panda()->home();
  for (const std::string link : {"panda_link4", "panda_link6", "panda_hand"}) {
    const auto scene = Scene::from_points(filled_cube(link_centroid_world(link, q), 0.07, 0.01));
    for (bool early_out : {true, false}) {
      CheckerSettings settings;
      settings.early_out = early_out;
      CollisionChecker checker(geometry(), scene, settings);
      EXPECT_FALSE(checker.is_valid(q)) << link;
      EXPECT_TRUE(has_contact(checker.contacts(q), link, "scene")) << link;
    }
  }
}

TEST(CollisionChecker, SelfCollisionIsDetectedAndAllowedPairsAreNot) {
  SceneSettings settings;
  settings.table_plane = Eigen::Vector4d(0, 0, 1, 5.0);  // far below: nothing but self-collision can happen
  const auto scene = Scene::from_points(PointMatrix(0, 3), settings);
  CollisionChecker checker(geometry(), scene);
  CheckerSettings no_self;
  no_self.self_collision = false;
  CollisionChecker without(geometry(), scene, no_self);
  std::mt19937_64 rng(21);
  int self_hits = 0;
  for (int i = 0; i < 3000; ++i) {
    const Eigen::VectorXd q = random_configuration(*panda(), rng);
    EXPECT_TRUE(without.is_valid(q));
    const auto contacts = checker.contacts(q);
    EXPECT_EQ(checker.is_valid(q), contacts.empty());
    for (const auto& c : contacts)
      EXPECT_FALSE(panda()->collision_allowed(panda()->link_index(c.link), panda()->link_index(c.other)));
    self_hits += !contacts.empty();
  }
  EXPECT_GT(self_hits, 30);  // Random Panda configurations fold onto themselves now and then.
  EXPECT_LT(self_hits, 2000);
}

TEST(CollisionChecker, GripperAloneDependsOnTheOpening) {
  // One voxel right at the TCP, between the fingertips: closed fingers touch it, open ones straddle it.
  PointMatrix point(1, 3);
  point << 0.505, 0.005, 0.305;
  const auto scene = Scene::from_points(point);
  Eigen::Isometry3d tcp = Eigen::Isometry3d::Identity();
  tcp.linear() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();  // pointing down
  tcp.translation() = Eigen::Vector3d(0.505, 0.005, 0.305);
  for (bool early_out : {true, false}) {
    CheckerSettings settings;
    settings.early_out = early_out;
    CollisionChecker checker(geometry(), scene, settings);
    EXPECT_TRUE(checker.gripper_in_collision(tcp, 0.0));
    EXPECT_FALSE(checker.gripper_in_collision(tcp, 0.08));
    const auto contacts = checker.gripper_contacts(tcp, 0.0);
    EXPECT_TRUE(has_contact(contacts, "panda_leftfinger", "scene"));
    EXPECT_TRUE(has_contact(contacts, "panda_rightfinger", "scene"));
    Eigen::Isometry3d away = tcp;
    away.translation().z() += 0.3;
    EXPECT_FALSE(checker.gripper_in_collision(away, 0.0));
    // Meshes are surfaces (FCL BVH): put the voxel on the hand's outermost triangle, then the hand
    // (not the fingers) touches it whatever the opening.
    const RobotModel& model = *panda();
    const int hand = model.link_index("panda_hand");
    Eigen::Vector3d outer = Eigen::Vector3d::Zero();
    for (const auto& tri : read_stl(model.links()[hand].collisions[0].mesh_path)) {
      const Eigen::Vector3d centroid = (tri[0] + tri[1] + tri[2]) / 3.0;
      if (std::abs(centroid.y()) > std::abs(outer.y())) outer = centroid;
    }
    const auto poses = Kinematics(model).link_poses(model.home(), 0.08);
    const Eigen::Isometry3d hand_in_tcp = poses[model.tip_index()].inverse() * poses[hand];
    PointMatrix on_hand(1, 3);
    on_hand.row(0) = (tcp * hand_in_tcp * outer).transpose();
    CollisionChecker hand_checker(geometry(), Scene::from_points(on_hand), settings);
    const auto hand_contacts = hand_checker.gripper_contacts(tcp, 0.08);
    EXPECT_TRUE(has_contact(hand_contacts, "panda_hand", "scene"));
    EXPECT_FALSE(has_contact(hand_contacts, "panda_leftfinger", "scene"));
  }
}

TEST(CollisionChecker, GripperQueryMatchesTheArmsGripperLinks) {
  const auto scene = Scene::from_points(tabletop_cloud(20000, 4));
  CollisionChecker checker(geometry(), scene);
  const Kinematics kinematics(*panda());
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  int touching = 0;
  for (int i = 0; i < 1500; ++i) {
    const Eigen::VectorXd q = random_configuration(*panda(), rng);
    const double opening = 0.08 * unit(rng);
    bool arm_gripper_hits = false;
    for (const auto& c : checker.contacts(q, opening))
      if (c.other == "scene" &&
          (c.link == "panda_hand" || c.link == "panda_leftfinger" || c.link == "panda_rightfinger"))
        arm_gripper_hits = true;
    EXPECT_EQ(checker.gripper_in_collision(kinematics.tcp_pose(q), opening), arm_gripper_hits) << q.transpose();
    touching += arm_gripper_hits;
  }
  EXPECT_GT(touching, 20);
}

TEST(Scene, WithoutBallRemovesOnlyThePointsInTheBall) {
  const PointMatrix cloud = tabletop_cloud(5000, 9);
  const auto scene = Scene::from_points(cloud);
  const Eigen::Vector3d centre(0.6, 0.0, 0.0);
  const double radius = 0.1;
  const auto carved = scene->without_ball(centre, radius);
  EXPECT_EQ(scene->points().rows(), 5000);  // original unchanged
  Eigen::Index inside = 0;
  for (Eigen::Index i = 0; i < cloud.rows(); ++i) inside += (cloud.row(i).transpose() - centre).norm() <= radius;
  ASSERT_GT(inside, 0);
  EXPECT_EQ(carved->points().rows(), cloud.rows() - inside);
  for (Eigen::Index i = 0; i < carved->points().rows(); ++i)
    EXPECT_GT((carved->points().row(i).transpose() - centre).norm(), radius);
  EXPECT_LT(carved->occupied_leaf_count(), scene->occupied_leaf_count());
  // A gripper touching only points inside the ball is free in the carved scene (a flat table cloud).
  PointMatrix flat(61 * 61, 3);
  for (int i = 0; i < 61; ++i)
    for (int j = 0; j < 61; ++j) flat.row(61 * i + j) << 0.3 + 0.01 * i, -0.3 + 0.01 * j, 0.0;
  const auto flat_scene = Scene::from_points(flat);
  Eigen::Isometry3d tcp = Eigen::Isometry3d::Identity();
  tcp.linear() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();
  tcp.translation() = Eigen::Vector3d(0.6, 0.0, 0.005);
  CollisionChecker checker(geometry(), flat_scene);
  EXPECT_TRUE(checker.gripper_in_collision(tcp, 0.08));
  checker.set_scene(flat_scene->without_ball(centre, radius));
  EXPECT_FALSE(checker.gripper_in_collision(tcp, 0.08));
  checker.set_scene(flat_scene->without_ball(centre + Eigen::Vector3d(0.2, 0, 0), radius));
  EXPECT_TRUE(checker.gripper_in_collision(tcp, 0.08));
  // Everything removed: an empty (but valid) scene.
  const auto empty = scene->without_ball(Eigen::Vector3d(0.5, 0, 0), 10.0);
  EXPECT_EQ(empty->points().rows(), 0);
  EXPECT_FALSE(empty->octree());
  checker.set_scene(empty);
  EXPECT_TRUE(checker.is_valid(panda()->home()));
}

TEST(CollisionChecker, EarlyOutNeverChangesTheVerdict) {
  SceneSettings settings;
  settings.table_plane = Eigen::Vector4d(0, 0, 1, 0.005);  // just below the cloud's table surface
  const auto scene = Scene::from_points(tabletop_cloud(20000, 17), settings);
  CheckerSettings exact_settings;
  exact_settings.early_out = false;
  for (const auto& robot : {geometry(), surface_geometry()}) {  // Solid links (the default), surfaces.
    CollisionChecker fast(robot, scene);
    CollisionChecker exact(robot, scene, exact_settings);
    std::mt19937_64 rng(99);
    std::uniform_real_distribution<double> unit(0.0, 1.0);
    const Kinematics kinematics(*panda());
    int colliding = 0, gripper_colliding = 0;
    const int n = 6000;
    for (int i = 0; i < n; ++i) {
      const Eigen::VectorXd q = random_configuration(*panda(), rng);
      const double opening = 0.08 * unit(rng);
      const bool verdict = exact.is_valid(q, opening);
      ASSERT_EQ(fast.is_valid(q, opening), verdict) << "config " << i << ": " << q.transpose();
      colliding += !verdict;
      const Eigen::Isometry3d tcp = kinematics.tcp_pose(q);
      const bool gripper = exact.gripper_in_collision(tcp, opening);
      ASSERT_EQ(fast.gripper_in_collision(tcp, opening), gripper) << i;
      gripper_colliding += gripper;
    }
    // Both verdicts must be well represented, or the comparison proves little.
    EXPECT_GT(colliding, n / 10);
    EXPECT_LT(colliding, n * 9 / 10);
    EXPECT_GT(gripper_colliding, 50);
    EXPECT_LT(fast.exact_tests(), exact.exact_tests() / 4);
    std::printf("early-out == exact on %d configurations (%d colliding, %d gripper hits); FCL tests %llu vs %llu\n", n,
                colliding, gripper_colliding, static_cast<unsigned long long>(fast.exact_tests()),
                static_cast<unsigned long long>(exact.exact_tests()));
  }
}

TEST(CollisionChecker, EarlyOutMatchesOnACarvedSceneSharingItsParentsField) {
  const auto parent = Scene::from_points(tabletop_cloud(20000, 31));
  const Eigen::Vector3d grasp_point = parent->points().row(15000).transpose();  // a point on an object
  const auto carved = parent->without_ball(grasp_point, 0.03);
  ASSERT_EQ(carved->impl().distance_field(), parent->impl().distance_field());
  CheckerSettings exact_settings;
  exact_settings.early_out = false;
  CollisionChecker fast(geometry(), carved);
  CollisionChecker exact(geometry(), carved, exact_settings);
  std::mt19937_64 rng(77);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  int hits = 0, n = 3000;
  for (int i = 0; i < n; ++i) {
    // Gripper poses around the carved point: random orientation, TCP up to ~15 cm from it.
    Eigen::Isometry3d tcp = Eigen::Isometry3d::Identity();
    tcp.linear() = Eigen::Quaterniond(unit(rng), unit(rng) - 0.5, unit(rng) - 0.5, unit(rng) - 0.5)
                       .normalized()
                       .toRotationMatrix();
    tcp.translation() =
        grasp_point + Eigen::Vector3d(0.2 * (unit(rng) - 0.5), 0.2 * (unit(rng) - 0.5), 0.12 * unit(rng));
    const double opening = 0.08 * unit(rng);
    const bool verdict = exact.gripper_in_collision(tcp, opening);
    ASSERT_EQ(fast.gripper_in_collision(tcp, opening), verdict) << i;
    hits += verdict;
    const Eigen::VectorXd q = random_configuration(*panda(), rng);
    ASSERT_EQ(fast.is_valid(q, opening), exact.is_valid(q, opening)) << i;
  }
  EXPECT_GT(hits, n / 10);
  EXPECT_LT(hits, n * 9 / 10);
}

TEST(CollisionChecker, EarlyOutMatchesNearTheSurface) {
  // Configurations near contact are where a wrong early-out would show: perturb colliding/free
  // boundary configurations by small steps and compare verdicts.
  const auto scene = Scene::from_points(tabletop_cloud(20000, 23));
  CheckerSettings exact_settings;
  exact_settings.early_out = false;
  CollisionChecker fast(geometry(), scene);
  CollisionChecker exact(geometry(), scene, exact_settings);
  std::mt19937_64 rng(5);
  std::normal_distribution<double> step(0.0, 0.01);
  int boundary = 0, compared = 0;
  for (int i = 0; i < 3000 && boundary < 300; ++i) {
    Eigen::VectorXd a = random_configuration(*panda(), rng), b = random_configuration(*panda(), rng);
    const bool va = exact.is_valid(a), vb = exact.is_valid(b);
    if (va == vb) continue;
    for (int bisect = 0; bisect < 20; ++bisect) {  // Walk to the verdict boundary.
      const Eigen::VectorXd mid = 0.5 * (a + b);
      (exact.is_valid(mid) == va ? a : b) = mid;
    }
    ++boundary;
    for (int k = 0; k < 10; ++k) {
      Eigen::VectorXd q = a;
      for (int j = 0; j < q.size(); ++j) q[j] += step(rng) * 1e-2;
      if (!panda()->within_limits(q)) continue;
      ASSERT_EQ(fast.is_valid(q), exact.is_valid(q)) << q.transpose();
      ++compared;
    }
  }
  EXPECT_GT(boundary, 100);
  EXPECT_GT(compared, 1000);
}

TEST(CollisionChecker, CheckersOnThreadsSharingSceneAndGeometryAgree) {
  const auto scene = Scene::from_points(tabletop_cloud(20000, 41));
  std::mt19937_64 rng(4);
  std::vector<Eigen::VectorXd> qs;
  for (int i = 0; i < 4000; ++i) qs.push_back(random_configuration(*panda(), rng));
  std::vector<char> serial(qs.size());
  {
    CollisionChecker checker(geometry(), scene);
    for (size_t i = 0; i < qs.size(); ++i) serial[i] = checker.is_valid(qs[i], 0.03);
  }
  std::vector<char> parallel(qs.size());
  std::vector<std::thread> threads;
  const size_t workers = 4;
  for (size_t t = 0; t < workers; ++t)
    threads.emplace_back([&, t] {
      CollisionChecker checker(geometry(), scene);
      for (size_t i = t; i < qs.size(); i += workers) parallel[i] = checker.is_valid(qs[i], 0.03);
    });
  for (auto& thread : threads) thread.join();
  EXPECT_EQ(serial, parallel);
}

TEST(CollisionChecker, BadInputIsRejectedWithNamedErrors) {
  const auto scene = Scene::from_points(tabletop_cloud(1000, 2));
  CollisionChecker checker(geometry(), scene);
  Eigen::VectorXd q = panda()->home();
  q[2] = std::nan("");
  EXPECT_THROW(checker.is_valid(q), InvalidInput);
  q = panda()->home();
  q[0] = std::numeric_limits<double>::infinity();
  EXPECT_THROW(checker.contacts(q), InvalidInput);
  EXPECT_THROW(checker.is_valid(Eigen::VectorXd::Zero(6)), InvalidInput);
  q = panda()->home();
  q[3] = 0.5;  // joint 4 must stay below -0.0698
  try {
    checker.is_valid(q);
    FAIL();
  } catch (const InvalidInput& error) {
    EXPECT_NE(std::string(error.what()).find("panda_joint4"), std::string::npos) << error.what();
  }
  EXPECT_THROW(checker.is_valid(panda()->home(), 0.2), InvalidInput);
  EXPECT_THROW(checker.is_valid(panda()->home(), -0.01), InvalidInput);
  EXPECT_THROW(checker.is_valid(panda()->home(), std::nan("")), InvalidInput);
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.translation().x() = std::nan("");
  EXPECT_THROW(checker.gripper_in_collision(pose, 0.0), InvalidInput);
  pose = Eigen::Isometry3d::Identity();
  pose.linear()(0, 0) = 2.0;
  EXPECT_THROW(checker.gripper_in_collision(pose, 0.0), InvalidInput);

  PointMatrix points = tabletop_cloud(10, 1);
  points(3, 1) = std::nan("");
  try {
    Scene::from_points(points);
    FAIL();
  } catch (const InvalidInput& error) {
    EXPECT_NE(std::string(error.what()).find("row 3"), std::string::npos) << error.what();
  }
  points(3, 1) = -std::numeric_limits<double>::infinity();
  EXPECT_THROW(Scene::from_points(points), InvalidInput);
  EXPECT_THROW(Scene::from_points(PointMatrix(0, 3)), InvalidInput);
  SceneSettings bad_resolution;
  bad_resolution.resolution_m = 0.0;
  EXPECT_THROW(Scene::from_points(tabletop_cloud(10, 1), bad_resolution), InvalidInput);
  bad_resolution.resolution_m = std::nan("");
  EXPECT_THROW(Scene::from_points(tabletop_cloud(10, 1), bad_resolution), InvalidInput);
  SceneSettings bad_field;
  bad_field.distance_field_max_cells = 0;
  EXPECT_THROW(Scene::from_points(tabletop_cloud(10, 1), bad_field), InvalidInput);
  bad_field.distance_field_max_cells = 64;
  bad_field.distance_field_margin_m = -1.0;
  EXPECT_THROW(Scene::from_points(tabletop_cloud(10, 1), bad_field), InvalidInput);
  // Settings that would make the early-out's proofs unsound are refused by name.
  for (const double margin : {-1e-6, std::nan(""), std::numeric_limits<double>::infinity() * -1.0}) {
    CheckerSettings unsound;
    unsound.early_out_margin_m = margin;
    try {
      CollisionChecker(geometry(), scene, unsound);
      ADD_FAILURE() << "early_out_margin_m = " << margin << " was accepted";
    } catch (const InvalidInput& e) {
      EXPECT_NE(std::string(e.what()).find("early_out_margin_m"), std::string::npos) << e.what();
    }
  }
  SceneSettings bad_table;
  bad_table.table_plane = Eigen::Vector4d(0, 0, 0, 1);
  EXPECT_THROW(Scene::from_points(tabletop_cloud(10, 1), bad_table), InvalidInput);
  bad_table.table_plane = Eigen::Vector4d(0, 0, std::nan(""), 1);
  EXPECT_THROW(Scene::from_points(tabletop_cloud(10, 1), bad_table), InvalidInput);
  PointMatrix far(1, 3);
  far << 1e6, 0, 0;
  EXPECT_THROW(Scene::from_points(far), InvalidInput);
  EXPECT_THROW(scene->without_ball(Eigen::Vector3d(std::nan(""), 0, 0), 0.1), InvalidInput);
  EXPECT_THROW(scene->without_ball(Eigen::Vector3d::Zero(), -1.0), InvalidInput);
  EXPECT_THROW(CollisionChecker(geometry(), nullptr), InvalidInput);
}

TEST(CollisionChecker, BatchesAreTheSingleQueriesAndNameTheBadItem) {
  SceneSettings settings;
  settings.table_plane = Eigen::Vector4d(0, 0, 1, 0.005);
  const auto scene = Scene::from_points(tabletop_cloud(5000, 23), settings);
  CollisionChecker batch_checker(geometry(), scene), single(geometry(), scene);
  const Kinematics kinematics(*panda());
  std::mt19937_64 rng(5);
  robot::ConfigurationMatrix q(400, panda()->dof());
  for (Eigen::Index i = 0; i < q.rows(); ++i) q.row(i) = random_configuration(*panda(), rng).transpose();
  const robot::BoolVector valid = batch_checker.is_valid_batch(q, 0.03);
  std::vector<Eigen::Isometry3d> tcp;
  for (Eigen::Index i = 0; i < q.rows(); ++i) tcp.push_back(kinematics.tcp_pose(q.row(i).transpose()));
  const robot::BoolVector gripper = batch_checker.gripper_in_collision_batch(tcp, 0.03);
  ASSERT_EQ(valid.size(), 400);
  ASSERT_EQ(gripper.size(), 400);
  int colliding = 0;
  for (Eigen::Index i = 0; i < q.rows(); ++i) {
    ASSERT_EQ(valid[i], single.is_valid(q.row(i).transpose(), 0.03)) << i;
    ASSERT_EQ(gripper[i], single.gripper_in_collision(tcp[i], 0.03)) << i;
    colliding += !valid[i];
  }
  EXPECT_GT(colliding, 40);
  EXPECT_LT(colliding, 360);
  EXPECT_EQ(batch_checker.exact_tests(), single.exact_tests());  // the same queries, nothing more
  q(17, 2) = std::numeric_limits<double>::quiet_NaN();
  try {
    batch_checker.is_valid_batch(q, 0.03);
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("q[17]: configuration q[2]"), std::string::npos) << e.what();
  }
  EXPECT_THROW(batch_checker.is_valid_batch(q.topRows(1), -1.0), InvalidInput);  // the opening, first
  tcp[3].linear() *= 2.0;
  try {
    batch_checker.gripper_in_collision_batch(tcp, 0.03);
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_EQ(std::string(e.what()).rfind("tcp_poses[3]: ", 0), 0u) << e.what();
  }
}

TEST(RobotGeometry, SharedGeometryIsOnePerModelAndSettings) {
  const auto a = shared_geometry(panda());
  EXPECT_EQ(a, shared_geometry(panda()));
  GeometrySettings surface;
  surface.solid_links = false;
  const auto b = shared_geometry(panda(), surface);
  EXPECT_NE(a, b);
  EXPECT_FALSE(b->settings().solid_links);
  EXPECT_EQ(b, shared_geometry(panda(), surface));
  // Another model object (the same files) gets its own, which lives while its model is held elsewhere.
  auto other = std::make_shared<const RobotModel>(*panda());
  std::weak_ptr<const RobotGeometry> watch = shared_geometry(other);
  EXPECT_NE(watch.lock(), a);
  shared_geometry(panda());  // a lookup drops only entries nobody can ask for again
  EXPECT_FALSE(watch.expired());
  EXPECT_EQ(watch.lock(), shared_geometry(other));
  other.reset();  // now only the cache and its geometry hold that model: the next lookup drops both
  shared_geometry(panda());
  EXPECT_TRUE(watch.expired());
  GeometrySettings bad;
  bad.max_spheres_per_link = 0;
  try {
    shared_geometry(panda(), bad);
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("GeometrySettings.max_spheres_per_link = 0"), std::string::npos) << e.what();
  }
  EXPECT_THROW(shared_geometry(nullptr), InvalidInput);
}
