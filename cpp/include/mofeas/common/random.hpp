// SPDX-License-Identifier: Apache-2.0
// The project's seed arithmetic, in one place: every random stream (IK restarts, planner samplers, batch items,
// label seeds) is derived with these, so the same inputs and seed give the same labels whatever the thread count.
#pragma once

#include <cstdint>
#include <random>

namespace mofeas::common {

/// The golden-ratio increment of splitmix64 (Steele, Lea and Flood, 2014).
constexpr std::uint64_t kGoldenGamma = 0x9E3779B97F4A7C15ull;

/// One splitmix64 step: the finaliser applied to `z + kGoldenGamma`.
inline std::uint64_t splitmix64(std::uint64_t z) {
  z += kGoldenGamma;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

/// Seed of the independent stream `stream` of one seed (a grasp's IK candidates, its planner, ...).
inline std::uint64_t sub_seed(std::uint64_t seed, std::uint64_t stream) {
  return splitmix64(seed ^ splitmix64(stream));
}

/// Seed of item `index` of a batch under `seed` (item 0 is splitmix64(seed)).
inline std::uint64_t item_seed(std::uint64_t seed, std::uint64_t index) {
  return splitmix64(seed + kGoldenGamma * index);
}

/// A 64 -> 32 bit fold of splitmix64(seed), for generators seeded with 32 bits (OMPL's), so seeds differing
/// only in their high bits still give different streams.
inline std::uint32_t fold_seed32(std::uint64_t seed) {
  const std::uint64_t z = splitmix64(seed);
  return static_cast<std::uint32_t>((z ^ (z >> 32)) & 0xFFFFFFFFull);
}

/// The uniform double in [0, 1) made of the top 53 bits of `bits`.
inline double unit_uniform(std::uint64_t bits) { return static_cast<double>(bits >> 11) * 0x1.0p-53; }

/// The next uniform double in [0, 1) of `rng`.
inline double unit_uniform(std::mt19937_64& rng) { return unit_uniform(rng()); }

}  // namespace mofeas::common
