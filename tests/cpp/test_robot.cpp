// SPDX-License-Identifier: Apache-2.0
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <random>

#include "mofeas/common/error.hpp"
#include "mofeas/common/random.hpp"
#include "mofeas/robot/assets.hpp"
#include "mofeas/robot/ik.hpp"
#include "mofeas/robot/kinematics.hpp"

namespace fs = std::filesystem;
using namespace mofeas;
using namespace mofeas::robot;

namespace {

const RobotModel& panda() {
  static const RobotModel model = load_panda(std::string(MOFEAS_TEST_ASSET_DIR) + "/panda_description");
  return model;
}

std::string write_temp(const std::string& name, const std::string& text) {
  fs::create_directories(MOFEAS_TEST_TMP_DIR);
  const std::string path = std::string(MOFEAS_TEST_TMP_DIR) + "/" + name;
  std::ofstream(path) << text;
  return path;
}

Eigen::VectorXd random_configuration(const RobotModel& model, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  Eigen::VectorXd q(model.dof());
  for (int j = 0; j < model.dof(); ++j)
    q[j] = model.lower_limits()[j] + unit(rng) * (model.upper_limits()[j] - model.lower_limits()[j]);
  return q;
}

const char* kTwoLinkHeader = R"(<?xml version="1.0"?>
<robot name="toy">
  <link name="base"/><link name="a"/><link name="b"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
)";

}  // namespace

TEST(RobotModel, LoadsPandaWithRealLimits) {
  const RobotModel& model = panda();
  ASSERT_EQ(model.dof(), 7);
  const double lower[] = {-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973};
  const double upper[] = {2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973};
  for (int j = 0; j < 7; ++j) {
    EXPECT_DOUBLE_EQ(model.lower_limits()[j], lower[j]) << j;
    EXPECT_DOUBLE_EQ(model.upper_limits()[j], upper[j]) << j;
  }
  EXPECT_NEAR(model.home()[3], -3 * M_PI / 4, 1e-12);
  EXPECT_NEAR(model.max_opening(), 0.08, 1e-12);
  EXPECT_EQ(model.links()[model.tip_index()].name, "panda_hand_tcp");
  EXPECT_TRUE(model.collision_allowed(model.link_index("panda_link5"), model.link_index("panda_hand")));
  EXPECT_FALSE(model.collision_allowed(model.link_index("panda_link1"), model.link_index("panda_hand")));
  int meshes = 0, boxes = 0;
  for (const auto& link : model.links())
    for (const auto& shape : link.collisions) (shape.type == CollisionShape::Type::kMesh ? meshes : boxes)++;
  EXPECT_EQ(meshes, 9);  // link0..7 + hand
  EXPECT_EQ(boxes, 8);   // 4 per finger
}

TEST(Kinematics, HomeTcpMatchesFrankaDocumentation) {
  const Kinematics kinematics(panda());
  const Eigen::Isometry3d tcp = kinematics.tcp_pose(panda().home());
  EXPECT_NEAR(tcp.translation().x(), 0.307, 1e-3);
  EXPECT_NEAR(tcp.translation().y(), 0.0, 1e-9);
  EXPECT_NEAR(tcp.translation().z(), 0.487, 1e-3);
  EXPECT_NEAR(tcp.linear().col(2).z(), -1.0, 1e-6);  // pointing down
}

TEST(Kinematics, JacobianMatchesFiniteDifferences) {
  const Kinematics kinematics(panda());
  std::mt19937_64 rng(7);
  for (int trial = 0; trial < 50; ++trial) {
    Eigen::VectorXd q = random_configuration(panda(), rng);
    q = q.array().max(panda().lower_limits().array() + 1e-5).min(panda().upper_limits().array() - 1e-5).matrix();
    const Jacobian jac = kinematics.jacobian(q);
    const Eigen::Isometry3d base = kinematics.tcp_pose(q);
    const double h = 1e-6;
    for (int j = 0; j < 7; ++j) {
      Eigen::VectorXd qp = q;
      qp[j] += h;
      const Eigen::Isometry3d moved = kinematics.tcp_pose(qp);
      const Eigen::Vector3d linear = (moved.translation() - base.translation()) / h;
      const Eigen::AngleAxisd delta(moved.linear() * base.linear().transpose());
      const Eigen::Vector3d angular = delta.angle() * delta.axis() / h;
      EXPECT_LT((jac.block<3, 1>(0, j) - linear).norm(), 1e-5);
      EXPECT_LT((jac.block<3, 1>(3, j) - angular).norm(), 1e-5);
    }
  }
}

