// SPDX-License-Identifier: Apache-2.0
#include "mofeas/geometry/farthest_point_sampling.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>
#include <string>

#include "mofeas/common/error.hpp"

// The distances must round exactly as the TorchScript's separate tensor ops do: no fused multiply-add.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("fp-contract=off")
#elif defined(__clang__)
#pragma clang fp contract(off)
#endif

namespace mofeas::geometry {
namespace {

constexpr std::int64_t kLeafSize = 64;

struct Block {
  std::int64_t begin = 0, end = 0;  // range into the block-ordered arrays
  std::array<float, 3> lo{}, hi{};
  float max_dist = std::numeric_limits<float>::infinity();
  std::int64_t max_index = 0;  // lowest original index holding max_dist
};

// Orders `order[begin, end)` into kd-tree leaves of at most kLeafSize points (median split on the box's
// longest axis). The order only decides which blocks can be skipped, never which point is chosen.
void split(const float* xyz, std::vector<std::int64_t>& order, std::int64_t begin, std::int64_t end,
           std::vector<std::pair<std::int64_t, std::int64_t>>& leaves) {
  if (end - begin <= kLeafSize) {
    leaves.emplace_back(begin, end);
    return;
  }
  std::array<float, 3> lo, hi;
  lo.fill(std::numeric_limits<float>::infinity());
  hi.fill(-std::numeric_limits<float>::infinity());
  for (std::int64_t i = begin; i < end; ++i)
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], xyz[3 * order[i] + a]);
      hi[a] = std::max(hi[a], xyz[3 * order[i] + a]);
    }
  int axis = 0;
  for (int a = 1; a < 3; ++a)
    if (hi[a] - lo[a] > hi[axis] - lo[axis]) axis = a;
  const std::int64_t mid = begin + (end - begin) / 2;
  std::nth_element(order.begin() + begin, order.begin() + mid, order.begin() + end,
                   [&](std::int64_t p, std::int64_t q) {
                     const float u = xyz[3 * p + axis], v = xyz[3 * q + axis];
                     return u < v || (u == v && p < q);
                   });
  split(xyz, order, begin, mid, leaves);
  split(xyz, order, mid, end, leaves);
}

}  // namespace

std::vector<std::int64_t> farthest_point_sample(const float* xyz, std::int64_t n, std::int64_t k) {
  if (n <= 0) throw InvalidInput("farthest_point_sample: the cloud has no points");
  if (k < 0) throw InvalidInput("farthest_point_sample: k must be >= 0, got " + std::to_string(k));
  for (std::int64_t i = 0; i < n; ++i)
    for (int a = 0; a < 3; ++a)
      if (!std::isfinite(xyz[3 * i + a]))
        throw InvalidInput("farthest_point_sample: point " + std::to_string(i) + " coordinate " + std::to_string(a) +
                           " is not finite");
  const std::int64_t m = std::min(n, k);
  std::vector<std::int64_t> chosen(static_cast<std::size_t>(m));
  if (m == 0) return chosen;

  std::vector<std::int64_t> order(static_cast<std::size_t>(n));
  std::iota(order.begin(), order.end(), 0);
  std::vector<std::pair<std::int64_t, std::int64_t>> leaves;
  split(xyz, order, 0, n, leaves);
  // Block-ordered coordinate columns (contiguous, so the distance update vectorises) and distances.
  std::vector<float> x(n), y(n), z(n), dist(n, std::numeric_limits<float>::infinity());
  for (std::int64_t i = 0; i < n; ++i) {
    x[i] = xyz[3 * order[i]];
    y[i] = xyz[3 * order[i] + 1];
    z[i] = xyz[3 * order[i] + 2];
  }
  std::vector<Block> blocks(leaves.size());
  for (std::size_t b = 0; b < leaves.size(); ++b) {
    Block& blk = blocks[b];
    blk.begin = leaves[b].first;
    blk.end = leaves[b].second;
    blk.lo.fill(std::numeric_limits<float>::infinity());
    blk.hi.fill(-std::numeric_limits<float>::infinity());
    for (std::int64_t i = blk.begin; i < blk.end; ++i) {
      const float p[3] = {x[i], y[i], z[i]};
      for (int a = 0; a < 3; ++a) {
        blk.lo[a] = std::min(blk.lo[a], p[a]);
        blk.hi[a] = std::max(blk.hi[a], p[a]);
      }
    }
  }

  std::int64_t cur = 0;
  for (std::int64_t step = 0; step < m; ++step) {
    chosen[step] = cur;
    const float cx = xyz[3 * cur], cy = xyz[3 * cur + 1], cz = xyz[3 * cur + 2];
    const double c[3] = {cx, cy, cz};
    float best = -1.0f;
    std::int64_t best_index = 0;
    for (Block& blk : blocks) {
      // Squared distance from the new point to the block's box, in double. Every point of the block lies
      // at least that far away; float rounding of its distance is < 1e-6 relative (plus, for differences
      // below ~1e-19 whose squares underflow, < 1e-44 absolute), so with the margins below its distance
      // stays above its current one and min() would leave it unchanged.
      double lb = 0.0;
      for (int a = 0; a < 3; ++a) {
        const double g = std::max({0.0, static_cast<double>(blk.lo[a]) - c[a], c[a] - static_cast<double>(blk.hi[a])});
        lb += g * g;
      }
      if (!(lb * (1.0 - 1.0e-5) > static_cast<double>(blk.max_dist) + 1.0e-37)) {
        float bmax = -1.0f;
        for (std::int64_t i = blk.begin; i < blk.end; ++i) {
          const float dx = x[i] - cx, dy = y[i] - cy, dz = z[i] - cz;
          const float d = dx * dx + dy * dy + dz * dz;  // (dx^2 + dy^2) + dz^2, as the tensor ops add
          dist[i] = std::min(dist[i], d);
          bmax = std::max(bmax, dist[i]);
        }
        std::int64_t bindex = std::numeric_limits<std::int64_t>::max();
        for (std::int64_t i = blk.begin; i < blk.end; ++i)
          if (dist[i] == bmax) bindex = std::min(bindex, order[i]);
        blk.max_dist = bmax;
        blk.max_index = bindex;
      }
      if (blk.max_dist > best || (blk.max_dist == best && blk.max_index < best_index)) {
        best = blk.max_dist;
        best_index = blk.max_index;
      }
    }
    cur = best_index;
  }
  std::vector<std::int64_t> out(static_cast<std::size_t>(k));
  for (std::int64_t i = 0; i < k; ++i) out[i] = chosen[i % m];
  return out;
}

}  // namespace mofeas::geometry
