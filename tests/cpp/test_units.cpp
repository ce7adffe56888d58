// SPDX-License-Identifier: Apache-2.0
// The units issue 17 split out: the worker pool, the shard <-> labeller conversion, the gripper's solids.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <mutex>
#include <set>
#include <stdexcept>
#include <thread>
#include <vector>

#include "mofeas/collision/checker.hpp"
#include "mofeas/common/error.hpp"
#include "mofeas/common/worker_pool.hpp"
#include "mofeas/labelling/shard_input.hpp"
#include "mofeas/robot/assets.hpp"

namespace {

using namespace mofeas;

TEST(WorkerPool, EveryTaskRunsOnceWhateverTheThreadCount) {
  for (int threads : {1, 2, 3, 8}) {
    std::vector<std::atomic<int>> runs(101);
    std::set<std::thread::id> ids;
    std::mutex mutex;
    common::run_pool(runs.size(), threads, [&](common::TaskQueue& queue) {
      {
        std::lock_guard<std::mutex> lock(mutex);
        ids.insert(std::this_thread::get_id());
      }
      std::size_t i = 0;
      while (queue.take(&i)) runs[i].fetch_add(1);
    });
    for (std::size_t i = 0; i < runs.size(); ++i)
      EXPECT_EQ(runs[i].load(), 1) << "task " << i << ", threads " << threads;
    EXPECT_EQ(static_cast<int>(ids.size()), threads);  // the calling thread is one of them
  }
  EXPECT_EQ(common::pool_threads(8, 3), 3);  // never more threads than tasks
  EXPECT_EQ(common::pool_threads(4, 0), 1);
  EXPECT_GE(common::pool_threads(0, 100), 1);  // 0: the hardware concurrency
}

TEST(WorkerPool, TheFirstExceptionStopsTheQueueAndIsRethrown) {
  std::atomic<int> started{0};
  EXPECT_THROW(common::run_pool(1000, 2,
                                [&](common::TaskQueue& queue) {
                                  std::size_t i = 0;
                                  while (queue.take(&i)) {
                                    started.fetch_add(1);
                                    if (i == 5) throw InvalidInput("task 5");
                                  }
                                }),
               InvalidInput);
  EXPECT_LT(started.load(), 1000);  // the queue closed: the rest were never handed out
}

io::Shard two_scene_shard() {
  io::Shard shard;
  shard.name = "units.h5";
  for (int s = 0; s < 2; ++s) {
    io::ShardScene scene;
    scene.key = "00000" + std::to_string(s);
    scene.points = io::FloatPoints::Random(10, 3);
    scene.object_ids.assign(10, 7);
    scene.segmentation.assign(10, 1);
    scene.grasps = io::GraspRows::Zero(3 + s, 17);
    for (Eigen::Index g = 0; g < scene.grasps.rows(); ++g) {
      scene.grasps(g, 1) = 0.04f;                                         // width
      scene.grasps(g, 4) = scene.grasps(g, 8) = scene.grasps(g, 12) = 1;  // R = I
      scene.grasps(g, 13) = 0.5f + 0.01f * g;
    }
    scene.grasp_object_ids.assign(scene.grasps.rows(), 7);
    shard.scenes.push_back(scene);
  }
  return shard;
}

TEST(ShardInput, SeedsAreTheLabellersAndTheLabelsComeBackAsColumns) {
  const io::Shard shard = two_scene_shard();
  const labelling::ShardInput input = labelling::shard_input(shard, 42);
  ASSERT_EQ(input.scenes.size(), 2u);
  for (std::size_t s = 0; s < 2; ++s) {
    ASSERT_EQ(input.scenes[s].grasps.size(), static_cast<std::size_t>(shard.scenes[s].grasps.rows()));
    ASSERT_EQ(input.seeds[s].size(), input.scenes[s].grasps.size());
    for (std::size_t g = 0; g < input.seeds[s].size(); ++g)
      EXPECT_EQ(input.seeds[s][g], labelling::grasp_seed(42, "units.h5", shard.scenes[s].key, g));
    EXPECT_DOUBLE_EQ(input.scenes[s].grasps[1].translation.x(), shard.scenes[s].grasps(1, 13));
    EXPECT_EQ(input.scenes[s].points.rows(), 10);
  }
  std::vector<std::vector<labelling::GraspLabel>> labels(2);
  for (std::size_t s = 0; s < 2; ++s) {
    labels[s].resize(input.scenes[s].grasps.size());
    for (std::size_t g = 0; g < labels[s].size(); ++g) {
      labels[s][g].feasible = g % 2 == 0;
      labels[s][g].failure_stage = g % 2 == 0 ? labelling::FailureStage::kNone : labelling::FailureStage::kPath;
      labels[s][g].seed = input.seeds[s][g];
      labels[s][g].trajectory = {Eigen::VectorXd::Constant(7, 0.1 * g)};
    }
  }
  const std::vector<io::SceneLabels> columns = labelling::scene_labels(shard, labels, /*keep_trajectory=*/true);
  ASSERT_EQ(columns.size(), 2u);
  EXPECT_EQ(columns[1].key, shard.scenes[1].key);
  EXPECT_EQ(columns[1].feasible, (std::vector<std::uint8_t>{1, 0, 1, 0}));
  EXPECT_EQ(columns[1].failure_stage[1], static_cast<std::uint8_t>(labelling::FailureStage::kPath));
  EXPECT_EQ(columns[1].seed, input.seeds[1]);
  EXPECT_EQ(columns[1].trajectory_offsets, (std::vector<std::int64_t>{0, 1, 2, 3, 4}));
  EXPECT_EQ(columns[1].cause_q.size(), 4u * 7u);
  EXPECT_TRUE(std::isnan(columns[1].cause_q[0]));  // no cause configuration: NaN rows
  labels[1].pop_back();
  EXPECT_THROW(labelling::scene_labels(shard, labels, false), InvalidInput);
}

TEST(GripperSolids, ThePandasFingerBoxesAndHandHull) {
  auto model = std::make_shared<const robot::RobotModel>(robot::load_panda(MOFEAS_TEST_ASSET_DIR "/panda_description"));
  const collision::GripperSolids g = collision::gripper_solids(*collision::RobotGeometry::build(model));
  EXPECT_EQ(g.hand_link, "panda_hand");
  ASSERT_EQ(g.finger_boxes.size(), 8u);  // 4 boxes per finger in panda.urdf
  int inside = 0;
  for (const auto& box : g.finger_boxes) {
    inside += box.inside_hand;
    EXPECT_NEAR(std::abs(box.travel.y()), 1.0, 1e-12) << box.link;  // the fingers slide along hand y
    EXPECT_EQ(box.travel.y() > 0, box.link == "panda_leftfinger") << box.link;
    // every vertex of the hull lies on or inside every plane
    for (const auto& v : g.hand_vertices)
      for (const auto& p : g.hand_planes) ASSERT_LE(p.head<3>().dot(v), p[3] + 1e-9);
  }
  EXPECT_EQ(inside, 2);                                      // the carriage sledges
  EXPECT_NEAR(g.tcp_pose.translation().z(), 0.1034, 1e-12);  // panda_hand_tcp_joint
  EXPECT_GT(g.hand_planes.size(), 4u);
}

}  // namespace
