// SPDX-License-Identifier: Apache-2.0
// RRT-Connect over hand-written joint-space validity functions (independent of the collision module).
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <thread>

#include "mofeas/common/error.hpp"
#include "mofeas/planning/rrt_connect.hpp"
#include "mofeas/robot/assets.hpp"

namespace {

using mofeas::planning::PlanResult;
using mofeas::planning::PlanStatus;
using mofeas::planning::RrtConnectPlanner;
using mofeas::planning::RrtConnectSettings;

const mofeas::robot::RobotModel& panda() {
  static const mofeas::robot::RobotModel model = mofeas::robot::load_panda(MOFEAS_TEST_ASSET_DIR "/panda_description");
  return model;
}

Eigen::VectorXd goal_config() {
  Eigen::VectorXd q = panda().home();
  q[0] += 1.2;
  q[1] += 0.4;
  q[3] += 0.5;
  return q;
}

// A joint-space ball obstacle: invalid within `radius` of `center` (L2).
struct BallObstacle {
  Eigen::VectorXd center;
  double radius;
  bool operator()(const double* q) const {
    return (Eigen::Map<const Eigen::VectorXd>(q, center.size()) - center).norm() > radius;
  }
};

bool path_valid_at(const std::vector<Eigen::VectorXd>& path, const std::function<bool(const double*)>& valid,
                   double resolution) {
  for (std::size_t i = 0; i + 1 < path.size(); ++i) {
    const int n = std::max(1, static_cast<int>(std::ceil((path[i + 1] - path[i]).norm() / resolution)));
    for (int k = 0; k <= n; ++k) {
      Eigen::VectorXd q = path[i] + (static_cast<double>(k) / n) * (path[i + 1] - path[i]);
      if (!valid(q.data())) return false;
    }
  }
  return true;
}

TEST(Planning, FreeSpaceSolvesWithExactEndpoints) {
  RrtConnectPlanner planner(panda().lower_limits(), panda().upper_limits(), [](const double*) { return true; });
  const PlanResult result = planner.plan(panda().home(), goal_config(), 1);
  ASSERT_EQ(result.status, PlanStatus::kSolved) << to_string(result.status);
  ASSERT_GE(result.path.size(), 2u);
  EXPECT_LT((result.path.front() - panda().home()).norm(), 1e-12);
  EXPECT_LT((result.path.back() - goal_config()).norm(), 1e-12);
  EXPECT_GE(result.iterations, 1);
  EXPECT_LE(result.iterations, 10000);
}

TEST(Planning, InvalidStartAndGoalAreReportedBeforeSearching) {
  const BallObstacle obstacle{goal_config(), 0.1};
  RrtConnectPlanner planner(panda().lower_limits(), panda().upper_limits(), obstacle);
  PlanResult result = planner.plan(panda().home(), goal_config(), 1);
  EXPECT_EQ(result.status, PlanStatus::kInvalidGoal);
  EXPECT_EQ(result.iterations, 0);
  result = planner.plan(goal_config(), panda().home(), 1);
  EXPECT_EQ(result.status, PlanStatus::kInvalidStart);
  Eigen::VectorXd outside = panda().home();
  outside[3] = 0.5;  // joint 4 must be negative
  result = planner.plan(panda().home(), outside, 1);
  EXPECT_EQ(result.status, PlanStatus::kInvalidGoal);
  EXPECT_THROW(planner.plan(Eigen::VectorXd::Zero(6), goal_config(), 1), mofeas::InvalidInput);
}

TEST(Planning, IterationBudgetIsCountedExactly) {
  // A wall across joint 1 separates start and goal: no path exists, so the whole budget is used.
  const auto wall = [](const double* q) { return !(q[0] > 0.4 && q[0] < 0.6); };
  for (int budget : {1, 37, 2000}) {
    RrtConnectSettings settings;
    settings.max_iterations = budget;
    RrtConnectPlanner planner(panda().lower_limits(), panda().upper_limits(), wall, settings);
    const PlanResult result = planner.plan(panda().home(), goal_config(), 3);
    EXPECT_EQ(result.status, PlanStatus::kBudgetExhausted) << budget;
    EXPECT_EQ(result.iterations, budget);
    EXPECT_TRUE(result.path.empty());
  }
}

TEST(Planning, AnInterruptEndsTheSearchMidEdgeWithoutAVerdict) {
  // A wall across joint 1 and a budget of 10^8 iterations: the search would run for many minutes. A stop
  // flag set from another thread while it runs, or a deadline, ends it within milliseconds, even inside
  // one very long edge check (range 100 rad at 1e-4 rad: up to a million states per edge).
  const auto wall = [](const double* q) { return !(q[0] > 0.4 && q[0] < 0.6); };
  RrtConnectSettings settings;
  settings.max_iterations = RrtConnectSettings::kMaxIterations;
  settings.time_limit_s = std::numeric_limits<double>::infinity();
  settings.range_rad = 100.0;
  settings.motion_check_resolution_rad = RrtConnectSettings::kMinResolutionRad;
  RrtConnectPlanner planner(panda().lower_limits(), panda().upper_limits(), wall, settings);
  std::atomic<bool> stop{false};
  std::thread stopper([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    stop.store(true);
  });
  const mofeas::Interrupt by_flag(&stop, mofeas::Interrupt::Clock::time_point::max());
  const auto t0 = std::chrono::steady_clock::now();
  const PlanResult stopped = planner.plan(panda().home(), goal_config(), 3, &by_flag);
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  stopper.join();
  EXPECT_EQ(stopped.status, PlanStatus::kInterrupted) << to_string(stopped.status);
  EXPECT_TRUE(stopped.path.empty());
  EXPECT_LT(stopped.iterations, RrtConnectSettings::kMaxIterations);
  EXPECT_LT(took, 5.0);

  const mofeas::Interrupt by_deadline(nullptr, mofeas::Interrupt::Clock::now() + std::chrono::milliseconds(200));
  const PlanResult capped = planner.plan(panda().home(), goal_config(), 3, &by_deadline);
  EXPECT_EQ(capped.status, PlanStatus::kTimeout) << to_string(capped.status);
  EXPECT_TRUE(capped.path.empty());

  // Without an interrupt (or with one that never fires) the search is the same as before.
  RrtConnectSettings small;
  small.max_iterations = 500;
  RrtConnectPlanner reference(panda().lower_limits(), panda().upper_limits(), wall, small);
  std::atomic<bool> never{false};
  const mofeas::Interrupt idle(&never, mofeas::Interrupt::Clock::now() + std::chrono::hours(1));
  const PlanResult a = reference.plan(panda().home(), goal_config(), 5);
  const PlanResult b = reference.plan(panda().home(), goal_config(), 5, &idle);
  EXPECT_EQ(a.status, b.status);
  EXPECT_EQ(a.iterations, b.iterations);
  EXPECT_EQ(a.stats.validity_queries, b.stats.validity_queries);
}

TEST(Planning, PerQuerySeedIsIndependentOfOrderAndPlanner) {
  const BallObstacle obstacle{0.5 * (panda().home() + goal_config()), 0.35};
  RrtConnectPlanner a(panda().lower_limits(), panda().upper_limits(), obstacle);
  RrtConnectPlanner b(panda().lower_limits(), panda().upper_limits(), obstacle);
  const PlanResult first = a.plan(panda().home(), goal_config(), 5);
  const PlanResult other = a.plan(panda().home(), goal_config(), 6);
  const PlanResult again = a.plan(panda().home(), goal_config(), 5);
  const PlanResult fresh = b.plan(panda().home(), goal_config(), 5);
  ASSERT_TRUE(first.success() && other.success() && again.success() && fresh.success());
  auto same = [](const PlanResult& x, const PlanResult& y) {
    if (x.path.size() != y.path.size() || x.iterations != y.iterations) return false;
    for (std::size_t i = 0; i < x.path.size(); ++i)
      if (x.path[i] != y.path[i]) return false;
    return true;
  };
  EXPECT_TRUE(same(first, again));
  EXPECT_TRUE(same(first, fresh));
  EXPECT_FALSE(same(first, other));
}

TEST(Planning, GoesAroundAnObstacleAndPathHoldsAtFineResolution) {
  const BallObstacle obstacle{0.5 * (panda().home() + goal_config()), 0.4};
  RrtConnectPlanner planner(panda().lower_limits(), panda().upper_limits(), obstacle);
  ASSERT_FALSE(planner.segment_valid(panda().home(), goal_config(), 0.01));  // the straight line is blocked
  const PlanResult result = planner.plan(panda().home(), goal_config(), 11);
  ASSERT_TRUE(result.success()) << to_string(result.status);
  EXPECT_GT(result.path.size(), 2u);
  EXPECT_TRUE(path_valid_at(result.path, obstacle, 0.005));
}

TEST(Planning, KeptTreesAreTheSearchsTreesAndChangeNothing) {
  // A wall across joint 1: the budget runs out, so both trees are whole when the search ends.
  const auto wall = [](const double* q) { return !(q[0] > 0.4 && q[0] < 0.6); };
  RrtConnectSettings plain, kept;
  plain.max_iterations = kept.max_iterations = 300;
  plain.profile = kept.profile = true;  // tree sizes from the counters, to compare with the kept trees
  kept.keep_trees = true;
  RrtConnectPlanner a(panda().lower_limits(), panda().upper_limits(), wall, plain);
  RrtConnectPlanner b(panda().lower_limits(), panda().upper_limits(), wall, kept);
  const PlanResult without = a.plan(panda().home(), goal_config(), 9);
  const PlanResult with = b.plan(panda().home(), goal_config(), 9);
  EXPECT_EQ(without.status, with.status);
  EXPECT_EQ(without.iterations, with.iterations);
  EXPECT_EQ(without.stats.validity_queries, with.stats.validity_queries);
  EXPECT_TRUE(without.tree_states.empty());
  const std::size_t v = with.tree_states.size();
  ASSERT_EQ(v, static_cast<std::size_t>(with.stats.start_tree + with.stats.goal_tree));
  ASSERT_EQ(with.tree_parent.size(), v);
  ASSERT_EQ(with.tree_tag.size(), v);
  int roots = 0;
  for (std::size_t i = 0; i < v; ++i) {
    ASSERT_TRUE(with.tree_tag[i] == 1 || with.tree_tag[i] == 2);
    // every state stays on its own side of the wall, which no edge crosses
    EXPECT_TRUE(wall(with.tree_states[i].data()));
    if (with.tree_parent[i] < 0) {
      ++roots;
      const Eigen::VectorXd& root = with.tree_tag[i] == 1 ? panda().home() : goal_config();
      EXPECT_LT((with.tree_states[i] - root).norm(), 1e-12);
      continue;
    }
    const std::size_t parent = static_cast<std::size_t>(with.tree_parent[i]);
    ASSERT_LT(parent, v);
    EXPECT_EQ(with.tree_tag[parent], with.tree_tag[i]);  // an edge never joins the two trees
    EXPECT_EQ(with.tree_states[parent][0] < 0.5, with.tree_states[i][0] < 0.5);
  }
  EXPECT_EQ(roots, 2);
}

TEST(Planning, SettingsOutsideTheirRangesAreRefusedByName) {
  const auto free = [](const double*) { return true; };
  const struct {
    const char* field;
    void (*set)(RrtConnectSettings&);
  } cases[] = {
      {"path_check_resolution_rad", [](RrtConnectSettings& s) { s.path_check_resolution_rad = 5e-10; }},
      {"motion_check_resolution_rad", [](RrtConnectSettings& s) { s.motion_check_resolution_rad = 1e-12; }},
      {"motion_check_resolution_rad", [](RrtConnectSettings& s) { s.motion_check_resolution_rad = std::nan(""); }},
      {"range_rad", [](RrtConnectSettings& s) { s.range_rad = 1e-12; }},
      {"range_rad", [](RrtConnectSettings& s) { s.range_rad = std::numeric_limits<double>::infinity(); }},
      {"max_iterations", [](RrtConnectSettings& s) { s.max_iterations = 0; }},
      {"max_iterations", [](RrtConnectSettings& s) { s.max_iterations = 1000000000; }},
      {"time_limit_s", [](RrtConnectSettings& s) { s.time_limit_s = std::nan(""); }},
  };
  for (const auto& c : cases) {
    RrtConnectSettings settings;
    c.set(settings);
    try {
      RrtConnectPlanner(panda().lower_limits(), panda().upper_limits(), free, settings);
      ADD_FAILURE() << c.field << " accepted";
    } catch (const mofeas::InvalidInput& e) {
      EXPECT_NE(std::string(e.what()).find(c.field), std::string::npos) << e.what();
    }
  }
}

TEST(Planning, ImpossibleQueryAtTheFinestAllowedResolutionsFails) {
  // The overflow: at a path resolution near 5e-10 rad the step count wrapped and only the endpoints
  // were checked. At the finest allowed resolutions every edge state is still checked, so a wall across
  // joint 1 is never crossed.
  const auto wall = [](const double* q) { return !(q[0] > 0.40 && q[0] < 0.60); };
  RrtConnectSettings settings;
  settings.motion_check_resolution_rad = RrtConnectSettings::kMinResolutionRad;
  settings.path_check_resolution_rad = RrtConnectSettings::kMinResolutionRad;
  settings.max_iterations = 200;
  RrtConnectPlanner planner(panda().lower_limits(), panda().upper_limits(), wall, settings);
  Eigen::VectorXd goal = panda().home();
  goal[0] += 1.0;  // beyond the wall
  for (std::uint64_t seed = 0; seed < 3; ++seed) {
    const PlanResult result = planner.plan(panda().home(), goal, seed);
    EXPECT_FALSE(result.success()) << seed;
    EXPECT_GT(result.stats.validity_queries, 200) << seed;
  }
  EXPECT_FALSE(planner.segment_valid(panda().home(), goal, RrtConnectSettings::kMinResolutionRad));
  EXPECT_THROW(planner.segment_valid(panda().home(), goal, 1e-12), mofeas::InvalidInput);
}

TEST(Planning, CoarseEdgeChecksAreCaughtByTheFineRevalidation) {
  // A 0.02 rad slab across joint 1, checked by the coarse search only every 0.5 rad: OMPL can hop over
  // it, but the fine re-validation must never let such a path through, and the fine fallback search
  // (edges every 0.01 rad) cannot cross it either.
  const auto slab = [](const double* q) { return !(q[0] > 0.60 && q[0] < 0.62); };
  RrtConnectSettings settings;
  settings.motion_check_resolution_rad = 0.5;
  settings.max_iterations = 3000;
  RrtConnectPlanner planner(panda().lower_limits(), panda().upper_limits(), slab, settings);
  int rejected = 0;
  for (std::uint64_t seed = 0; seed < 10; ++seed) {
    const PlanResult result = planner.plan(panda().home(), goal_config(), seed);
    EXPECT_FALSE(result.success()) << seed;
    EXPECT_EQ(result.iterations, 3000);
    rejected += result.rejected_paths;
  }
  EXPECT_GT(rejected, 0);  // the hop did happen, and was rejected
}

TEST(Planning, FineFallbackFindsThePathTheCoarseSearchGotWrong) {
  // The same thin slab with a gap (joint 2 above 0.3): coarse paths hop the slab anywhere and are
  // rejected; the fine search must thread the gap, and its path holds at 0.005 rad.
  const auto slab = [](const double* q) { return !(q[0] > 0.60 && q[0] < 0.62 && q[1] < 0.3); };
  RrtConnectSettings settings;
  settings.motion_check_resolution_rad = 0.5;
  RrtConnectPlanner planner(panda().lower_limits(), panda().upper_limits(), slab, settings);
  int rescued = 0;
  for (std::uint64_t seed = 0; seed < 10; ++seed) {
    const PlanResult result = planner.plan(panda().home(), goal_config(), seed);
    if (result.success()) {
      EXPECT_TRUE(path_valid_at(result.path, slab, 0.005)) << seed;
      rescued += result.rejected_paths > 0;
    }
  }
  EXPECT_GT(rescued, 0);
}

TEST(Planning, SimplifiedPathStaysValid) {
  const BallObstacle obstacle{0.5 * (panda().home() + goal_config()), 0.4};
  RrtConnectSettings settings;
  settings.simplify = true;
  RrtConnectPlanner planner(panda().lower_limits(), panda().upper_limits(), obstacle, settings);
  const PlanResult result = planner.plan(panda().home(), goal_config(), 11);
  ASSERT_TRUE(result.success());
  EXPECT_LT((result.path.back() - goal_config()).norm(), 1e-12);
  EXPECT_TRUE(path_valid_at(result.path, obstacle, 0.005));
}

TEST(Planning, RejectsBadSettings) {
  RrtConnectSettings settings;
  settings.max_iterations = 0;
  EXPECT_THROW(RrtConnectPlanner(
                   panda().lower_limits(), panda().upper_limits(), [](const double*) { return true; }, settings),
               mofeas::InvalidInput);
  EXPECT_THROW(RrtConnectPlanner(panda().lower_limits(), panda().upper_limits(), nullptr), mofeas::InvalidInput);
}

}  // namespace
