// SPDX-License-Identifier: Apache-2.0
// The four-stage labeller on hand-built scenes with known answers. The obstacle model here is an
// analytic stand-in (robot as spheres along the chain and gripper vs obstacle points), independent
// of mofeas::collision, so these tests pin the stage logic; the RealChecker tests at the end repeat
// the known-answer scenes with the FCL + OctoMap checker (CheckerValidity).
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <set>

#include "mofeas/common/error.hpp"
#include "mofeas/labelling/labeller.hpp"
#include "mofeas/robot/assets.hpp"

namespace {

using namespace mofeas::labelling;
using mofeas::robot::Kinematics;
using mofeas::robot::RobotModel;

std::shared_ptr<const RobotModel> panda() {
  static const auto model =
      std::make_shared<const RobotModel>(mofeas::robot::load_panda(MOFEAS_TEST_ASSET_DIR "/panda_description"));
  return model;
}

GraspContext ball_context(const Eigen::Vector3d& center, double radius) {
  GraspContext c;
  c.rule = TargetExclusion::kBall;
  c.grasp_point = center;
  c.epsilon_m = radius;
  return c;
}

// Robot: spheres along each parent->child segment of the arm chain (beyond link 1), a palm bar and two
// finger bars at the TCP. Obstacles: points; those within the excluded ball are ignored.
class SphereValidity : public ValidityModel {
 public:
  explicit SphereValidity(std::vector<Eigen::Vector3d> points) : points_(std::move(points)), kin_(*panda()) {}
  // Analytic obstacles have no target: every rule removes the ball around the grasp point.
  void begin_grasp(const GraspContext& grasp) override { exclude_ball(grasp.grasp_point, grasp.epsilon_m); }
  void exclude_ball(const Eigen::Vector3d& center, double radius) {
    active_.clear();
    for (const auto& p : points_)
      if ((p - center).norm() > radius) active_.push_back(p);
  }
  bool is_valid(const double* q, double opening) override {
    ++calls;
    kin_.link_poses_unchecked(q, opening, poses_);
    const auto& links = panda()->links();
    std::vector<std::pair<Eigen::Vector3d, double>> spheres;
    const std::vector<int>& chain = panda()->chain();
    const int hand = panda()->link_index("panda_hand");
    for (std::size_t i = 2; i + 1 < chain.size() && chain[i] != hand; ++i) {
      const Eigen::Vector3d a = poses_[chain[i]].translation(), b = poses_[chain[i + 1]].translation();
      for (int k = 0; k <= 4; ++k) spheres.push_back({a + (k / 4.0) * (b - a), 0.06});
    }
    const Eigen::Isometry3d tcp = poses_[panda()->tip_index()];
    for (int k = -4; k <= 4; ++k) spheres.push_back({tcp * Eigen::Vector3d(0, 0.025 * k, -0.065), 0.025});
    for (double side : {-1.0, 1.0})
      for (double z : {-0.04, -0.02, 0.0})
        spheres.push_back({tcp * Eigen::Vector3d(0, side * (opening / 2 + 0.012), z), 0.01});
    for (const auto& [center, radius] : spheres) {
      if (center.z() < radius - 0.0) return false;  // the table top at z = 0 (base frame)
      for (const auto& p : active_)
        if ((p - center).squaredNorm() < radius * radius) return false;
    }
    (void)links;
    return true;
  }
  long calls = 0;

