// SPDX-License-Identifier: Apache-2.0
// planning::plan_in_scene: the scene, checker and planner composed as one call.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "mofeas/collision/checker.hpp"
#include "mofeas/collision/scene.hpp"
#include "mofeas/common/error.hpp"
#include "mofeas/planning/plan_in_scene.hpp"
#include "mofeas/robot/assets.hpp"
#include "mofeas/robot/kinematics.hpp"

using namespace mofeas;
using planning::ScenePlanResult;
using planning::ScenePlanSettings;

namespace {

std::shared_ptr<const robot::RobotModel> panda() {
  static const auto model = std::make_shared<const robot::RobotModel>(
      robot::load_panda(std::string(MOFEAS_TEST_ASSET_DIR) + "/panda_description"));
  return model;
}

Eigen::VectorXd goal_config() {
  Eigen::VectorXd q = panda()->home();
  q[0] += 1.2;
  q[1] += 0.4;
  q[3] += 0.5;
  return q;
}

// A ball of points around the hand halfway along the straight joint-space line home -> goal.
collision::PointMatrix blob() {
  const Eigen::VectorXd middle = 0.5 * (panda()->home() + goal_config());
  const Eigen::Vector3d centre = robot::Kinematics(*panda()).tcp_pose(middle).translation();
  std::mt19937_64 rng(7);
  std::normal_distribution<double> normal(0.0, 1.0);
  collision::PointMatrix points(800, 3);
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    Eigen::Vector3d d(normal(rng), normal(rng), normal(rng));
    points.row(i) = (centre + 0.05 * std::cbrt(std::uniform_real_distribution<double>(0, 1)(rng)) * d.normalized());
  }
  return points;
}

}  // namespace

TEST(PlanInScene, IsTheComposedQueryBitForBit) {
  const collision::PointMatrix points = blob();
  ScenePlanSettings settings;
  settings.opening_m = 0.04;
  settings.scene.table_plane = Eigen::Vector4d(0, 0, 1, 0.01);
  settings.planner.certified_edges = true;
  for (std::uint64_t seed : {3u, 4u}) {
    const ScenePlanResult got =
        planning::plan_in_scene(panda(), points, panda()->home(), goal_config(), seed, settings);
    // The same query composed by hand.
    auto scene = collision::Scene::from_points(points, settings.scene);
    collision::CollisionChecker checker(collision::RobotGeometry::build(panda()), scene, settings.checker);
    planning::RrtConnectPlanner planner(
        panda()->lower_limits(), panda()->upper_limits(),
        [&](const double* q) { return checker.is_valid_unchecked(q, 0.04); }, settings.planner,
        [&](const double* q, const double* d) { return checker.free_extent_unchecked(q, d, 0.04); });
    const std::uint64_t setup_tests = checker.exact_tests();  // the static links, once per scene
    const planning::PlanResult want = planner.plan(panda()->home(), goal_config(), seed);
    ASSERT_TRUE(want.success());
    EXPECT_EQ(got.plan.status, want.status);
    EXPECT_EQ(got.plan.iterations, want.iterations);
    ASSERT_EQ(got.plan.path.size(), want.path.size());
    for (std::size_t i = 0; i < want.path.size(); ++i) EXPECT_EQ(got.plan.path[i], want.path[i]) << i;
    EXPECT_EQ(got.plan.stats.validity_queries, want.stats.validity_queries);
    EXPECT_EQ(got.plan.stats.certificate_queries, want.stats.certificate_queries);
    EXPECT_EQ(got.exact_tests, checker.exact_tests() - setup_tests);
    EXPECT_EQ(got.dof, panda()->dof());
  }
}

TEST(PlanInScene, AJointWallExhaustsTheBudget) {
  collision::PointMatrix far(1, 3);
  far << 2.0, 2.0, 2.0;
  ScenePlanSettings settings;
  settings.planner.max_iterations = 200;
  settings.planner.keep_trees = true;
  settings.blocked_joint = {0, 0.4, 0.6};
  const ScenePlanResult got = planning::plan_in_scene(panda(), far, panda()->home(), goal_config(), 1, settings);
  EXPECT_EQ(got.plan.status, planning::PlanStatus::kBudgetExhausted);
  EXPECT_EQ(got.plan.iterations, 200);
  ASSERT_FALSE(got.plan.tree_states.empty());
  for (const Eigen::VectorXd& q : got.plan.tree_states) EXPECT_FALSE(q[0] > 0.4 && q[0] < 0.6) << q.transpose();
  settings.blocked_joint.joint = -1;  // no wall: free space
  EXPECT_TRUE(planning::plan_in_scene(panda(), far, panda()->home(), goal_config(), 1, settings).plan.success());
}

TEST(PlanInScene, SettingsAreRefusedByTheirFullNames) {
  collision::PointMatrix far(1, 3);
  far << 2.0, 2.0, 2.0;
  auto refused = [&](const ScenePlanSettings& settings, const std::string& want) {
    try {
      planning::plan_in_scene(panda(), far, panda()->home(), goal_config(), 1, settings);
      ADD_FAILURE() << "accepted; expected " << want;
    } catch (const InvalidInput& e) {
      EXPECT_NE(std::string(e.what()).find(want), std::string::npos) << e.what();
    }
  };
  ScenePlanSettings s;
  s.opening_m = std::numeric_limits<double>::quiet_NaN();
  refused(s, "ScenePlanSettings.opening_m = nan");
  s = {};
  s.opening_m = 1.0;
  refused(s, "ScenePlanSettings.opening_m = 1: must be in [0, ");
  s = {};
  s.blocked_joint.joint = 7;
  refused(s, "ScenePlanSettings.blocked_joint.joint = 7");
  s = {};
  s.blocked_joint = {2, 0.5, 0.1};
  refused(s, "ScenePlanSettings.blocked_joint.upper = 0.10000000000000001");
  s = {};
  s.planner.max_iterations = 0;
  refused(s, "ScenePlanSettings.planner.max_iterations = 0");
  s = {};
  s.scene.resolution_m = 1.0;
  refused(s, "ScenePlanSettings.scene.resolution_m = 1");
  s = {};
  s.checker.early_out_margin_m = -1;
  refused(s, "ScenePlanSettings.checker.early_out_margin_m = -1");
  s = {};
  s.geometry.max_spheres_per_link = 0;
  refused(s, "ScenePlanSettings.geometry.max_spheres_per_link = 0");
  EXPECT_THROW(planning::plan_in_scene(panda(), far, panda()->home(), Eigen::VectorXd::Zero(6), 1), InvalidInput);
  EXPECT_THROW(planning::plan_in_scene(nullptr, far, panda()->home(), goal_config(), 1), InvalidInput);
}
