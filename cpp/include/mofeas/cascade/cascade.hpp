// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <Eigen/Dense>
#include <atomic>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "mofeas/collision/checker.hpp"
#include "mofeas/io/shard_io.hpp"
#include "mofeas/labelling/batch.hpp"
#include "mofeas/labelling/labeller.hpp"
#include "mofeas/labelling/shard_input.hpp"
#include "mofeas/robot/assets.hpp"

namespace mofeas::cascade {

/// How the classifier's scores steer the planner (the paper's Appendix "Planner Integration").
enum class Mode {
  kPrefilter,  ///< Drop candidates with logit < tau; verify the rest in input order.
  kRank,       ///< Verify every candidate in decreasing score order.
  kBoth,       ///< Drop below tau, verify the survivors in decreasing score order.
};
std::string to_string(Mode mode);
/// "prefilter", "rank" or "both"; throws mofeas::InvalidInput otherwise.
Mode parse_mode(const std::string& name);

/// The input spec every loadable model file must carry (INPUT_SPEC of mofeas.models.export, as JSON).
std::string expected_input_spec_json();

/// The export metadata of a model file (`_extra_files["mofeas.json"]`, docs/models.md).
struct ModelInfo {
  std::string path;
  std::string family;  ///< nnet, conv3d or ptx.
  int descriptor_version = 0;
  double threshold = 0.0;        ///< The frozen logit threshold (balanced accuracy on validation scenes).
  std::string canonicalization;  ///< none or target_azimuth.
  std::string training_data_hash;
  std::string torch_version;
  std::string mofeas_version;
  bool amortized = false;  ///< The module has encode_scene/score_encoded (scene encoded once).
  /// The module also has sample_points/encode_scene_indexed: score_scene() samples the cloud once per
  /// scene and shares it across target objects (FPS does not depend on the target).
  bool shared_sampling = false;
  /// The points the model's farthest-point sampling picks (0: the family reads no sampled cloud). With
  /// shared_sampling the cascade samples them itself (mofeas::geometry::farthest_point_sample: the module's
  /// own sample_points, index for index, in a fraction of the time) and passes them to encode_scene_indexed.
  int sample_points = 0;
  std::string metadata_json;  ///< The raw metadata.
};

/// Cascade knobs. The same names are used by the Python binding and the CLI flags.
struct CascadeSettings {
  Mode mode = Mode::kBoth;
  /// Pre-filter threshold tau on the logit; unset = the model's frozen threshold.
  std::optional<double> threshold;
  int batch_size = 64;  ///< Grasps per classifier call.
  /// Encode each scene once and score grasp batches against it (if the model supports it).
  bool amortize_scene = true;
  /// With amortize_scene, run the model's farthest-point sampling natively (ModelInfo::sample_points; the
  /// same indices as the module's own sample_points, ~14x faster); false calls the module's TorchScript.
  bool native_sampling = true;
  /// Refuse a model of another family (nnet, conv3d, ptx); empty = any family.
  std::string expected_family;
  /// Verify with the labeller's four stages (LabelSettings.keep_trajectory is forced on).
  labelling::LabelSettings label;
  std::uint64_t seed = 0;  ///< Run seed for the per-grasp planner seeds (labelling::grasp_seed).

  /// Valid ranges: batch_size in [1, kMaxBatchSize], a finite threshold, a known family, and the label
  /// settings' own (LabelSettings::validate). Throws mofeas::InvalidInput naming the first bad field.
  /// Cascade::load, the bindings and mofeas-label --cascade call it.
  void validate() const;
  static constexpr int kMaxBatchSize = 65536;
};

/// One scene as the classifier sees it: robot base frame, one target object.
struct ClassifierScene {
  Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor> points;  ///< [N, 3], base frame, metres.
  std::vector<std::int64_t> segmentation;                           ///< [N]: 0 table, 1 target, 2 distractor.

