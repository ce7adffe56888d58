// SPDX-License-Identifier: Apache-2.0
// Between a shard (io) and the labeller: its scenes as labeller input with every grasp's seed, and the
// labels back as the label file's columns. mofeas-label, the cascade and the bindings share these.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "mofeas/io/shard_io.hpp"
#include "mofeas/labelling/labeller.hpp"

namespace mofeas::labelling {

/// A shard scene (io::read_shard) as the labeller's and the cascade's input (table frame).
SceneInput scene_input(const io::ShardScene& scene);

/// The seeds of a scene's `grasp_count` grasps: grasp_seed(run_seed, shard_name, scene_key, g).
std::vector<std::uint64_t> scene_seeds(std::uint64_t run_seed, const std::string& shard_name,
                                       const std::string& scene_key, std::size_t grasp_count);

/// A whole shard as labeller input: one SceneInput and one seed list per scene, in the shard's scene order.
struct ShardInput {
  std::vector<SceneInput> scenes;
  std::vector<std::vector<std::uint64_t>> seeds;
};
ShardInput shard_input(const io::Shard& shard, std::uint64_t run_seed);

/// The labels of a shard's scenes (`labels[s]`: scene s's grasps, shard order) as the columns io writes:
/// verdicts, causes, timings and, with `keep_trajectory`, the joint paths. Throws InvalidInput when the
/// counts differ from the shard's.
std::vector<io::SceneLabels> scene_labels(const io::Shard& shard, const std::vector<std::vector<GraspLabel>>& labels,
                                          bool keep_trajectory);

}  // namespace mofeas::labelling
