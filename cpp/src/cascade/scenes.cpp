// SPDX-License-Identifier: Apache-2.0
// Cascade::verify_scenes: a shard's scenes through the cascade on a worker pool.
#include <cmath>
#include <mutex>

#include "mofeas/cascade/cascade.hpp"
#include "mofeas/common/error.hpp"
#include "mofeas/common/worker_pool.hpp"

namespace mofeas::cascade {

ScenesResult Cascade::verify_scenes(const labelling::ShardInput& input, int k, int threads,
                                    const labelling::BatchControl& control) const {
  const std::vector<labelling::SceneInput>& scenes = input.scenes;
  if (input.seeds.size() != scenes.size()) throw InvalidInput("verify_scenes: one seed list per scene is required");
  for (std::size_t s = 0; s < scenes.size(); ++s)
    if (input.seeds[s].size() != scenes[s].grasps.size())
      throw InvalidInput("verify_scenes: scene " + std::to_string(s) + " has " +
                         std::to_string(scenes[s].grasps.size()) + " grasps but " +
                         std::to_string(input.seeds[s].size()) + " seeds");
  const double max_opening_m = robot_->model().max_opening();
  ScenesResult result;
  result.labels.assign(scenes.size(), {});
  result.columns.assign(scenes.size(), {});
  std::vector<std::string> warnings(scenes.size());
  std::vector<CascadeStats> stats(scenes.size());
  std::vector<char> unfinished(scenes.size(), 0);
  auto stopped = [&] { return control.stop && control.stop->load(); };

  common::run_pool(scenes.size(), threads, [&](common::TaskQueue& queue) {
    std::size_t s = 0;
    while (queue.take(&s)) {
      const labelling::SceneInput& scene = scenes[s];
      const std::size_t g = scene.grasps.size();
      if (stopped()) {
        unfinished[s] = 1;
        continue;
      }
      std::vector<labelling::GraspLabel> out(g);
      io::CascadeColumns col{std::vector<float>(g, std::nanf("")), std::vector<std::uint8_t>(g, 0),
                             std::vector<std::int32_t>(g, -1)};
      labelling::SceneInput valid = scene;
      valid.grasps.clear();
      std::vector<std::size_t> index;
      std::vector<std::uint64_t> valid_seeds;
      for (std::size_t i = 0; i < g; ++i) {
        out[i].seed = input.seeds[s][i];
        out[i].message = scene.grasps[i].validation_error(max_opening_m);
        if (!out[i].message.empty()) {
          col.verified[i] = 1;  // the labeller's verdict without a plan: invalid input
          continue;
        }
        out[i].failure_stage = labelling::FailureStage::kNone;  // no verdict unless verified below
        index.push_back(i);
        valid.grasps.push_back(scene.grasps[i]);
        valid_seeds.push_back(input.seeds[s][i]);
      }
      CascadeResult r;
      if (!valid.grasps.empty()) {
        try {
          r = find_feasible(valid, k, &valid_seeds, control.stop);
        } catch (const InvalidInput& e) {
          warnings[s] = "scene " + std::to_string(s) + ": cannot score (" + e.what() + "); left unverified";
        }
      }
      if (r.stopped) {  // a signal abandoned a grasp mid-verification: the scene has no complete result
        unfinished[s] = 1;
        continue;
      }
      for (std::size_t j = 0; j < r.logits.size(); ++j) col.logit[index[j]] = r.logits[j];
      for (std::size_t c = 0; c < r.calls.size(); ++c) {
        const std::size_t i = index[r.calls[c].grasp_index];
        out[i] = r.calls[c].label;
        col.verified[i] = 1;
        col.rank[i] = static_cast<std::int32_t>(c);
      }
      result.labels[s] = std::move(out);
      result.columns[s] = std::move(col);
      stats[s] = r.stats;
      if (control.done) control.done->fetch_add(g);
    }
  });
  // Summed in scene order, so the totals do not depend on which worker finished first.
  for (std::size_t s = 0; s < scenes.size(); ++s) {
    result.unfinished += unfinished[s];
    result.stats.candidates += stats[s].candidates;
    result.stats.candidates_dropped += stats[s].candidates_dropped;
    result.stats.planner_calls += stats[s].planner_calls;
    result.stats.feasible_found += stats[s].feasible_found;
    result.stats.classifier_seconds += stats[s].classifier_seconds;
    result.stats.planner_seconds += stats[s].planner_seconds;
    result.stats.total_seconds += stats[s].total_seconds;
    if (!warnings[s].empty()) {
      ++result.scenes_unscored;
      result.warnings.push_back(warnings[s]);
    }
  }
  return result;
}

}  // namespace mofeas::cascade
