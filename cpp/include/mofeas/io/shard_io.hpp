// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <string>
#include <vector>

namespace mofeas::io {

/// Sets HDF5 up for this library (errors silenced, no clean-up at exit, which crashes on a file a full
/// disk left half-closed). Called by every reader and writer; a program should call it before any other
/// HDF5 use, because the exit setting only takes effect before the library starts.
void prepare_hdf5();

using FloatPoints = Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>;
using GraspRows = Eigen::Matrix<float, Eigen::Dynamic, 17, Eigen::RowMajor>;

/// One `/scenes/<key>` group of a shard (docs/shard-format.md, schema v1). Table frame.
struct ShardScene {
  std::string key;
  std::int64_t scene_id = 0;
  std::string camera;
  std::int64_t frame = 0;
  FloatPoints points;                                             ///< [P, 3]
  std::vector<std::int32_t> object_ids;                           ///< [P]
  std::vector<std::uint8_t> segmentation;                         ///< [P]
  Eigen::Matrix4d robot_base_pose = Eigen::Matrix4d::Identity();  ///< T_table_base
  Eigen::Vector4d table_plane = Eigen::Vector4d(0, 0, 1, 0);
  GraspRows grasps;                            ///< [G, 17]
  std::vector<std::int32_t> grasp_object_ids;  ///< [G]
};

struct Shard {
  std::string path;
  std::string name;  ///< File name (no directory): the key of the shard in label files and seeds.
  std::int64_t schema_version = 1;
  std::string split, source, generator;
  std::vector<ShardScene> scenes;  ///< Sorted by key.
  std::size_t grasp_count() const;
};

/// Reads and validates a whole shard: the schema's one check (docs/shard-format.md), which mofeas.io's
/// Python readers call too (`_core.check_shard`), so both refuse the same files with the same messages.
/// Throws mofeas::FileError naming the file and the object or attribute on a missing/unreadable file,
/// truncation, a wrong `format`/`schema_version`, a missing attribute or dataset, a dtype other than the
/// schema's (exactly), a wrong rank or shape, a size the file cannot hold or data never written (checked
/// before anything is allocated), and every value check of io::validate_scene (truth group included).
/// Not thread-safe (HDF5): call from one thread.
Shard read_shard(const std::string& path);
/// The same, reading only the scene `*only_key` (all scenes if null); FileError if there is no such scene.
Shard read_shard(const std::string& path, const std::string* only_key);

/// Writes a shard (atomically, time tracking off). The Python writer (h5py) is the main producer; this
/// one serves tests and tools. Throws FileError.
void write_shard(const std::string& path, const Shard& shard);

/// Lower-case hex SHA-256 of a file's bytes. Throws mofeas::FileError if unreadable.
std::string sha256_file(const std::string& path);
/// Lower-case hex SHA-256 of `size` bytes at `data`.
std::string sha256_bytes(const void* data, std::size_t size);

/// The labels of one scene, one row per grasp in shard order.
struct SceneLabels {
  std::string key;
  std::vector<std::uint8_t> feasible;
  std::vector<std::uint8_t> failure_stage;
  std::vector<std::int32_t> iterations;
  std::vector<std::uint64_t> seed;
  std::vector<std::int64_t> trajectory_offsets;  ///< [G + 1] when trajectories are kept, else empty.
  std::vector<float> trajectory;                 ///< [T * 7] row-major.
  std::vector<double> stage_seconds;             ///< [G * 4] (timings file only).
  /// The deciding causes (label files, schema 2; empty when read from a schema-1 file): cause class
  /// (labelling::Cause), robot link (index into LabelHeader::link_names, -1 none), obstacle object id
  /// (-1 none), approach step (-1 none) and the configuration ([G * 7] row-major, NaN rows where none).
  std::vector<std::uint8_t> cause_class;
  std::vector<std::int16_t> cause_link;
  std::vector<std::int32_t> cause_object;
  std::vector<std::int16_t> cause_step;
  std::vector<float> cause_q;
  std::size_t size() const { return feasible.size(); }
};

/// Root attributes of a label file.
struct LabelHeader {
  std::string shard;  ///< Shard file name.
  std::string shard_sha256;
  std::uint64_t seed = 0;
  std::int64_t max_iterations = 0;
  std::string settings;    ///< JSON of every labeller setting.
  std::string link_names;  ///< Label files: JSON list of the robot's link names (cause_link indexes it).
};

/// Label-file schema version written (2: cause columns); 1 still reads.
constexpr std::int64_t kLabelSchemaVersion = 2;

struct LabelFile {
  LabelHeader header;
  bool complete = false;
  std::vector<SceneLabels> scenes;
};

/// `<out_dir>/<shard stem>.labels.h5` and `.timings.h5`.
std::string label_path(const std::string& out_dir, const std::string& shard_name);
std::string timings_path(const std::string& out_dir, const std::string& shard_name);

/// Writes a label file: to `<path>.tmp-<pid>` first, `complete = 1` last, flushed, fsynced and renamed
/// onto `path`. Object time tracking is off, so equal content gives equal bytes. Throws FileError.
void write_label_file(const std::string& path, const LabelHeader& header, const std::vector<SceneLabels>& scenes);
/// The wall-clock timings (`/scenes/<key>/stage_seconds`, float64 [G, 4]), written the same way.
void write_timings_file(const std::string& path, const LabelHeader& header, const std::vector<SceneLabels>& scenes);

/// Reads a label file. Throws FileError naming the file and field on a malformed one.
LabelFile read_label_file(const std::string& path);

/// True if `path` holds a complete label file for exactly this shard (name, SHA-256, scene keys and
/// grasp counts) and header (seed, max_iterations, settings). Never throws: anything else is false,
/// with the reason in `*why` if given.
bool label_file_matches(const std::string& path, const Shard& shard, const LabelHeader& expected,
                        std::string* why = nullptr);

/// Cascade-only columns of a scene (`mofeas-label --cascade`): the classifier's logit per grasp, whether
/// the planner verified it, and its position in the verification order (-1: not verified).
struct CascadeColumns {
  std::vector<float> logit;
  std::vector<std::uint8_t> verified;
  std::vector<std::int32_t> rank;
};

/// `<out_dir>/<shard stem>.cascade.h5`.
std::string cascade_path(const std::string& out_dir, const std::string& shard_name);
/// Writes a cascade result file (format `mofeas-cascade`, schema 1; docs/shard-format.md): the label
/// columns (rows with verified = 0 carry no verdict: feasible 0, failure_stage 0), stage_seconds, and
/// the cascade columns. Atomic like write_label_file. Throws FileError.
void write_cascade_file(const std::string& path, const LabelHeader& header, const std::vector<SceneLabels>& scenes,
                        const std::vector<CascadeColumns>& cascade);
/// label_file_matches for cascade files (a resumed --cascade run skips shards whose file matches).
bool cascade_file_matches(const std::string& path, const Shard& shard, const LabelHeader& expected,
                          std::string* why = nullptr);

}  // namespace mofeas::io