TEST(Kinematics, LinkPosesAreBitIdenticalToTheGenericComposition) {
  // link_poses_unchecked skips the products by the zeros and ones of fixed joints and z-axis rotations;
  // the result must equal, bit for bit, parent * joint_origin * AngleAxis(q, axis) as Eigen computes it.
  const RobotModel& model = panda();
  Kinematics kinematics(model);
  std::mt19937_64 rng(20261217);
  std::vector<Eigen::Isometry3d> fast;
  long compared = 0;
  for (int trial = 0; trial < 100000; ++trial) {
    Eigen::VectorXd q(model.dof());
    for (int j = 0; j < model.dof(); ++j)
      q[j] = std::uniform_real_distribution<double>(model.lower_limits()[j], model.upper_limits()[j])(rng);
    const double opening = std::uniform_real_distribution<double>(0.0, model.max_opening())(rng);
    kinematics.link_poses_unchecked(q.data(), opening, fast);
    std::vector<Eigen::Isometry3d> generic(model.links().size());
    for (size_t i = 0; i < model.links().size(); ++i) {
      const Link& link = model.links()[i];
      Eigen::Isometry3d motion = Eigen::Isometry3d::Identity();
      if (link.joint_type == JointType::kArm)
        motion.linear() = Eigen::AngleAxisd(q[link.joint_index], link.axis).toRotationMatrix();
      if (link.joint_type == JointType::kFinger)
        motion.translation() = std::clamp(0.5 * opening, link.finger_lower, link.finger_upper) * link.axis;
      const Eigen::Isometry3d local = link.joint_origin * motion;
      generic[i] = link.parent < 0 ? local : generic[link.parent] * local;
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 4; ++c) {
          ASSERT_EQ(fast[i].matrix()(r, c), generic[i].matrix()(r, c))
              << "link " << link.name << " entry (" << r << ", " << c << ") at trial " << trial;
          ++compared;
        }
    }
  }
  EXPECT_GT(compared, 100000L * 12 * 10);
}

TEST(Kinematics, FingersFollowOpening) {
  const Kinematics kinematics(panda());
  const auto closed = kinematics.link_poses(panda().home(), 0.0);
  const auto open = kinematics.link_poses(panda().home(), 0.06);
  const int left = panda().link_index("panda_leftfinger"), right = panda().link_index("panda_rightfinger");
  EXPECT_NEAR((closed[left].translation() - closed[right].translation()).norm(), 0.0, 1e-12);
  EXPECT_NEAR((open[left].translation() - open[right].translation()).norm(), 0.06, 1e-12);
}

TEST(Ik, RoundTripOnReachableTargets) {
  const Kinematics kinematics(panda());
  std::mt19937_64 rng(11);
  IkSettings settings;
  int solved = 0;
  const int trials = 300;
  for (int trial = 0; trial < trials; ++trial) {
    const Eigen::VectorXd q = random_configuration(panda(), rng);
    const Eigen::Isometry3d target = kinematics.tcp_pose(q);
    const IkResult result = solve_ik(kinematics, target, settings, trial);
    if (!result.success()) continue;
    const Eigen::Isometry3d reached = kinematics.tcp_pose(result.q);  // also checks the limits
    EXPECT_LE((reached.translation() - target.translation()).norm(), settings.position_tolerance_m + 1e-12);
    EXPECT_LE(Eigen::AngleAxisd(reached.linear() * target.linear().transpose()).angle(),
              settings.orientation_tolerance_rad + 1e-12);
    ++solved;
  }
  EXPECT_GE(solved, 0.99 * trials);
}

TEST(Ik, DeterministicForSeedAndReportsFailure) {
  const Kinematics kinematics(panda());
  Eigen::Isometry3d far = Eigen::Isometry3d::Identity();
  far.translation() << 2.0, 0.0, 0.5;  // beyond the 0.855 m reach
  IkSettings settings;
  settings.max_restarts = 3;
  const IkResult a = solve_ik(kinematics, far, settings, 5);
  EXPECT_FALSE(a.success());
  EXPECT_EQ(a.attempts, 4);
  EXPECT_TRUE(panda().within_limits(a.q));
  std::mt19937_64 rng(3);
  const Eigen::Isometry3d target = kinematics.tcp_pose(random_configuration(panda(), rng));
  const IkResult b1 = solve_ik(kinematics, target, IkSettings{}, 42);
  const IkResult b2 = solve_ik(kinematics, target, IkSettings{}, 42);
  EXPECT_EQ(b1.iterations, b2.iterations);
  EXPECT_EQ(b1.q, b2.q);
}

