// SPDX-License-Identifier: Apache-2.0
// Label, timings and cascade files over HDF5 (docs/shard-format.md): writers, the reader and the resume check.
#include <filesystem>
#include <nlohmann/json.hpp>

#include "hdf5.hpp"
#include "mofeas/common/error.hpp"
#include "mofeas/io/shard_io.hpp"
#include "mofeas/io/shard_schema.hpp"

namespace mofeas::io {

using namespace hdf5;  // NOLINT: this unit is written in terms of the HDF5 helpers
namespace fs = std::filesystem;

namespace {

void check_scene_sizes(const std::string& path, const SceneLabels& s) {
  const std::size_t g = s.feasible.size();
  if (s.failure_stage.size() != g || s.iterations.size() != g || s.seed.size() != g)
    throw FileError(path + ": scene " + s.key + ": label columns differ in length");
  if (!s.trajectory_offsets.empty() && s.trajectory_offsets.size() != g + 1)
    throw FileError(path + ": scene " + s.key + ": trajectory_offsets must have G+1 entries");
}

}  // namespace

std::string label_path(const std::string& out_dir, const std::string& shard_name) {
  return (fs::path(out_dir) / (fs::path(shard_name).stem().string() + ".labels.h5")).string();
}
std::string timings_path(const std::string& out_dir, const std::string& shard_name) {
  return (fs::path(out_dir) / (fs::path(shard_name).stem().string() + ".timings.h5")).string();
}

namespace {

// The label columns of one scene (docs/shard-format.md, label file), shared by label and cascade files.
void write_label_columns(Writer& w, hid_t g, const SceneLabels& s) {
  const hsize_t n = s.size();
  w.dataset(g, "feasible", H5T_STD_U8LE, H5T_NATIVE_UINT8, {n}, s.feasible.data());
  w.dataset(g, "failure_stage", H5T_STD_U8LE, H5T_NATIVE_UINT8, {n}, s.failure_stage.data());
  w.dataset(g, "iterations", H5T_STD_I32LE, H5T_NATIVE_INT32, {n}, s.iterations.data());
  w.dataset(g, "seed", H5T_STD_U64LE, H5T_NATIVE_UINT64, {n}, s.seed.data());
  if (!s.trajectory_offsets.empty()) {
    w.dataset(g, "trajectory_offsets", H5T_STD_I64LE, H5T_NATIVE_INT64, {n + 1}, s.trajectory_offsets.data());
    w.dataset(g, "trajectory", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, {s.trajectory.size() / 7, 7}, s.trajectory.data());
  }
}

}  // namespace

void write_label_file(const std::string& path, const LabelHeader& header, const std::vector<SceneLabels>& scenes) {
  for (const SceneLabels& s : scenes) {
    check_scene_sizes(path, s);
    const std::size_t g = s.size();
    if (s.cause_class.size() != g || s.cause_link.size() != g || s.cause_object.size() != g ||
        s.cause_step.size() != g || s.cause_q.size() != g * 7)
      throw FileError(path + ": scene " + s.key + ": cause columns differ in length from the labels");
  }
  write_atomically(path, [&](Writer& w) {
    w.header(header, "mofeas-labels", kLabelSchemaVersion);
    Handle root = w.group(w.file.get(), "scenes");
    for (const SceneLabels& s : scenes) {
      Handle g = w.group(root.get(), s.key);
      write_label_columns(w, g.get(), s);
      const hsize_t n = s.size();
      w.dataset(g.get(), "cause_class", H5T_STD_U8LE, H5T_NATIVE_UINT8, {n}, s.cause_class.data());
      w.dataset(g.get(), "cause_link", H5T_STD_I16LE, H5T_NATIVE_INT16, {n}, s.cause_link.data());
      w.dataset(g.get(), "cause_object", H5T_STD_I32LE, H5T_NATIVE_INT32, {n}, s.cause_object.data());
      w.dataset(g.get(), "cause_step", H5T_STD_I16LE, H5T_NATIVE_INT16, {n}, s.cause_step.data());
      w.dataset(g.get(), "cause_q", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, {n, 7}, s.cause_q.data());
    }
  });
}

void write_timings_file(const std::string& path, const LabelHeader& header, const std::vector<SceneLabels>& scenes) {
  write_atomically(path, [&](Writer& w) {
    w.header(header, "mofeas-timings");
    Handle root = w.group(w.file.get(), "scenes");
    for (const SceneLabels& s : scenes) {
      if (s.stage_seconds.size() != s.size() * 4) throw FileError(path + ": scene " + s.key + ": stage_seconds size");
      Handle g = w.group(root.get(), s.key);
      w.dataset(g.get(), "stage_seconds", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {s.size(), 4}, s.stage_seconds.data());
    }
  });
}

namespace {
LabelFile read_label_like(const std::string& path, const std::string& expected_format) {
  Context ctx{path};
  Handle file = open_file_readonly(ctx);
  LabelFile out;
  const std::string format = read_string_attribute(ctx, file.get(), "/", "format");
  if (format != expected_format)
    ctx.fail("/", "attribute 'format' is '" + printable(format) + "', expected '" + expected_format + "'");
  const std::int64_t version = read_int_attribute(ctx, file.get(), "/", "schema_version");
  const bool labels_v2 = expected_format == "mofeas-labels" && version == 2;
  if (version != 1 && !labels_v2)
    ctx.fail("/", "schema_version " + std::to_string(version) + " is not supported (expected " +
                      (expected_format == "mofeas-labels" ? "1 or 2" : "1") + ")");
  out.complete = has_attribute(file.get(), "complete") && read_int_attribute(ctx, file.get(), "/", "complete") == 1;
  out.header.shard = read_string_attribute(ctx, file.get(), "/", "shard");
  out.header.shard_sha256 = read_string_attribute(ctx, file.get(), "/", "shard_sha256");
  out.header.seed = read_int_attribute<std::uint64_t>(ctx, file.get(), "/", "seed", H5T_NATIVE_UINT64);
  out.header.max_iterations = read_int_attribute(ctx, file.get(), "/", "max_iterations");
  out.header.settings = read_string_attribute(ctx, file.get(), "/", "settings");
  if (H5Lexists(file.get(), "scenes", H5P_DEFAULT) <= 0) ctx.fail("/", "missing group 'scenes'");
  Handle scenes(H5Gopen2(file.get(), "scenes", H5P_DEFAULT), H5Gclose);
  for (const std::string& key : list_groups(ctx, scenes.get(), "/scenes")) {
    const std::string where = "/scenes/" + key;
    Handle group(H5Gopen2(scenes.get(), key.c_str(), H5P_DEFAULT), H5Gclose);
    if (!group.valid()) ctx.fail(where, "cannot open group");
    SceneLabels s;
    s.key = key;
    std::vector<hsize_t> dims;
    s.feasible =
        read_dataset<std::uint8_t>(ctx, group.get(), where, "feasible", H5T_INTEGER, H5T_NATIVE_UINT8, {-1}, &dims);
    const long long g = static_cast<long long>(dims[0]);
    s.failure_stage =
        read_dataset<std::uint8_t>(ctx, group.get(), where, "failure_stage", H5T_INTEGER, H5T_NATIVE_UINT8, {g});
    s.iterations =
        read_dataset<std::int32_t>(ctx, group.get(), where, "iterations", H5T_INTEGER, H5T_NATIVE_INT32, {g});
    s.seed = read_dataset<std::uint64_t>(ctx, group.get(), where, "seed", H5T_INTEGER, H5T_NATIVE_UINT64, {g});
    if (H5Lexists(group.get(), "trajectory_offsets", H5P_DEFAULT) > 0) {
      s.trajectory_offsets = read_dataset<std::int64_t>(ctx, group.get(), where, "trajectory_offsets", H5T_INTEGER,
                                                        H5T_NATIVE_INT64, {g + 1});
      s.trajectory = read_dataset<float>(ctx, group.get(), where, "trajectory", H5T_FLOAT, H5T_NATIVE_FLOAT, {-1, 7});
    }
    for (std::uint8_t stage : s.failure_stage)
      if (stage >= kFailureStageCount)
        ctx.fail(where + "/failure_stage", "value " + std::to_string(stage) + " is not a stage code");
    if (labels_v2) {
      s.cause_class =
          read_dataset<std::uint8_t>(ctx, group.get(), where, "cause_class", H5T_INTEGER, H5T_NATIVE_UINT8, {g});
      s.cause_link =
          read_dataset<std::int16_t>(ctx, group.get(), where, "cause_link", H5T_INTEGER, H5T_NATIVE_INT16, {g});
      s.cause_object =
          read_dataset<std::int32_t>(ctx, group.get(), where, "cause_object", H5T_INTEGER, H5T_NATIVE_INT32, {g});
      s.cause_step =
          read_dataset<std::int16_t>(ctx, group.get(), where, "cause_step", H5T_INTEGER, H5T_NATIVE_INT16, {g});
      s.cause_q = read_dataset<float>(ctx, group.get(), where, "cause_q", H5T_FLOAT, H5T_NATIVE_FLOAT, {g, 7});
      for (std::uint8_t c : s.cause_class)
        if (c >= kCauseClassCount)
          ctx.fail(where + "/cause_class", "value " + std::to_string(c) + " is not a cause code");
    }
    out.scenes.push_back(std::move(s));
  }
  return out;
}

// Settings JSON compared by value: the same keys and values, whatever the spacing, key order or number
// format (files written before the settings went through nlohmann::json print 17 significant digits).
// Text that does not parse only equals itself.
bool same_settings(const std::string& a, const std::string& b) {
  if (a == b) return true;
  const nlohmann::json x = nlohmann::json::parse(a, nullptr, /*allow_exceptions=*/false);
  const nlohmann::json y = nlohmann::json::parse(b, nullptr, /*allow_exceptions=*/false);
  return !x.is_discarded() && !y.is_discarded() && x == y;
}

bool label_like_matches(const std::string& path, const Shard& shard, const LabelHeader& expected, std::string* why,
                        const std::string& format) {
  auto reject = [why](const std::string& reason) {
    if (why) *why = reason;
    return false;
  };
  std::error_code ec;
  if (!fs::exists(path, ec)) return reject("no label file");
  LabelFile file;
  try {
    file = read_label_like(path, format);
  } catch (const std::exception& e) {
    return reject(e.what());
  }
  if (!file.complete) return reject("not marked complete");
  if (file.header.shard != expected.shard) return reject("written for shard '" + file.header.shard + "'");
  if (file.header.shard_sha256 != expected.shard_sha256) return reject("the shard's SHA-256 changed");
  if (file.header.seed != expected.seed) return reject("different seed");
  if (file.header.max_iterations != expected.max_iterations) return reject("different max_iterations");
  if (!same_settings(file.header.settings, expected.settings)) return reject("different settings");
  if (file.scenes.size() != shard.scenes.size()) return reject("different scene count");
  for (std::size_t i = 0; i < shard.scenes.size(); ++i) {
    if (file.scenes[i].key != shard.scenes[i].key) return reject("scene keys differ");
    if (file.scenes[i].size() != static_cast<std::size_t>(shard.scenes[i].grasps.rows()))
      return reject("scene " + shard.scenes[i].key + ": grasp count differs");
  }
  return true;
}

}  // namespace

LabelFile read_label_file(const std::string& path) { return read_label_like(path, "mofeas-labels"); }

bool label_file_matches(const std::string& path, const Shard& shard, const LabelHeader& expected, std::string* why) {
  return label_like_matches(path, shard, expected, why, "mofeas-labels");
}

std::string cascade_path(const std::string& out_dir, const std::string& shard_name) {
  return (fs::path(out_dir) / (fs::path(shard_name).stem().string() + ".cascade.h5")).string();
}

void write_cascade_file(const std::string& path, const LabelHeader& header, const std::vector<SceneLabels>& scenes,
                        const std::vector<CascadeColumns>& cascade) {
  if (cascade.size() != scenes.size()) throw FileError(path + ": one cascade column set per scene is required");
  for (std::size_t i = 0; i < scenes.size(); ++i) {
    const SceneLabels& s = scenes[i];
    check_scene_sizes(path, s);
    const CascadeColumns& c = cascade[i];
    if (c.logit.size() != s.size() || c.verified.size() != s.size() || c.rank.size() != s.size() ||
        s.stage_seconds.size() != s.size() * 4)
      throw FileError(path + ": scene " + s.key + ": cascade columns differ in length");
  }
  write_atomically(path, [&](Writer& w) {
    w.header(header, "mofeas-cascade");
    Handle root = w.group(w.file.get(), "scenes");
    for (std::size_t i = 0; i < scenes.size(); ++i) {
      const SceneLabels& s = scenes[i];
      const CascadeColumns& c = cascade[i];
      Handle g = w.group(root.get(), s.key);
      const hsize_t n = s.size();
      write_label_columns(w, g.get(), s);
      w.dataset(g.get(), "stage_seconds", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {n, 4}, s.stage_seconds.data());
      w.dataset(g.get(), "logit", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, {n}, c.logit.data());
      w.dataset(g.get(), "verified", H5T_STD_U8LE, H5T_NATIVE_UINT8, {n}, c.verified.data());
      w.dataset(g.get(), "rank", H5T_STD_I32LE, H5T_NATIVE_INT32, {n}, c.rank.data());
    }
  });
}

bool cascade_file_matches(const std::string& path, const Shard& shard, const LabelHeader& expected, std::string* why) {
  return label_like_matches(path, shard, expected, why, "mofeas-cascade");
}

}  // namespace mofeas::io