 private:
  std::vector<Eigen::Vector3d> points_, active_;
  Kinematics kin_;
  std::vector<Eigen::Isometry3d> poses_;
};

// A top-down grasp at `t`: approach -z, fingers closing along y.
Grasp top_grasp(const Eigen::Vector3d& t, double width = 0.04) {
  Grasp g;
  g.score = 1.0;
  g.width = width;
  g.height = 0.02;
  g.depth = 0.02;
  g.rotation.col(0) = Eigen::Vector3d(0, 0, -1);
  g.rotation.col(1) = Eigen::Vector3d(0, 1, 0);
  g.rotation.col(2) = g.rotation.col(0).cross(g.rotation.col(1));
  g.translation = t;
  g.object_id = 3;
  return g;
}

std::vector<Eigen::Vector3d> box_shell(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, double step) {
  std::vector<Eigen::Vector3d> pts;
  for (double x = lo.x(); x <= hi.x() + 1e-9; x += step)
    for (double y = lo.y(); y <= hi.y() + 1e-9; y += step)
      for (double z = lo.z(); z <= hi.z() + 1e-9; z += step) {
        const bool face = std::abs(x - lo.x()) < 1e-9 || std::abs(x - hi.x()) < 1e-9 || std::abs(y - lo.y()) < 1e-9 ||
                          std::abs(y - hi.y()) < 1e-9 || std::abs(z - lo.z()) < 1e-9 || std::abs(z - hi.z()) < 1e-9;
        if (face) pts.emplace_back(x, y, z);
      }
  return pts;
}

LabelSettings test_settings() {
  LabelSettings s;
  s.keep_trajectory = true;
  return s;
}

TEST(Labelling, GraspToTcpMappingPutsPadEndsAtDepth) {
  Grasp g = top_grasp({0.5, 0.1, 0.2});
  g.depth = 0.03;
  const Eigen::Isometry3d tcp = grasp_tcp_pose(g);
  EXPECT_TRUE(tcp.linear().col(2).isApprox(g.rotation.col(0), 1e-12));   // TCP z = approach
  EXPECT_TRUE(tcp.linear().col(1).isApprox(g.rotation.col(1), 1e-12));   // TCP y = closing axis
  EXPECT_TRUE(tcp.linear().col(0).isApprox(-g.rotation.col(2), 1e-12));  // TCP x = -grasp z
  const Eigen::Vector3d pad_end = tcp * Eigen::Vector3d(0, 0, 0.0095);
  EXPECT_TRUE(pad_end.isApprox(g.translation + g.depth * g.rotation.col(0), 1e-12));
  const Eigen::Isometry3d pre = pregrasp_tcp_pose(g, 0.1);
  EXPECT_NEAR((pre.translation() - tcp.translation()).norm(), 0.1, 1e-12);
  EXPECT_NEAR((tcp.translation() - pre.translation()).normalized().dot(g.rotation.col(0)), 1.0, 1e-12);
}

TEST(Labelling, GraspRowLayout) {
  float row[17];
  for (int i = 0; i < 17; ++i) row[i] = static_cast<float>(i);
  const Grasp g = Grasp::from_row(row);
  EXPECT_EQ(g.score, 0);
  EXPECT_EQ(g.width, 1);
  EXPECT_EQ(g.height, 2);
  EXPECT_EQ(g.depth, 3);
  EXPECT_EQ(g.rotation(0, 1), 5);  // row-major
  EXPECT_EQ(g.rotation(1, 0), 7);
  EXPECT_EQ(g.translation, Eigen::Vector3d(13, 14, 15));
  EXPECT_EQ(g.object_id, 16);
}

TEST(Labelling, UnobstructedTopGraspIsFeasible) {
  Labeller labeller(panda(), test_settings());
  SphereValidity validity({});
  const Grasp g = top_grasp({0.5, 0.0, 0.1});
  const GraspLabel label = labeller.label(g, Eigen::Isometry3d::Identity(), validity, 17);
  ASSERT_TRUE(label.feasible) << to_string(label.failure_stage);
  EXPECT_EQ(label.failure_stage, FailureStage::kNone);
  EXPECT_GE(label.iterations, 1);
  ASSERT_GE(label.trajectory.size(), 3u);
  EXPECT_LT((label.trajectory.front() - panda()->home()).norm(), 1e-12);
  const Kinematics kin(*panda());
  const Eigen::Isometry3d end = kin.tcp_pose(label.trajectory.back());
  EXPECT_LT((end.translation() - grasp_tcp_pose(g).translation()).norm(), 2e-3);
  // Every waypoint and every 0.01 rad along the path is valid.
  for (std::size_t i = 0; i + 1 < label.trajectory.size(); ++i) {
    const Eigen::VectorXd a = label.trajectory[i], b = label.trajectory[i + 1];
    const int n = std::max(1, static_cast<int>(std::ceil((b - a).norm() / 0.01)));
    for (int k = 0; k <= n; ++k) {
      const Eigen::VectorXd q = a + (double(k) / n) * (b - a);
      EXPECT_TRUE(validity.is_valid(q.data(), g.width));
    }
  }
}

TEST(Labelling, BeyondReachFailsIk) {
  Labeller labeller(panda(), test_settings());
  SphereValidity validity({});
  const GraspLabel label = labeller.label(top_grasp({1.4, 0.0, 0.1}), Eigen::Isometry3d::Identity(), validity, 1);
  EXPECT_FALSE(label.feasible);
  EXPECT_EQ(label.failure_stage, FailureStage::kIk);
  EXPECT_EQ(label.iterations, 0);
}

TEST(Labelling, GraspInsideAClosedBoxFailsAtPregraspIk) {
  // A closed 30 cm box around the grasp: the pre-grasp standoff (10 cm up) is inside it too, so every
  // configuration reaching it passes an arm link through the lid.
  Labeller labeller(panda(), test_settings());
  SphereValidity validity(box_shell({0.35, -0.15, 0.0}, {0.65, 0.15, 0.30}, 0.02));
  const GraspLabel label = labeller.label(top_grasp({0.5, 0.0, 0.08}), Eigen::Isometry3d::Identity(), validity, 1);
  EXPECT_FALSE(label.feasible);
  EXPECT_EQ(label.failure_stage, FailureStage::kPregraspIk);
}

TEST(Labelling, BlockedApproachCorridorFailsAtApproach) {
  // A plate 5 cm above the grasp point (outside the epsilon ball): the pre-grasp above it is free,
  // the hand cannot get down through it.
  std::vector<Eigen::Vector3d> plate;
  for (double x = 0.42; x <= 0.58; x += 0.01)
    for (double y = -0.12; y <= 0.12; y += 0.01) plate.emplace_back(x, y, 0.145);
  Labeller labeller(panda(), test_settings());
  SphereValidity validity(plate);
  const GraspLabel label = labeller.label(top_grasp({0.5, 0.0, 0.1}), Eigen::Isometry3d::Identity(), validity, 1);
  EXPECT_FALSE(label.feasible);
  EXPECT_EQ(label.failure_stage, FailureStage::kApproachCollision);
  EXPECT_GE(label.iterations, 1);  // the path stage ran and succeeded first
}

TEST(Labelling, ReachableOnlyAroundAnObstacleIsFeasible) {
  LabelSettings settings = test_settings();
  const Grasp g = top_grasp({0.2, 0.5, 0.1});
  // Unobstructed first, to find the pre-grasp configuration; then a ball of obstacle points around the
  // hand at the midpoint of the straight joint-space line home -> pre-grasp, so that line is blocked.
  Labeller labeller(panda(), settings);
  SphereValidity free_space({});
  const GraspLabel open = labeller.label(g, Eigen::Isometry3d::Identity(), free_space, 3);
  ASSERT_TRUE(open.feasible);
  const Eigen::VectorXd pregrasp = open.trajectory[open.trajectory.size() - settings.approach_steps];
  const Eigen::VectorXd middle = 0.5 * (panda()->home() + pregrasp);
  const Eigen::Vector3d center = Kinematics(*panda()).tcp_pose(middle) * Eigen::Vector3d(0, 0, -0.06);
  std::vector<Eigen::Vector3d> ball;
  for (double dx = -0.06; dx <= 0.06; dx += 0.015)
    for (double dy = -0.06; dy <= 0.06; dy += 0.015)
      for (double dz = -0.06; dz <= 0.06; dz += 0.015)
        if (dx * dx + dy * dy + dz * dz <= 0.06 * 0.06) ball.push_back(center + Eigen::Vector3d(dx, dy, dz));
  SphereValidity validity(ball);
  validity.exclude_ball(g.translation, settings.epsilon_m);
  ASSERT_FALSE(validity.is_valid(middle.data(), g.width));
  ASSERT_TRUE(validity.is_valid(panda()->home().data(), g.width)) << center.transpose();
  ASSERT_TRUE(validity.is_valid(pregrasp.data(), g.width)) << center.transpose();
  const GraspLabel label = labeller.label(g, Eigen::Isometry3d::Identity(), validity, 3);
  ASSERT_TRUE(label.feasible) << to_string(label.failure_stage);
  EXPECT_GE(label.iterations, 1);
  // A detour: at least one waypoint between home and the pre-grasp, and every 0.01 rad of it is free.
  EXPECT_GT(label.trajectory.size(), static_cast<std::size_t>(settings.approach_steps + 1));
  for (std::size_t i = 0; i + 1 < label.trajectory.size(); ++i) {
    const Eigen::VectorXd a = label.trajectory[i], b = label.trajectory[i + 1];
    const int n = std::max(1, static_cast<int>(std::ceil((b - a).norm() / 0.01)));
    for (int k = 0; k <= n; ++k) {
      const Eigen::VectorXd q = a + (double(k) / n) * (b - a);
      ASSERT_TRUE(validity.is_valid(q.data(), g.width)) << i << " " << k;
    }
  }
}

TEST(Labelling, BasePoseMapsTableFrameGrasps) {
  Labeller labeller(panda(), test_settings());
  SphereValidity validity({});
  Eigen::Isometry3d base = Eigen::Isometry3d::Identity();
  base.translation() << -0.5, 0.2, 0.0;        // T_table_base
  const Grasp g = top_grasp({0.0, 0.2, 0.1});  // = (0.5, 0, 0.1) in the base frame
  const GraspLabel label = labeller.label(g, base, validity, 17);
  ASSERT_TRUE(label.feasible);
  const Eigen::Isometry3d end = Kinematics(*panda()).tcp_pose(label.trajectory.back());
  EXPECT_LT((end.translation() - Eigen::Vector3d(0.5, 0.0, 0.1 - (0.02 - 0.0095))).norm(), 2e-3)
      << end.translation().transpose();
}

TEST(Labelling, InvalidGraspsAreLabelledNotThrown) {
  Labeller labeller(panda(), test_settings());
  SphereValidity validity({});
  Grasp wide = top_grasp({0.5, 0, 0.1}, 0.1);
  GraspLabel label = labeller.label(wide, Eigen::Isometry3d::Identity(), validity, 1);
  EXPECT_EQ(label.failure_stage, FailureStage::kInvalidInput);
  EXPECT_NE(label.message.find("width"), std::string::npos);
  Grasp nan = top_grasp({0.5, 0, 0.1});
  nan.translation.x() = std::nan("");
  label = labeller.label(nan, Eigen::Isometry3d::Identity(), validity, 1);
  EXPECT_EQ(label.failure_stage, FailureStage::kInvalidInput);
  Grasp skew = top_grasp({0.5, 0, 0.1});
  skew.rotation(0, 0) = 0.5;
  label = labeller.label(skew, Eigen::Isometry3d::Identity(), validity, 1);
  EXPECT_EQ(label.failure_stage, FailureStage::kInvalidInput);
  EXPECT_FALSE(label.feasible);
}

TEST(Labelling, SameSeedSameLabel) {
  std::vector<Eigen::Vector3d> wall;
  for (double x = 0.2; x <= 0.7; x += 0.02)
    for (double z = 0.0; z <= 0.45; z += 0.02) wall.emplace_back(x, 0.18, z);
  SphereValidity v1(wall), v2(wall);
  Labeller a(panda(), test_settings()), b(panda(), test_settings());
  const Grasp g = top_grasp({0.45, 0.40, 0.1});
  const GraspLabel other = a.label(top_grasp({0.5, 0.0, 0.1}), Eigen::Isometry3d::Identity(), v1, 99);
  const GraspLabel x = a.label(g, Eigen::Isometry3d::Identity(), v1, 5);
  const GraspLabel y = b.label(g, Eigen::Isometry3d::Identity(), v2, 5);
  EXPECT_EQ(x.feasible, y.feasible);
  EXPECT_EQ(x.iterations, y.iterations);
  ASSERT_EQ(x.trajectory.size(), y.trajectory.size());
  for (std::size_t i = 0; i < x.trajectory.size(); ++i) EXPECT_EQ(x.trajectory[i], y.trajectory[i]);
  (void)other;
}

TEST(Labelling, GraspSeedIsStableAndSpreads) {
  const std::uint64_t s = grasp_seed(7, "a.h5", "000001", 3);
  EXPECT_EQ(s, grasp_seed(7, "a.h5", "000001", 3));
  std::set<std::uint64_t> seen{s,
                               grasp_seed(8, "a.h5", "000001", 3),
                               grasp_seed(7, "b.h5", "000001", 3),
                               grasp_seed(7, "a.h5", "000002", 3),
                               grasp_seed(7, "a.h5", "000001", 4),
                               grasp_seed(7, "a.h50", "00001", 3)};
  EXPECT_EQ(seen.size(), 6u);
}

TEST(Labelling, SettingsJsonIsDeterministicAndValidated) {
  LabelSettings s;
  EXPECT_EQ(s.to_json(), LabelSettings{}.to_json());
  // the shortest text that parses back to the same double, keys sorted: "drop_table_points" precedes "epsilon_m"
  const std::string json = s.to_json();
  EXPECT_NE(json.find("\"epsilon_m\":0.03,"), std::string::npos) << json;
  EXPECT_LT(json.find("\"drop_table_points\""), json.find("\"epsilon_m\""));
  EXPECT_EQ(std::stod(json.substr(json.find("\"epsilon_m\":") + 12)), s.epsilon_m);
  s.approach_steps = 1;
  EXPECT_THROW(s.validate(), mofeas::InvalidInput);
}

// ---- the same known answers with the real collision checker ----------------------------------
struct RealScene {
  std::shared_ptr<const mofeas::collision::RobotGeometry> geometry = mofeas::collision::RobotGeometry::build(panda());
  GraspLabel label(const std::vector<Eigen::Vector3d>& points, const Grasp& grasp, std::uint64_t seed,
                   bool table = true) {
    SceneInput input;
    input.points.resize(points.size(), 3);
    for (std::size_t i = 0; i < points.size(); ++i) input.points.row(i) = points[i].transpose();
    if (table) input.table_plane = Eigen::Vector4d(0, 0, 1, 0);
    const LabelSettings settings = test_settings();
    CheckerValidity validity(geometry, build_scene(input, settings));
    Labeller labeller(panda(), settings);
    return labeller.label(grasp, Eigen::Isometry3d::Identity(), validity, seed);
  }
};

TEST(LabellingRealChecker, KnownAnswers) {
  RealScene scene;
  GraspLabel label = scene.label({}, top_grasp({0.5, 0.0, 0.1}), 1);
  EXPECT_TRUE(label.feasible) << to_string(label.failure_stage);
  label = scene.label({}, top_grasp({1.4, 0.0, 0.1}), 1);
  EXPECT_EQ(label.failure_stage, FailureStage::kIk);
  label = scene.label(box_shell({0.35, -0.15, 0.0}, {0.65, 0.15, 0.30}, 0.01), top_grasp({0.5, 0.0, 0.08}), 1);
  EXPECT_EQ(label.failure_stage, FailureStage::kPregraspIk);
  std::vector<Eigen::Vector3d> plate;
  for (double x = 0.42; x <= 0.58; x += 0.01)
    for (double y = -0.12; y <= 0.12; y += 0.01) plate.emplace_back(x, y, 0.145);
  label = scene.label(plate, top_grasp({0.5, 0.0, 0.1}), 1);
  EXPECT_EQ(label.failure_stage, FailureStage::kApproachCollision);
}

TEST(LabellingRealChecker, TheTargetOutsideTheEpsilonBallStillCounts) {
  // A cube object (points +-2 cm, 1 cm voxels on the grid: +-3 cm solid) under a top grasp at its
  // centre: inside the epsilon ball it is ignored, but a grasp too narrow for it hits its sides
  // (outside the ball) on the way down.
  std::vector<Eigen::Vector3d> cube;
  for (double x = -0.02; x <= 0.02 + 1e-9; x += 0.01)
    for (double y = -0.02; y <= 0.02 + 1e-9; y += 0.01)
      for (double z = 0.0; z <= 0.06 + 1e-9; z += 0.01) cube.emplace_back(0.5 + x, y, z);
  RealScene scene;
  const GraspLabel wide = scene.label(cube, top_grasp({0.5, 0.0, 0.06}, 0.08), 2);
  EXPECT_TRUE(wide.feasible) << to_string(wide.failure_stage);
  Grasp narrow = top_grasp({0.5, 0.0, 0.06}, 0.02);
  narrow.depth = 0.05;  // fingertips 5 cm down the sides of the cube, with a 2 cm opening
  const GraspLabel blocked = scene.label(cube, narrow, 2);
  EXPECT_FALSE(blocked.feasible);
  EXPECT_EQ(blocked.failure_stage, FailureStage::kApproachCollision);
}

TEST(LabellingRealChecker, LazyEpsilonBallSceneGivesTheReducedScenesVerdicts) {
  // Points around a grasp point; random configurations, many of them touching the cloud.
  std::vector<Eigen::Vector3d> cloud;
  for (double x = 0.3; x <= 0.7; x += 0.02)
    for (double y = -0.3; y <= 0.3; y += 0.02) cloud.emplace_back(x, y, 0.3 + 0.2 * std::sin(8 * x) * std::cos(6 * y));
  SceneInput input;
  input.points.resize(cloud.size(), 3);
  for (std::size_t i = 0; i < cloud.size(); ++i) input.points.row(i) = cloud[i].transpose();
  const LabelSettings settings;
  auto geometry = mofeas::collision::RobotGeometry::build(panda());
  auto full = build_scene(input, settings);
  const Eigen::Vector3d center(0.5, 0.0, 0.3);
  mofeas::collision::CollisionChecker reduced(geometry, full->without_ball(center, 0.1));
  CheckerValidity lazy(geometry, full);
  lazy.begin_grasp(ball_context(center, 0.1));
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  int collide = 0;
  for (int k = 0; k < 400; ++k) {
    Eigen::VectorXd q(7);
    for (int j = 0; j < 7; ++j)
      q[j] = panda()->lower_limits()[j] + unit(rng) * (panda()->upper_limits()[j] - panda()->lower_limits()[j]);
    const bool expected = reduced.is_valid(q, 0.04);
    collide += !expected;
    ASSERT_EQ(lazy.is_valid(q.data(), 0.04), expected) << k;
  }
  EXPECT_GT(collide, 20);
  EXPECT_EQ(lazy.reduced_scenes_built(), 1u);
  // A ball holding no point never triggers a rebuild.
  CheckerValidity untouched(geometry, full);
  untouched.begin_grasp(ball_context(Eigen::Vector3d(2.0, 2.0, 2.0), 0.05));
  Eigen::VectorXd q = panda()->home();
  untouched.is_valid(q.data(), 0.0);
  EXPECT_EQ(untouched.reduced_scenes_built(), 0u);
}

}  // namespace

