// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace mofeas::io {

/// The shard schema's value ranges (docs/shard-format.md). One home: the C++ reader checks them, and the
/// Python package's `mofeas.io.validate_scene` calls the same check through the bindings.
inline constexpr int kMaxObjectId = 87;       ///< Object ids 0..87 (GraspNet-1Billion's 88 models).
inline constexpr int kFixtureIdBegin = 1000;  ///< Fixture j of the truth group has id 1000 + j (j >= 1).
inline constexpr int kMaxFixtureId = 1999;
inline constexpr std::uint8_t kSegTable = 0, kSegObject = 1, kSegFixture = 2;
inline constexpr double kMaxOpeningM = 0.08;  ///< The Panda's largest finger opening.
inline constexpr double kMaxScore = 1.1;
inline constexpr std::size_t kMaxDatasetElements = 50000000;  ///< More is "implausibly large".
/// A label file's code ranges: failure_stage in [0, kFailureStageCount), cause_class in [0, kCauseClassCount).
/// The codes are labelling::FailureStage and labelling::Cause; labeller.hpp checks the counts at compile time
/// (io sits below labelling, so the reader cannot name the enums).
inline constexpr int kFailureStageCount = 6;
inline constexpr int kCauseClassCount = 9;

/// What made a synthetic scene (`/scenes/<key>/truth`, schema 2): objects and fixtures.
struct SceneTruth {
  std::vector<std::int32_t> object_ids;    ///< [O]
  std::vector<std::int32_t> mesh_ids;      ///< [O]
  std::vector<double> scales;              ///< [O, 3] row-major
  std::vector<double> poses;               ///< [O, 4, 4] row-major
  std::vector<std::string> fixture_kinds;  ///< [F] (fixture 0 is the table)
  std::vector<double> fixture_poses;       ///< [F, 4, 4]
  std::vector<double> fixture_extents;     ///< [F, 3]
  /// The shapes as stored (the validator checks them against O and F).
  std::vector<std::size_t> object_ids_shape, mesh_ids_shape, scales_shape, poses_shape, fixture_kinds_shape,
      fixture_poses_shape, fixture_extents_shape;
};

/// A scene's arrays as stored, with their shapes, before any check: what validate_scene judges.
struct SceneArrays {
  std::vector<float> points;                   ///< [P, 3] float32
  std::vector<std::int32_t> object_ids;        ///< [P]
  std::vector<std::uint8_t> segmentation;      ///< [P]
  std::vector<double> robot_base_pose;         ///< [4, 4] row-major
  std::vector<double> table_plane;             ///< [4]
  std::vector<float> grasps;                   ///< [G, 17]
  std::vector<std::int32_t> grasp_object_ids;  ///< [G]
  std::vector<std::size_t> points_shape, object_ids_shape, segmentation_shape, robot_base_pose_shape, table_plane_shape,
      grasps_shape, grasp_object_ids_shape;
  std::optional<SceneTruth> truth;
};

/// Checks one scene against the shard schema: shapes that agree, finite values, object ids in [-1, 87] or
/// a fixture id the truth group names, segmentation equal to what the ids imply (0 table, 1 object,
/// 2 fixture), a proper rigid base pose, a unit table normal, grasp rows (object id, score, width,
/// rotation) in range, and the truth group (validate_truth). Throws mofeas::InvalidInput whose message
/// starts with `where` + "/<dataset>" and names the offending value.
void validate_scene(const SceneArrays& scene, const std::string& where);

/// Checks a truth group: agreeing shapes, finite values, ids in [0, 87], positive scales and extents,
/// proper rigid poses, non-empty fixture names and, with `scene`, that every object id the scene's
/// points and grasps use is one of the truth's objects. Throws mofeas::InvalidInput like validate_scene.
void validate_truth(const SceneTruth& truth, const std::string& where, const SceneArrays* scene = nullptr);

/// Python-style text for messages (the same text whichever language reports the error): shortest
/// round-trip floats with a ".0" where Python writes one, tuples "(5, 3)", "(5,)".
std::string py_float(double value);
std::string py_float32(float value);
std::string py_shape(const std::vector<std::size_t>& shape);
/// Python's repr of a str ('...') or of bytes (b'...'): quotes, backslashes and non-printable bytes escaped.
std::string py_repr(const std::string& text, bool as_bytes = false);

}  // namespace mofeas::io