  /// The classifier's view of a shard scene (table frame) for target `object_id`: points mapped by
  /// inv(base_pose); object id -1 -> table, == object_id -> target, else distractor.
  static ClassifierScene from_scene_input(const labelling::SceneInput& scene, int object_id);
};

/// Grasps [B, 17] (GraspNet layout), row-major floats.
using GraspRows = Eigen::Matrix<float, Eigen::Dynamic, 17, Eigen::RowMajor>;
/// Grasps of a shard scene (table frame) mapped into the robot base frame.
GraspRows grasps_to_base(const std::vector<labelling::Grasp>& grasps, const Eigen::Isometry3d& base_pose);

/// One planner call made by find_feasible, in the order it was made.
struct PlannerCall {
  std::size_t grasp_index = 0;  ///< Index into the scene's grasps.
  float logit = 0.0f;
  labelling::GraspLabel label;  ///< The verdict; trajectory filled when feasible.
};

/// What find_feasible spent.
struct CascadeStats {
  std::size_t candidates = 0;          ///< Grasps given.
  std::size_t candidates_dropped = 0;  ///< Below tau (prefilter / both).
  std::size_t planner_calls = 0;
  std::size_t feasible_found = 0;
  double classifier_seconds = 0.0;  ///< Scoring, preprocessing included.
  double planner_seconds = 0.0;     ///< The labeller's four stages over all planner calls.
  double total_seconds = 0.0;       ///< Wall clock of the whole call (scene building included).
};

/// The result of find_feasible.
struct CascadeResult {
  std::vector<float> logits;          ///< One per input grasp.
  std::vector<std::size_t> order;     ///< The retained candidates, in verification order.
  std::vector<PlannerCall> calls;     ///< Planner calls made (a prefix of `order`).
  std::vector<std::size_t> feasible;  ///< Indices into `calls` of the verified feasible grasps.
  CascadeStats stats;
  /// The caller's stop flag ended verification mid-way: `calls` holds the verdicts made before it (the
  /// grasp in flight is dropped), so the result is incomplete.
  bool stopped = false;
};

/// The result of Cascade::verify_scenes: one scene batch (a shard) through the cascade.
struct ScenesResult {
  /// [scene][grasp]: the verdicts of the verified grasps, kInvalidInput (with its message) for grasps that fail
  /// validation, failure_stage kNone for grasps never verified.
  std::vector<std::vector<labelling::GraspLabel>> labels;
  std::vector<io::CascadeColumns> columns;  ///< Per scene: logit (NaN unscored), verified, rank (-1 none).
  CascadeStats stats;                       ///< Summed over the scenes.
  std::size_t scenes_unscored = 0;          ///< Scenes whose grasps could not be scored (left unverified).
  std::vector<std::string> warnings;        ///< One per unscored scene, naming it and why.
  /// Scenes a stop left without a complete result: a caller must not write the batch when this is non-zero.
  std::size_t unfinished = 0;
};

/// A TorchScript GraspFC classifier (exported by `mofeas export`) composed with the labeller as the
/// verifying planner.
///
/// Thread safety: a loaded Cascade is immutable. score(), score_scene() and find_feasible() may be
/// called concurrently from several threads on one Cascade (TorchScript inference is re-entrant; each
/// find_feasible call builds its own Labeller and collision checker). torch's intra-op thread pool is
/// process-wide: set it with set_torch_threads() before concurrent use, not during.
class Cascade {
 public:
  /// Loads and checks a model file. Throws mofeas::FileError for a missing, truncated or
  /// non-TorchScript file, a file without mofeas metadata, another format, descriptor version or
  /// input spec, or an unknown family. `robot` defaults to the shipped Panda.
  /// `asset_dir` (the folder holding panda_description/, robot::asset_dir's meaning) is used when `robot` is
  /// null; its default is the installed package's, so an application linked against it finds the Panda.
  static Cascade load(const std::string& path, CascadeSettings settings = {},
                      std::shared_ptr<const collision::RobotGeometry> robot = nullptr,
                      const std::string& asset_dir = MOFEAS_PACKAGE_ASSET_DIR);

  /// Logits [B] of grasps (base frame) in one scene. Scored in batches of settings.batch_size, the
  /// scene encoded once when amortized. Throws mofeas::InvalidInput for an empty cloud, bad
  /// segmentation, no target points, NaN/Inf or non-rotation grasps (the message names the value).
  std::vector<float> score(const ClassifierScene& scene, const GraspRows& grasps) const;
  /// Logits of every grasp of a shard scene (table frame), grouped by target object internally; the
  /// point sampling runs once per scene when the model supports it (ModelInfo::shared_sampling).
  std::vector<float> score_scene(const labelling::SceneInput& scene) const;

  /// Scores the scene's grasps, orders/filters them by `settings().mode`, then verifies candidates
  /// with the labeller's four stages in that order until `k` are feasible (k <= 0: verify all retained).
  /// `seeds` (one per grasp) default to labelling::grasp_seed(settings.seed, "", "", index). `stop`
  /// (optional) abandons the grasp in flight within milliseconds and ends the call (CascadeResult::stopped).
  CascadeResult find_feasible(const labelling::SceneInput& scene, int k,
                              const std::vector<std::uint64_t>* seeds = nullptr,
                              const std::atomic<bool>* stop = nullptr) const;

  /// find_feasible over every scene of `input` (a shard: labelling::shard_input) on `threads` workers, the
  /// per-grasp seeds taken from `input.seeds`. Grasps that fail validation are labelled kInvalidInput without
  /// scoring. `control.stop` is checked between scenes and inside verification; `control.done` counts the
  /// grasps of finished scenes. Deterministic whatever the thread count. Throws ResourceError if a worker
  /// thread cannot start.
  ScenesResult verify_scenes(const labelling::ShardInput& input, int k, int threads,
                             const labelling::BatchControl& control = {}) const;

  /// The verification order for given logits under the settings' mode and threshold (InvalidInput for a
  /// NaN logit; +-inf sort as the extremes).
  std::vector<std::size_t> candidate_order(const std::vector<float>& logits) const;

  const ModelInfo& info() const { return *info_; }
  const CascadeSettings& settings() const { return settings_; }
  /// The threshold tau in use (settings.threshold or the model's).
  double threshold() const;

  /// torch's intra-op threads (process-wide).
  static void set_torch_threads(int threads);

  Cascade(Cascade&&) noexcept;
  Cascade& operator=(Cascade&&) noexcept;
  ~Cascade();

 private:
  struct Impl;
  Cascade(std::shared_ptr<const Impl> impl, std::shared_ptr<const ModelInfo> info, CascadeSettings settings,
          std::shared_ptr<const collision::RobotGeometry> robot);
  /// score() with an optional precomputed point sample (a torch::Tensor of FPS indices, type-erased so
  /// torch stays out of this header).
  std::vector<float> score_sampled(const ClassifierScene& scene, const GraspRows& grasps, const void* sample) const;
  std::shared_ptr<const Impl> impl_;  // torch types stay out of this header
  std::shared_ptr<const ModelInfo> info_;
  CascadeSettings settings_;
  std::shared_ptr<const collision::RobotGeometry> robot_;
};

}  // namespace mofeas::cascade
