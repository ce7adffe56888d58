// SPDX-License-Identifier: Apache-2.0
#include "mofeas/labelling/batch.hpp"

#include <atomic>
#include <mutex>

#include "mofeas/common/error.hpp"
#include "mofeas/common/worker_pool.hpp"

namespace mofeas::labelling {

std::vector<std::vector<GraspLabel>> label_batch(std::shared_ptr<const collision::RobotGeometry> geometry,
                                                 const std::vector<SceneInput>& scenes,
                                                 const std::vector<std::vector<std::uint64_t>>& seeds,
                                                 const LabelSettings& settings, int threads,
                                                 const BatchControl& control, std::size_t* unfinished) {
  settings.validate();
  if (!geometry) throw InvalidInput("label_batch: robot geometry is null");
  if (seeds.size() != scenes.size()) throw InvalidInput("label_batch: one seed list per scene is required");
  std::vector<std::pair<std::size_t, std::size_t>> tasks;
  std::vector<std::vector<GraspLabel>> labels(scenes.size());
  for (std::size_t s = 0; s < scenes.size(); ++s) {
    if (seeds[s].size() != scenes[s].grasps.size())
      throw InvalidInput("label_batch: scene " + std::to_string(s) + " has " + std::to_string(scenes[s].grasps.size()) +
                         " grasps but " + std::to_string(seeds[s].size()) + " seeds");
    labels[s].resize(scenes[s].grasps.size());
    for (std::size_t g = 0; g < scenes[s].grasps.size(); ++g) tasks.emplace_back(s, g);
  }
  // Obstacle scenes are built on first use and dropped once their last grasp is labelled: tasks run
  // in scene order, so only about `threads` scenes (octree + distance field) are alive at a time.
  struct LazyScene {
    std::mutex mutex;
    std::shared_ptr<const Obstacles> scene;
    std::atomic<std::size_t> remaining{0};
  };
  std::vector<LazyScene> obstacle(scenes.size());
  for (std::size_t s = 0; s < scenes.size(); ++s) obstacle[s].remaining = scenes[s].grasps.size();
  auto acquire = [&](std::size_t s) {
    std::lock_guard<std::mutex> lock(obstacle[s].mutex);
    if (!obstacle[s].scene) obstacle[s].scene = build_obstacles(scenes[s], settings);
    return obstacle[s].scene;
  };
  auto release_one = [&](std::size_t s) {
    if (obstacle[s].remaining.fetch_sub(1) == 1) {
      std::lock_guard<std::mutex> lock(obstacle[s].mutex);
      obstacle[s].scene.reset();
    }
  };

  std::atomic<std::size_t> skipped{0};
  collision::CheckerSettings checker_settings;
  checker_settings.self_collision = settings.self_collision;
  checker_settings.leaf_test = settings.leaf_test;

  common::run_pool(tasks.size(), threads, [&](common::TaskQueue& queue) {
    // Aliasing pointer: the model lives as long as the geometry that holds it.
    Labeller labeller(std::shared_ptr<const robot::RobotModel>(geometry, &geometry->model()), settings);
    std::unique_ptr<CheckerValidity> validity;
    std::size_t current_scene = static_cast<std::size_t>(-1);
    std::size_t i = 0;
    while (queue.take(&i)) {
      const auto [s, g] = tasks[i];
      if (control.stop && control.stop->load()) {
        skipped.fetch_add(1);
        release_one(s);
        continue;
      }
      if (!validity) {
        validity = std::make_unique<CheckerValidity>(geometry, acquire(s), checker_settings);
      } else if (s != current_scene) {
        validity->set_obstacles(acquire(s));
      }
      current_scene = s;
      labels[s][g] = labeller.label(scenes[s].grasps[g], scenes[s].base_pose, *validity, seeds[s][g], control.stop);
      release_one(s);
      if (labels[s][g].abandoned) {  // stopped mid-grasp: no verdict, the shard stays unfinished
        skipped.fetch_add(1);
        continue;
      }
      if (control.done) control.done->fetch_add(1);
    }
  });
  if (unfinished) *unfinished = skipped.load();
  return labels;
}

std::vector<CheapChecks> cheap_checks_scene(std::shared_ptr<const collision::RobotGeometry> geometry,
                                            const SceneInput& scene, const std::vector<std::uint64_t>& seeds,
                                            const LabelSettings& settings) {
  settings.validate();
  if (!geometry) throw InvalidInput("cheap_checks_scene: robot geometry is null");
  if (seeds.size() != scene.grasps.size())
    throw InvalidInput("cheap_checks_scene: " + std::to_string(scene.grasps.size()) + " grasps but " +
                       std::to_string(seeds.size()) + " seeds");
  collision::CheckerSettings checker_settings;
  checker_settings.self_collision = settings.self_collision;
  checker_settings.leaf_test = settings.leaf_test;
  CheckerValidity validity(geometry, build_obstacles(scene, settings), checker_settings);
  Labeller labeller(std::shared_ptr<const robot::RobotModel>(geometry, &geometry->model()), settings);
  std::vector<CheapChecks> checks(scene.grasps.size());
  for (std::size_t i = 0; i < checks.size(); ++i)
    checks[i] = labeller.cheap_checks(scene.grasps[i], scene.base_pose, validity, seeds[i]);
  return checks;
}

}  // namespace mofeas::labelling
