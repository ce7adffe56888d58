// SPDX-License-Identifier: Apache-2.0
#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <random>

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
    if (face == 4) p.z() = box.hi.z();
    else if (face < 2) p[0] = face == 0 ? box.lo.x() : box.hi.x();
    else p[1] = face == 2 ? box.lo.y() : box.hi.y();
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
  for (int trial = 0; trial < 3000; ++trial) {
    const Eigen::Vector3d p(-0.2 + 1.4 * unit(rng), -0.8 + 1.6 * unit(rng), -0.3 + 0.8 * unit(rng));
    double exact = std::numeric_limits<double>::infinity();
    for (const auto& [corner, size] : leaves) {
      const Eigen::Vector3d hi = corner + Eigen::Vector3d::Constant(size);
      exact = std::min(exact, (corner - p).cwiseMax(p - hi).cwiseMax(0.0).norm());
    }
    const double bound = field->lower_bound(p);
    ASSERT_LE(bound, exact + 1e-12) << p.transpose();
    // Useful, not just safe: near the cloud (inside the field's margin) the gap is at most 3 s.
    if (exact < scene->settings().distance_field_margin_m) {
      ASSERT_GE(bound, exact - max_gap) << p.transpose();
      ++near;
    }
  }
  EXPECT_GT(near, 400);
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
          const Eigen::Vector3d local = (Eigen::Vector3d(unit(rng), unit(rng), unit(rng)) - Eigen::Vector3d::Constant(0.5))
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

TEST(RobotGeometry, ReadsAsciiAndBinaryStlAlike) {
  const std::string ascii =
      "solid tetra\n"
      " facet normal 0 0 -1\n  outer loop\n   vertex 0 0 0\n   vertex 0.1 0 0\n   vertex 0 0.1 0\n  endloop\n endfacet\n"
      " facet normal 0 -1 0\n  outer loop\n   vertex 0 0 0\n   vertex 0 0 0.1\n   vertex 0.1 0 0\n  endloop\n endfacet\n"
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
      if (c.other == "scene" && (c.link == "panda_hand" || c.link == "panda_leftfinger" || c.link == "panda_rightfinger"))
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
  CollisionChecker fast(geometry(), scene);
  CollisionChecker exact(geometry(), scene, exact_settings);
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

TEST(CollisionChecker, ThroughputIsReported) {
  // Not a timed assertion: prints checks/s so regressions are visible in the test log.
  const auto scene = Scene::from_points(tabletop_cloud(20000, 1));
  CollisionChecker checker(geometry(), scene);
  std::mt19937_64 rng(3);
  std::vector<Eigen::VectorXd> qs;
  for (int i = 0; i < 20000; ++i) qs.push_back(random_configuration(*panda(), rng));
  const auto start = std::chrono::steady_clock::now();
  int valid = 0;
  for (const auto& q : qs) valid += checker.is_valid_unchecked(q.data(), 0.0);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("%zu checks in %.3f s: %.0f checks/s, %.1f%% valid, %.3f FCL tests per check\n", qs.size(), seconds,
              qs.size() / seconds, 100.0 * valid / qs.size(), double(checker.exact_tests()) / qs.size());
  EXPECT_GT(valid, 0);
}
