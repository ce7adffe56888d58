// SPDX-License-Identifier: Apache-2.0
// Shards over HDF5 (docs/shard-format.md): the strict reader, which is the schema's one check, and the writer.
#include <algorithm>
#include <cmath>
#include <filesystem>

#include "hdf5.hpp"
#include "mofeas/common/error.hpp"
#include "mofeas/io/shard_io.hpp"
#include "mofeas/io/shard_schema.hpp"

namespace mofeas::io {

using namespace hdf5;  // NOLINT: this unit is written in terms of the HDF5 helpers
namespace fs = std::filesystem;

void prepare_hdf5() { silence_hdf5(); }

std::size_t Shard::grasp_count() const {
  std::size_t n = 0;
  for (const ShardScene& s : scenes) n += static_cast<std::size_t>(s.grasps.rows());
  return n;
}

namespace {

// ---------------------------------------------------------------------------------------------------------
// Shard reading: the one schema check (docs/shard-format.md). mofeas.io's readers call it first
// (check_shard), so both languages refuse the same files with the same messages.

// numpy's name for an HDF5 type, as h5py reports it (the messages name dtypes the Python way).
std::string numpy_name(hid_t type) {
  const std::size_t size = H5Tget_size(type);
  const bool big = size > 1 && H5Tget_order(type) == H5T_ORDER_BE;
  switch (H5Tget_class(type)) {
    case H5T_FLOAT:
      if (big) return ">f" + std::to_string(size);
      return "float" + std::to_string(8 * size);
    case H5T_INTEGER: {
      const bool is_signed = H5Tget_sign(type) == H5T_SGN_2;
      if (big) return std::string(is_signed ? ">i" : ">u") + std::to_string(size);
      return std::string(is_signed ? "int" : "uint") + std::to_string(8 * size);
    }
    case H5T_STRING:
      return H5Tis_variable_str(type) > 0 ? "object" : "|S" + std::to_string(size);
    case H5T_ENUM:
      return "an enum type";
    case H5T_COMPOUND:
      return "a compound type";
    default:
      return "an unsupported HDF5 type";
  }
}

// An attribute as Python names what it got, for "expected an integer, got ..." messages.
std::string attribute_kind(hid_t type) {
  switch (H5Tget_class(type)) {
    case H5T_STRING:
      return "a string";
    case H5T_INTEGER:
      return "an integer";
    case H5T_FLOAT:
      return "a float";
    default:
      return numpy_name(type);
  }
}

bool valid_utf8(const std::string& s) {
  std::size_t i = 0;
  while (i < s.size()) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    const int extra = c < 0x80 ? 0 : (c >> 5) == 0x6 ? 1 : (c >> 4) == 0xE ? 2 : (c >> 3) == 0x1E ? 3 : -1;
    if (extra < 0 || i + extra >= s.size() + (extra == 0 ? 1 : 0)) return false;
    for (int k = 1; k <= extra; ++k)
      if ((static_cast<unsigned char>(s[i + k]) >> 6) != 0x2) return false;
    i += extra + 1;
  }
  return true;
}

std::string object_name(const std::string& where) { return where.empty() ? "/" : where; }

// A required attribute of `object` (named `where`: "/" or "/scenes/<key>"), opened with its type; `label`
// names it in messages.
struct Attribute {
  std::string label;
  Handle attr, type;
};
Attribute open_attribute(const Context& ctx, hid_t object, const std::string& where, const char* name) {
  Attribute a{object_name(where) + " attribute '" + name + "'", {}, {}};
  if (!has_attribute(object, name)) ctx.fail(a.label, "missing");
  a.attr = Handle(H5Aopen(object, name, H5P_DEFAULT), H5Aclose);
  a.type = Handle(a.attr.valid() ? H5Aget_type(a.attr.get()) : -1, H5Tclose);
  if (!a.type.valid()) ctx.fail(a.label, "unreadable");
  return a;
}

std::string strict_string_attribute(const Context& ctx, hid_t object, const std::string& where, const char* name) {
  const Attribute a = open_attribute(ctx, object, where, name);
  if (H5Tget_class(a.type.get()) != H5T_STRING)
    ctx.fail(a.label, "expected a string, got " + attribute_kind(a.type.get()));
  const std::string value = read_string_attribute(ctx, object, where, name);
  if (!valid_utf8(value)) ctx.fail(a.label, "not UTF-8: " + py_repr(value, true));
  return value;
}

std::int64_t strict_int_attribute(const Context& ctx, hid_t object, const std::string& where, const char* name) {
  const Attribute a = open_attribute(ctx, object, where, name);
  Handle space(H5Aget_space(a.attr.get()), H5Sclose);
  if (H5Tget_class(a.type.get()) != H5T_INTEGER || !space.valid() || H5Sget_simple_extent_npoints(space.get()) != 1 ||
      H5Sget_simple_extent_ndims(space.get()) > 1)
    ctx.fail(a.label, "expected an integer, got " + attribute_kind(a.type.get()));
  std::int64_t value = 0;
  if (H5Aread(a.attr.get(), H5T_NATIVE_INT64, &value) < 0) ctx.fail(a.label, "out of range for a 64-bit integer");
  return value;
}

// Opens `name` in `group` as a dataset, checks that it is one, of exactly `mem`'s type (`numpy`) and
// rank, of plausible size, and that its declared data was written: all before anything is allocated.
struct OpenDataset {
  Handle dataset;
  std::vector<std::size_t> shape;
  std::size_t count = 0;
};
OpenDataset open_strict(const Context& ctx, hid_t group, const std::string& where, const char* name, hid_t mem,
                        const char* numpy, int rank, bool strings = false) {
  const std::string object = where + "/" + name;
  if (H5Lexists(group, name, H5P_DEFAULT) <= 0) ctx.fail(object, "missing dataset");
  H5O_info_t info;
  if (H5Oget_info_by_name(group, name, &info, H5P_DEFAULT) < 0 || info.type != H5O_TYPE_DATASET)
    ctx.fail(object, "not a dataset");
  OpenDataset out;
  out.dataset = Handle(H5Dopen2(group, name, H5P_DEFAULT), H5Dclose);
  if (!out.dataset.valid()) ctx.fail(object, "cannot open dataset");
  Handle type(H5Dget_type(out.dataset.get()), H5Tclose);
  if (!type.valid()) ctx.fail(object, "unreadable dtype");
  if (strings ? H5Tget_class(type.get()) != H5T_STRING : H5Tequal(type.get(), mem) <= 0)
    ctx.fail(object, "dtype " + numpy_name(type.get()) + ", expected " + numpy);
  Handle space(H5Dget_space(out.dataset.get()), H5Sclose);
  const int got_rank = space.valid() ? H5Sget_simple_extent_ndims(space.get()) : -1;
  if (got_rank < 0) ctx.fail(object, "unreadable shape");
  std::vector<hsize_t> dims(static_cast<std::size_t>(got_rank));
  if (got_rank > 0) H5Sget_simple_extent_dims(space.get(), dims.data(), nullptr);
  out.shape.assign(dims.begin(), dims.end());
  if (got_rank != rank)
    ctx.fail(object, "shape " + py_shape(out.shape) + ", expected " + std::to_string(rank) +
                         (rank == 1 ? " dimension" : " dimensions"));
  long double count = 1;
  for (hsize_t d : dims) count *= static_cast<long double>(d);
  if (count > static_cast<long double>(kMaxDatasetElements))
    ctx.fail(object, "implausibly large (" + py_shape(out.shape) + ")");
  out.count = static_cast<std::size_t>(count);
  if (out.count > 0) {
    // Data never written: a chunked dataset lacks chunks (HDF5 allocates one when it is written), a
    // contiguous one has no storage. (H5Dget_space_status misjudges compressed chunks, so count them.)
    Handle plist(H5Dget_create_plist(out.dataset.get()), H5Pclose);
    const H5D_layout_t layout = plist.valid() ? H5Pget_layout(plist.get()) : H5D_LAYOUT_ERROR;
    bool never = false, partly = false;
    if (layout == H5D_CHUNKED) {
      std::vector<hsize_t> chunk(static_cast<std::size_t>(got_rank));
      hsize_t stored = 0;
      if (H5Pget_chunk(plist.get(), got_rank, chunk.data()) != got_rank ||
          H5Dget_num_chunks(out.dataset.get(), space.get(), &stored) < 0)
        ctx.fail(object, "unreadable chunk layout (corrupt file?)");
      long double expected = 1;
      for (int i = 0; i < got_rank; ++i)
        expected *= chunk[i] ? std::ceil(static_cast<long double>(dims[i]) / chunk[i]) : 0;
      never = stored == 0;
      partly = !never && static_cast<long double>(stored) < expected;
    } else if (layout == H5D_CONTIGUOUS) {
      H5D_space_status_t status = H5D_SPACE_STATUS_ERROR;
      never = H5Dget_space_status(out.dataset.get(), &status) < 0 || status != H5D_SPACE_STATUS_ALLOCATED;
    } else if (layout != H5D_COMPACT) {
      ctx.fail(object, "unsupported storage layout (corrupt file?)");
    }
    if (never || partly)
      ctx.fail(object, "declares shape " + py_shape(out.shape) + " but " +
                           (partly ? "only part of its data was" : "its data was never") + " written");
    // More bytes than gzip could inflate the whole file to: a damaged size field, refused before allocating.
    std::error_code ec;
    const auto file_bytes = static_cast<long double>(fs::file_size(ctx.file, ec));
    const long double bytes = count * static_cast<long double>(H5Tget_size(type.get()));
    if (!ec && bytes > 1100.0L * file_bytes + 1e6L)
      ctx.fail(object, "declares shape " + py_shape(out.shape) + " (" +
                           std::to_string(static_cast<unsigned long long>(bytes)) + " bytes), more than the " +
                           std::to_string(static_cast<unsigned long long>(file_bytes)) + "-byte file can hold");
  }
  return out;
}

template <typename T>
std::vector<T> read_strict(const Context& ctx, hid_t group, const std::string& where, const char* name, hid_t mem,
                           const char* numpy, int rank, std::vector<std::size_t>* shape) {
  OpenDataset d = open_strict(ctx, group, where, name, mem, numpy, rank);
  std::vector<T> data(d.count);
  if (d.count > 0 && H5Dread(d.dataset.get(), mem, H5S_ALL, H5S_ALL, H5P_DEFAULT, data.data()) < 0)
    ctx.fail(where + "/" + name, "read failed (truncated or corrupt file?)");
  *shape = std::move(d.shape);
  return data;
}

std::vector<std::string> read_strict_strings(const Context& ctx, hid_t group, const std::string& where,
                                             const char* name, std::vector<std::size_t>* shape) {
  OpenDataset d = open_strict(ctx, group, where, name, H5T_C_S1, "strings", 1, /*strings=*/true);
  const std::string object = where + "/" + name;
  Handle type(H5Dget_type(d.dataset.get()), H5Tclose);
  std::vector<std::string> out;
  if (H5Tis_variable_str(type.get()) > 0) {
    Handle memtype(H5Tcopy(H5T_C_S1), H5Tclose);
    H5Tset_size(memtype.get(), H5T_VARIABLE);
    H5Tset_cset(memtype.get(), H5Tget_cset(type.get()));
    std::vector<char*> values(d.count, nullptr);
    if (d.count > 0 && H5Dread(d.dataset.get(), memtype.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data()) < 0)
      ctx.fail(object, "read failed (truncated or corrupt file?)");
    for (char* v : values) {
      out.emplace_back(v ? v : "");
      if (v) H5free_memory(v);
    }
  } else {
    const std::size_t width = H5Tget_size(type.get());
    if (width == 0 || width > (1u << 16)) ctx.fail(object, "bad string width " + std::to_string(width));
    std::string buffer(width * d.count, '\0');
    if (d.count > 0 && H5Dread(d.dataset.get(), type.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, buffer.data()) < 0)
      ctx.fail(object, "read failed (truncated or corrupt file?)");
    const bool space_padded = H5Tget_strpad(type.get()) == H5T_STR_SPACEPAD;
    for (std::size_t i = 0; i < d.count; ++i) {
      std::string v = buffer.substr(i * width, width);
      const char pad = space_padded ? ' ' : '\0';
      while (!v.empty() && v.back() == pad) v.pop_back();
      out.push_back(std::move(v));
    }
  }
  for (std::size_t j = 0; j < out.size(); ++j)
    if (!valid_utf8(out[j])) ctx.fail(object, "row " + std::to_string(j) + " is not UTF-8: " + py_repr(out[j], true));
  *shape = std::move(d.shape);
  return out;
}

SceneTruth read_truth(const Context& ctx, hid_t scene_group, const std::string& where) {
  const std::string truth_where = where + "/truth";
  H5O_info_t info;
  if (H5Oget_info_by_name(scene_group, "truth", &info, H5P_DEFAULT) < 0 || info.type != H5O_TYPE_GROUP)
    ctx.fail(truth_where, "not a group");
  Handle g(H5Gopen2(scene_group, "truth", H5P_DEFAULT), H5Gclose);
  if (!g.valid()) ctx.fail(truth_where, "not a group");
  SceneTruth t;
  t.object_ids = read_strict<std::int32_t>(ctx, g.get(), truth_where, "object_ids", H5T_NATIVE_INT32, "int32", 1,
                                           &t.object_ids_shape);
  t.mesh_ids =
      read_strict<std::int32_t>(ctx, g.get(), truth_where, "mesh_ids", H5T_NATIVE_INT32, "int32", 1, &t.mesh_ids_shape);
  t.scales = read_strict<double>(ctx, g.get(), truth_where, "scales", H5T_NATIVE_DOUBLE, "float64", 2, &t.scales_shape);
  t.poses = read_strict<double>(ctx, g.get(), truth_where, "poses", H5T_NATIVE_DOUBLE, "float64", 3, &t.poses_shape);
  t.fixture_kinds = read_strict_strings(ctx, g.get(), truth_where, "fixture_kinds", &t.fixture_kinds_shape);
  t.fixture_poses = read_strict<double>(ctx, g.get(), truth_where, "fixture_poses", H5T_NATIVE_DOUBLE, "float64", 3,
                                        &t.fixture_poses_shape);
  t.fixture_extents = read_strict<double>(ctx, g.get(), truth_where, "fixture_extents", H5T_NATIVE_DOUBLE, "float64", 2,
                                          &t.fixture_extents_shape);
  return t;
}

ShardScene read_scene_group(const Context& ctx, hid_t scenes, const std::string& key) {
  const std::string where = "/scenes/" + key;
  H5O_info_t info;
  if (H5Oget_info_by_name(scenes, key.c_str(), &info, H5P_DEFAULT) < 0 || info.type != H5O_TYPE_GROUP)
    ctx.fail(where, "not a group");
  Handle group(H5Gopen2(scenes, key.c_str(), H5P_DEFAULT), H5Gclose);
  if (!group.valid()) ctx.fail(where, "not a group");
  const hid_t g = group.get();
  SceneArrays a;
  a.points = read_strict<float>(ctx, g, where, "points", H5T_NATIVE_FLOAT, "float32", 2, &a.points_shape);
  a.object_ids =
      read_strict<std::int32_t>(ctx, g, where, "object_ids", H5T_NATIVE_INT32, "int32", 1, &a.object_ids_shape);
  a.segmentation =
      read_strict<std::uint8_t>(ctx, g, where, "segmentation", H5T_NATIVE_UINT8, "uint8", 1, &a.segmentation_shape);
  a.robot_base_pose =
      read_strict<double>(ctx, g, where, "robot_base_pose", H5T_NATIVE_DOUBLE, "float64", 2, &a.robot_base_pose_shape);
  a.table_plane =
      read_strict<double>(ctx, g, where, "table_plane", H5T_NATIVE_DOUBLE, "float64", 1, &a.table_plane_shape);
  a.grasps = read_strict<float>(ctx, g, where, "grasps", H5T_NATIVE_FLOAT, "float32", 2, &a.grasps_shape);
  a.grasp_object_ids = read_strict<std::int32_t>(ctx, g, where, "grasp_object_ids", H5T_NATIVE_INT32, "int32", 1,
                                                 &a.grasp_object_ids_shape);
  ShardScene scene;
  scene.key = key;
  scene.scene_id = strict_int_attribute(ctx, g, where, "scene_id");
  scene.camera = strict_string_attribute(ctx, g, where, "camera");
  scene.frame = strict_int_attribute(ctx, g, where, "frame");
  if (H5Lexists(g, "truth", H5P_DEFAULT) > 0) a.truth = read_truth(ctx, g, where);
  try {
    validate_scene(a, where);
  } catch (const InvalidInput& e) {
    throw FileError(ctx.file + ": " + e.what());
  }
  const long long p = static_cast<long long>(a.points_shape[0]), n = static_cast<long long>(a.grasps_shape[0]);
  scene.points = Eigen::Map<const FloatPoints>(a.points.data(), p, 3);
  scene.object_ids = std::move(a.object_ids);
  scene.segmentation = std::move(a.segmentation);
  scene.robot_base_pose = Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(a.robot_base_pose.data());
  scene.table_plane = Eigen::Map<const Eigen::Vector4d>(a.table_plane.data());
  scene.grasps = Eigen::Map<const GraspRows>(a.grasps.data(), n, 17);
  scene.grasp_object_ids = std::move(a.grasp_object_ids);
  return scene;
}

}  // namespace