namespace {
TEST(LabellingRealChecker, JawRuleEqualsTheSceneWithoutTheTargetPlusItsPointsOutsideTheJaw) {
  // A cloud of two objects; the grasp's target is object 7. The jaw rule's verdict must equal a checker on
  // the voxels of every non-target point plus the target's points outside the jaw region as point obstacles.
  SceneInput input;
  std::vector<Eigen::Vector3d> cloud;
  std::vector<int> ids;
  for (double x = 0.40; x <= 0.60; x += 0.008)
    for (double y = -0.10; y <= 0.10; y += 0.008) {
      cloud.emplace_back(x, y, 0.25 + 0.1 * std::sin(10 * x));
      ids.push_back(y < 0.0 ? 7 : 9);
    }
  input.points.resize(cloud.size(), 3);
  for (std::size_t i = 0; i < cloud.size(); ++i) input.points.row(i) = cloud[i].transpose();
  input.object_ids = ids;
  LabelSettings settings;
  ASSERT_EQ(settings.target_exclusion, TargetExclusion::kJaw);
  auto geometry = mofeas::collision::RobotGeometry::build(panda());
  auto obstacles = build_obstacles(input, settings);
  GraspContext grasp;
  grasp.rule = TargetExclusion::kJaw;
  grasp.target_object_id = 7;
  grasp.opening_m = 0.06;
  grasp.tcp_pose.linear() << 1, 0, 0, 0, -1, 0, 0, 0, -1;  // approach -z
  grasp.tcp_pose.translation() << 0.5, -0.05, 0.16;        // just above the surface (z = 0.25 + 0.1 sin(10 x))
  grasp.target_clearance_m = settings.target_clearance_m;
  CheckerValidity jaw(geometry, obstacles);
  jaw.begin_grasp(grasp);
  ASSERT_TRUE(jaw.target_points());
  // The reference, built by hand.
  const auto region = mofeas::collision::jaw_region(*geometry, grasp.opening_m);
  std::vector<Eigen::Vector3d> others, kept;
  int removed = 0;
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    if (ids[i] != 7) {
      others.push_back(cloud[i]);
    } else if (region.contains(grasp.tcp_pose.inverse() * cloud[i])) {
      ++removed;
    } else {
      kept.push_back(cloud[i]);
    }
  }
  ASSERT_GT(removed, 0);
  mofeas::collision::PointMatrix other_m(others.size(), 3), kept_m(kept.size(), 3);
  for (std::size_t i = 0; i < others.size(); ++i) other_m.row(i) = others[i].transpose();
  for (std::size_t i = 0; i < kept.size(); ++i) kept_m.row(i) = kept[i].transpose();
  mofeas::collision::CollisionChecker reference(geometry, mofeas::collision::Scene::from_points(other_m));
  reference.set_point_obstacles(mofeas::collision::PointObstacles::make(kept_m, settings.target_clearance_m));
  EXPECT_EQ(jaw.target_points()->points().rows(), static_cast<Eigen::Index>(kept.size()));
  mofeas::collision::CheckerSettings exact;
  exact.early_out = false;
  mofeas::collision::CollisionChecker slow(geometry, mofeas::collision::Scene::from_points(other_m), exact);
  slow.set_point_obstacles(mofeas::collision::PointObstacles::make(kept_m, settings.target_clearance_m));
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  int collide = 0, target_only = 0;
  for (int k = 0; k < 400; ++k) {
    Eigen::VectorXd q(7);
    for (int j = 0; j < 7; ++j)
      q[j] = panda()->lower_limits()[j] + unit(rng) * (panda()->upper_limits()[j] - panda()->lower_limits()[j]);
    const bool expected = reference.is_valid(q, 0.06);
    ASSERT_EQ(slow.is_valid(q, 0.06), expected) << k;  // the early-out never changes a point verdict
    ASSERT_EQ(jaw.is_valid(q.data(), 0.06), expected) << k;
    collide += !expected;
    if (!expected) {
      const Blocker b = jaw.explain(q.data(), 0.06);
      EXPECT_NE(b.cause, Cause::kNone) << k;
      if (b.cause == Cause::kTarget) ++target_only;
      if (b.cause == Cause::kDistractor) EXPECT_EQ(b.object_id, 9) << k;
    }
  }
  EXPECT_GT(collide, 20);
  EXPECT_GT(target_only, 0);
}
}  // namespace
