// SPDX-License-Identifier: Apache-2.0
// Embedding the mofeas cascade: load an exported classifier, read one scene of a shard, rank and
// pre-filter its candidate grasps and let the labeller verify them until one is feasible.
//
//   embed_cascade MODEL.ts SHARD.h5 [SCENE_INDEX=0] [MODE=both] [K=1]
//
// Prints one JSON line (the same fields as the Python example, tools/examples/embed_cascade.py).
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>

#include "mofeas/cascade/cascade.hpp"
#include "mofeas/io/shard_io.hpp"
#include "mofeas/robot/assets.hpp"

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s MODEL.ts SHARD.h5 [SCENE_INDEX] [MODE] [K]\n", argv[0]);
    return 2;
  }
  try {
    const std::size_t scene_index = argc > 3 ? std::stoul(argv[3]) : 0;
    mofeas::cascade::CascadeSettings settings;
    settings.mode = mofeas::cascade::parse_mode(argc > 4 ? argv[4] : "both");
    const int k = argc > 5 ? std::stoi(argv[5]) : 1;

    // Cascade::load finds the Panda in the installed package by itself (robot::asset_dir()).
    auto cascade = mofeas::cascade::Cascade::load(argv[1], settings);

    const mofeas::io::Shard shard = mofeas::io::read_shard(argv[2]);
    if (scene_index >= shard.scenes.size()) {
      std::fprintf(stderr, "%s has %zu scenes\n", argv[2], shard.scenes.size());
      return 2;
    }
    const auto& scene = shard.scenes[scene_index];
    const mofeas::cascade::CascadeResult r = cascade.find_feasible(mofeas::labelling::scene_input(scene), k);

    long first = r.feasible.empty() ? -1 : static_cast<long>(r.calls[r.feasible.front()].grasp_index);
    std::size_t waypoints = r.feasible.empty() ? 0 : r.calls[r.feasible.front()].label.trajectory.size();
    std::printf(
        "{\"family\": \"%s\", \"mode\": \"%s\", \"scene\": \"%s\", \"candidates\": %zu, \"dropped\": %zu, "
        "\"planner_calls\": %zu, \"feasible_found\": %zu, \"first_feasible_grasp\": %ld, \"waypoints\": %zu, "
        "\"classifier_ms\": %.3f, \"planner_ms\": %.3f}\n",
        cascade.info().family.c_str(), mofeas::cascade::to_string(settings.mode).c_str(), scene.key.c_str(),
        r.stats.candidates, r.stats.candidates_dropped, r.stats.planner_calls, r.stats.feasible_found, first, waypoints,
        1e3 * r.stats.classifier_seconds, 1e3 * r.stats.planner_seconds);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "embed_cascade: %s\n", e.what());
    return 1;
  }
}