Shard read_shard(const std::string& path) { return read_shard(path, nullptr); }

Shard read_shard(const std::string& path, const std::string* only_key) {
  Context ctx{path};
  Handle file = open_file_readonly(ctx);
  Shard shard;
  shard.path = path;
  shard.name = fs::path(path).filename().string();
  const std::string format = strict_string_attribute(ctx, file.get(), "", "format");
  if (format != "mofeas-shard") ctx.fail("attribute 'format'", "'" + printable(format) + "', expected 'mofeas-shard'");
  shard.schema_version = strict_int_attribute(ctx, file.get(), "", "schema_version");
  // Version 2 adds the optional per-scene `truth` group (synthetic ground truth).
  if (shard.schema_version != 1 && shard.schema_version != 2)
    ctx.fail("attribute 'schema_version'", std::to_string(shard.schema_version) + ", this reader supports 1 and 2");
  shard.split = strict_string_attribute(ctx, file.get(), "", "split");
  shard.source = strict_string_attribute(ctx, file.get(), "", "source");
  shard.generator = strict_string_attribute(ctx, file.get(), "", "generator");
  H5O_info_t info;
  if (H5Lexists(file.get(), "scenes", H5P_DEFAULT) <= 0 ||
      H5Oget_info_by_name(file.get(), "scenes", &info, H5P_DEFAULT) < 0 || info.type != H5O_TYPE_GROUP)
    ctx.fail("/scenes", "missing group");
  Handle scenes(H5Gopen2(file.get(), "scenes", H5P_DEFAULT), H5Gclose);
  if (!scenes.valid()) ctx.fail("/scenes", "missing group");
  const std::vector<std::string> keys = list_groups(ctx, scenes.get(), "/scenes");
  if (only_key != nullptr) {
    if (std::find(keys.begin(), keys.end(), *only_key) == keys.end())
      throw FileError(path + ": no scene '" + printable(*only_key) + "' (has " + std::to_string(keys.size()) +
                      " scenes)");
    shard.scenes.push_back(read_scene_group(ctx, scenes.get(), *only_key));
    return shard;
  }
  for (const std::string& key : keys) shard.scenes.push_back(read_scene_group(ctx, scenes.get(), key));
  return shard;
}

