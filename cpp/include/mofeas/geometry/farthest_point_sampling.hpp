// SPDX-License-Identifier: Apache-2.0
// Farthest-point sampling, exactly as the exported models' TorchScript `farthest_point_sample` computes it.
#pragma once

#include <cstdint>
#include <vector>

namespace mofeas::geometry {

/// Deterministic farthest-point sampling of `n` points (`xyz`: row-major `[n, 3]` float32): `k` indices.
///
/// The result is index for index the one of `mofeas.models.preprocess.descriptors.farthest_point_sample`: start at
/// index 0; each step takes the point farthest from the chosen set (squared distances in float32, summed
/// x + y + z, as the TorchScript does), lowest index on ties; with `n < k` the `n` indices repeat
/// cyclically. That one runs `k` interpreted steps over all `n` points; this one keeps the points in
/// spatial blocks (kd-tree leaves) and skips each block that the new point provably cannot change (its
/// box lies farther from the new point than the block's largest distance, with a rounding margin), so the
/// distances it does update are computed with the same float operations and the choice is the same.
///
/// Throws `InvalidInput` for `n == 0`, `k < 0` or a non-finite coordinate (naming its row). Thread-safe
/// (no shared state).
std::vector<std::int64_t> farthest_point_sample(const float* xyz, std::int64_t n, std::int64_t k);

}  // namespace mofeas::geometry
