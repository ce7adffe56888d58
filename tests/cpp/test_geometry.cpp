// SPDX-License-Identifier: Apache-2.0
// Native farthest-point sampling against a brute-force definition (every step's choice is a farthest point,
// lowest index on ties). Index-for-index equality with the TorchScript sampling is tests/python/test_fps.py.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <set>
#include <vector>

#include "mofeas/common/error.hpp"
#include "mofeas/geometry/farthest_point_sampling.hpp"

namespace {

using mofeas::geometry::farthest_point_sample;

// The O(n k) definition, in double (an independent computation of the distances).
void expect_farthest_each_step(const std::vector<float>& xyz, const std::vector<std::int64_t>& idx) {
  const std::int64_t n = static_cast<std::int64_t>(xyz.size() / 3);
  std::vector<double> dist(n, std::numeric_limits<double>::infinity());
  ASSERT_EQ(idx.front(), 0);
  for (std::size_t step = 0; step + 1 < idx.size(); ++step) {
    const std::int64_t c = idx[step];
    for (std::int64_t i = 0; i < n; ++i) {
      double d = 0.0;
      for (int a = 0; a < 3; ++a) d += std::pow(double(xyz[3 * i + a]) - double(xyz[3 * c + a]), 2);
      dist[i] = std::min(dist[i], d);
    }
    const double best = *std::max_element(dist.begin(), dist.end());
    // float vs double rounding may reorder near-ties, never by more than float precision
    EXPECT_GE(dist[idx[step + 1]], best * (1.0 - 1e-5) - 1e-12) << "step " << step + 1;
  }
}

TEST(FarthestPointSample, EveryStepTakesAFarthestPoint) {
  std::mt19937 rng(3);
  std::normal_distribution<float> g(0.0f, 0.05f);
  std::uniform_real_distribution<float> u(-0.5f, 0.5f);
  std::vector<float> xyz;
  for (int i = 0; i < 3000; ++i) {  // a plane and two blobs
    xyz.insert(xyz.end(), {u(rng), u(rng), 0.001f * g(rng)});
  }
  for (int i = 0; i < 1000; ++i) xyz.insert(xyz.end(), {0.1f + g(rng), g(rng), 0.05f + g(rng)});
  const auto idx = farthest_point_sample(xyz.data(), 4000, 300);
  ASSERT_EQ(idx.size(), 300u);
  EXPECT_EQ(std::set<std::int64_t>(idx.begin(), idx.end()).size(), 300u);  // distinct while points remain
  expect_farthest_each_step(xyz, idx);
  // any prefix is the sampling of that size
  const auto prefix = farthest_point_sample(xyz.data(), 4000, 50);
  EXPECT_TRUE(std::equal(prefix.begin(), prefix.end(), idx.begin()));
}

TEST(FarthestPointSample, TiesTakeTheLowestIndex) {
  // Four corners of a square and its centre twice: after the first corner, the opposite corner is
  // farthest; then the two remaining corners tie, and the lower index must win.
  const std::vector<float> xyz = {0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0, 0.5f, 0.5f, 0, 0.5f, 0.5f, 0};
  const auto idx = farthest_point_sample(xyz.data(), 6, 5);
  EXPECT_EQ(idx, (std::vector<std::int64_t>{0, 3, 1, 2, 4}));
}

TEST(FarthestPointSample, FewerPointsThanRequestedRepeatCyclically) {
  const std::vector<float> xyz = {0, 0, 0, 1, 0, 0, 0, 2, 0};
  const auto idx = farthest_point_sample(xyz.data(), 3, 7);
  EXPECT_EQ(idx, (std::vector<std::int64_t>{0, 2, 1, 0, 2, 1, 0}));
  EXPECT_TRUE(farthest_point_sample(xyz.data(), 3, 0).empty());
}

TEST(FarthestPointSample, BadInputNamesTheProblem) {
  const std::vector<float> bad = {0, 0, 0, 1, std::nanf(""), 0};
  try {
    farthest_point_sample(bad.data(), 2, 2);
    FAIL() << "NaN accepted";
  } catch (const mofeas::InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("point 1 coordinate 1"), std::string::npos) << e.what();
  }
  EXPECT_THROW(farthest_point_sample(bad.data(), 0, 2), mofeas::InvalidInput);
  EXPECT_THROW(farthest_point_sample(bad.data(), 1, -1), mofeas::InvalidInput);
}

}  // namespace