TEST(Kinematics, BatchTcpPosesAreTheSingleOnesAndNameTheBadRow) {
  const Kinematics kinematics(panda());
  std::mt19937_64 rng(11);
  ConfigurationMatrix q(20, panda().dof());
  for (Eigen::Index i = 0; i < q.rows(); ++i) q.row(i) = random_configuration(panda(), rng).transpose();
  const std::vector<Eigen::Isometry3d> poses = kinematics.tcp_poses(q);
  ASSERT_EQ(poses.size(), 20u);
  for (Eigen::Index i = 0; i < q.rows(); ++i)
    EXPECT_EQ(poses[i].matrix(), kinematics.tcp_pose(q.row(i).transpose()).matrix()) << "row " << i;
  EXPECT_TRUE(kinematics.tcp_poses(ConfigurationMatrix(0, panda().dof())).empty());
  q(13, 3) = 0.5;  // above joint 4's upper limit
  try {
    kinematics.tcp_poses(q);
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("q[13]: configuration q[3] (panda_joint4) = 0.5"), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(kinematics.tcp_poses(ConfigurationMatrix::Zero(2, 6)), InvalidInput);
}

TEST(Ik, BatchItemIIsSolveIkWithItsItemSeed) {
  const Kinematics kinematics(panda());
  std::mt19937_64 rng(12);
  std::vector<Eigen::Isometry3d> targets;
  for (int i = 0; i < 12; ++i) targets.push_back(kinematics.tcp_pose(random_configuration(panda(), rng)));
  targets[5].translation() << 2.0, 0.0, 0.5;  // unreachable: restarts, a failure
  IkSettings settings;
  settings.max_restarts = 4;
  const IkBatchResult batch = solve_ik_batch(kinematics, targets, settings, 99);
  ASSERT_EQ(batch.q.rows(), 12);
  ASSERT_EQ(batch.q.cols(), panda().dof());
  for (std::size_t i = 0; i < targets.size(); ++i) {
    const IkResult one = solve_ik(kinematics, targets[i], settings, common::item_seed(99, i));
    EXPECT_EQ(batch.q.row(i).transpose(), one.q) << i;
    EXPECT_EQ(batch.success[i], one.success()) << i;
    EXPECT_EQ(batch.iterations[i], one.iterations) << i;
    EXPECT_EQ(batch.attempts[i], one.attempts) << i;
    EXPECT_EQ(batch.position_error_m[i], one.position_error_m) << i;
    EXPECT_EQ(batch.orientation_error_rad[i], one.orientation_error_rad) << i;
  }
  EXPECT_FALSE(batch.success[5]);
  EXPECT_EQ(batch.attempts[5], 5);
  settings.max_iterations = 0;  // validated for an empty batch too
  EXPECT_THROW(solve_ik_batch(kinematics, {}, settings, 0), InvalidInput);
  targets[7].linear() *= 2.0;
  try {
    solve_ik_batch(kinematics, targets, IkSettings{}, 0);
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("targets[7]: IK target rotation is not orthonormal"), std::string::npos)
        << e.what();
  }
}

TEST(RobotModel, BadInputGivesNamedErrors) {
  EXPECT_THROW(RobotModel::load("/nonexistent/robot.urdf"), FileError);
  try {
    RobotModel::load(write_temp("broken.urdf", "<robot name='x'><link name='a'></robot>"));
    FAIL();
  } catch (const FileError& e) {
    EXPECT_NE(std::string(e.what()).find("broken.urdf"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("line"), std::string::npos) << e.what();
  }
  const std::string branched =
      write_temp("branched.urdf", std::string(kTwoLinkHeader) +
                                      R"(<joint name="j2" type="revolute"><parent link="base"/><child link="b"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>)");
  RobotLoadOptions options;
  options.tip_link = "a";
  try {
    RobotModel::load(branched, options);
    FAIL();
  } catch (const FileError& e) {
    EXPECT_NE(std::string(e.what()).find("not a serial chain"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("j2"), std::string::npos) << e.what();
  }
  options.tip_link = "nope";
  EXPECT_THROW(RobotModel::load(branched, options), FileError);
  const std::string bad_mesh = write_temp(
      "badmesh.urdf", R"(<robot name="m"><link name="base"><collision><geometry><mesh filename="package://ghost/x.stl"/>
      </geometry></collision></link><link name="a"/><joint name="j" type="revolute"><parent link="base"/><child link="a"/>
      <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>)");
  options.tip_link = "a";
  try {
    RobotModel::load(bad_mesh, options);
    FAIL();
  } catch (const FileError& e) {
    EXPECT_NE(std::string(e.what()).find("ghost"), std::string::npos) << e.what();
  }
  EXPECT_THROW(panda().link_index("panda_link99"), InvalidInput);
  Eigen::VectorXd q = panda().home();
  q[2] = std::nan("");
  EXPECT_THROW(Kinematics(panda()).tcp_pose(q), InvalidInput);
  q = panda().home();
  q[3] = 0.5;  // above joint 4's upper limit
  EXPECT_THROW(Kinematics(panda()).tcp_pose(q), InvalidInput);
  EXPECT_THROW(Kinematics(panda()).tcp_pose(Eigen::VectorXd::Zero(6)), InvalidInput);
}
