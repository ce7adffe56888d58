// SPDX-License-Identifier: Apache-2.0
#include "mofeas/labelling/shard_input.hpp"

#include <cmath>

#include "mofeas/common/error.hpp"

namespace mofeas::labelling {

SceneInput scene_input(const io::ShardScene& scene) {
  SceneInput input;
  input.points = scene.points.cast<double>();
  input.base_pose.matrix() = scene.robot_base_pose;
  input.table_plane = scene.table_plane;
  input.object_ids.assign(scene.object_ids.begin(), scene.object_ids.end());
  for (Eigen::Index g = 0; g < scene.grasps.rows(); ++g)
    input.grasps.push_back(Grasp::from_row(scene.grasps.row(g).data()));
  return input;
}

std::vector<std::uint64_t> scene_seeds(std::uint64_t run_seed, const std::string& shard_name,
                                       const std::string& scene_key, std::size_t grasp_count) {
  std::vector<std::uint64_t> seeds(grasp_count);
  for (std::size_t g = 0; g < grasp_count; ++g) seeds[g] = grasp_seed(run_seed, shard_name, scene_key, g);
  return seeds;
}

ShardInput shard_input(const io::Shard& shard, std::uint64_t run_seed) {
  ShardInput out;
  out.scenes.reserve(shard.scenes.size());
  out.seeds.reserve(shard.scenes.size());
  for (const io::ShardScene& s : shard.scenes) {
    out.scenes.push_back(scene_input(s));
    out.seeds.push_back(scene_seeds(run_seed, shard.name, s.key, static_cast<std::size_t>(s.grasps.rows())));
  }
  return out;
}

std::vector<io::SceneLabels> scene_labels(const io::Shard& shard, const std::vector<std::vector<GraspLabel>>& labels,
                                          bool keep_trajectory) {
  if (labels.size() != shard.scenes.size())
    throw InvalidInput("scene_labels: " + std::to_string(labels.size()) + " label lists for " +
                       std::to_string(shard.scenes.size()) + " scenes of " + shard.name);
  std::vector<io::SceneLabels> out(shard.scenes.size());
  for (std::size_t s = 0; s < shard.scenes.size(); ++s) {
    if (labels[s].size() != static_cast<std::size_t>(shard.scenes[s].grasps.rows()))
      throw InvalidInput("scene_labels: scene " + shard.scenes[s].key + " of " + shard.name + " has " +
                         std::to_string(shard.scenes[s].grasps.rows()) + " grasps but " +
                         std::to_string(labels[s].size()) + " labels");
    io::SceneLabels& o = out[s];
    o.key = shard.scenes[s].key;
    if (keep_trajectory) o.trajectory_offsets.push_back(0);
    for (const GraspLabel& l : labels[s]) {
      o.feasible.push_back(l.feasible ? 1 : 0);
      o.failure_stage.push_back(static_cast<std::uint8_t>(l.failure_stage));
      o.iterations.push_back(l.iterations);
      o.seed.push_back(l.seed);
      o.cause_class.push_back(static_cast<std::uint8_t>(l.cause));
      o.cause_link.push_back(static_cast<std::int16_t>(l.cause_link));
      o.cause_object.push_back(l.cause_object);
      o.cause_step.push_back(static_cast<std::int16_t>(l.cause_step));
      for (int j = 0; j < 7; ++j)
        o.cause_q.push_back(l.cause_q.size() == 7 ? static_cast<float>(l.cause_q[j]) : std::nanf(""));
      o.stage_seconds.insert(o.stage_seconds.end(), l.stage_seconds.begin(), l.stage_seconds.end());
      if (keep_trajectory) {
        for (const Eigen::VectorXd& q : l.trajectory)
          for (int j = 0; j < q.size(); ++j) o.trajectory.push_back(static_cast<float>(q[j]));
        o.trajectory_offsets.push_back(o.trajectory_offsets.back() + static_cast<std::int64_t>(l.trajectory.size()));
      }
    }
  }
  return out;
}

}  // namespace mofeas::labelling
