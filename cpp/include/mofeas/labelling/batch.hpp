// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <vector>

#include "mofeas/collision/checker.hpp"
#include "mofeas/labelling/labeller.hpp"

namespace mofeas::labelling {

/// Controls for a long batch: a stop flag (checked between grasps: grasps in flight finish) and a
/// progress counter of grasps done. Both optional.
struct BatchControl {
  const std::atomic<bool>* stop = nullptr;
  std::atomic<std::size_t>* done = nullptr;
};

/// Labels every grasp of `scenes` on `threads` worker threads (0: hardware concurrency), each with its
/// own Labeller and collision checker; each scene's obstacle Scene is built once and shared read-only.
/// `seeds[s][g]` is grasp g of scene s's seed. The result is independent of the thread count.
/// A stop (control.stop) ends the batch within milliseconds: grasps in flight are abandoned mid-stage
/// (GraspLabel::abandoned) and the rest are not started. Those keep no verdict and are counted in
/// `*unfinished` if given; a caller must not write a shard with unfinished grasps.
std::vector<std::vector<GraspLabel>> label_batch(std::shared_ptr<const collision::RobotGeometry> geometry,
                                                 const std::vector<SceneInput>& scenes,
                                                 const std::vector<std::vector<std::uint64_t>>& seeds,
                                                 const LabelSettings& settings, int threads,
                                                 const BatchControl& control = {}, std::size_t* unfinished = nullptr);

/// The non-learned baseline's checks (Labeller::cheap_checks) of every grasp of one scene, `seeds[g]` being
/// grasp g's seed: one Labeller and collision checker, no planning.
std::vector<CheapChecks> cheap_checks_scene(std::shared_ptr<const collision::RobotGeometry> geometry,
                                            const SceneInput& scene, const std::vector<std::uint64_t>& seeds,
                                            const LabelSettings& settings);

}  // namespace mofeas::labelling