void write_shard(const std::string& path, const Shard& shard) {
  write_atomically(
      path,
      [&](Writer& w) {
        w.string_attribute(w.file.get(), "format", "mofeas-shard");
        w.scalar_attribute<std::int64_t>(w.file.get(), "schema_version", H5T_STD_I64LE, H5T_NATIVE_INT64, 1);
        w.string_attribute(w.file.get(), "split", shard.split);
        w.string_attribute(w.file.get(), "source", shard.source);
        w.string_attribute(w.file.get(), "generator", shard.generator);
        Handle root = w.group(w.file.get(), "scenes");
        for (const ShardScene& s : shard.scenes) {
          Handle g = w.group(root.get(), s.key);
          w.scalar_attribute<std::int64_t>(g.get(), "scene_id", H5T_STD_I64LE, H5T_NATIVE_INT64, s.scene_id);
          w.string_attribute(g.get(), "camera", s.camera);
          w.scalar_attribute<std::int64_t>(g.get(), "frame", H5T_STD_I64LE, H5T_NATIVE_INT64, s.frame);
          const hsize_t p = static_cast<hsize_t>(s.points.rows()), n = static_cast<hsize_t>(s.grasps.rows());
          if (s.object_ids.size() != p || s.segmentation.size() != p || s.grasp_object_ids.size() != n)
            throw FileError(path + ": scene " + s.key + ": per-point / per-grasp arrays differ in length");
          w.dataset(g.get(), "points", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, {p, 3}, s.points.data());
          w.dataset(g.get(), "object_ids", H5T_STD_I32LE, H5T_NATIVE_INT32, {p}, s.object_ids.data());
          w.dataset(g.get(), "segmentation", H5T_STD_U8LE, H5T_NATIVE_UINT8, {p}, s.segmentation.data());
          const Eigen::Matrix<double, 4, 4, Eigen::RowMajor> pose = s.robot_base_pose;
          w.dataset(g.get(), "robot_base_pose", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {4, 4}, pose.data());
          w.dataset(g.get(), "table_plane", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {4}, s.table_plane.data());
          w.dataset(g.get(), "grasps", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, {n, 17}, s.grasps.data());
          w.dataset(g.get(), "grasp_object_ids", H5T_STD_I32LE, H5T_NATIVE_INT32, {n}, s.grasp_object_ids.data());
        }
      },
      /*mark_complete=*/false);
}

}  // namespace mofeas::io
