// SPDX-License-Identifier: Apache-2.0
// The HDF5 helpers shared by shards.cpp and label_files.cpp (hdf5.hpp).
#include "hdf5.hpp"

#include <fcntl.h>

#include <mutex>

namespace mofeas::io::hdf5 {

namespace fs = std::filesystem;

void silence_hdf5() {
  static std::once_flag once;
  std::call_once(once, [] {
    // No HDF5 clean-up at exit: after a write fails (a full disk), H5Fclose leaves the file half-closed and
    // HDF5 1.10's exit handler crashes on it (rc 139 after "flush failed"). Every file here is closed by
    // its Handle; the handler has nothing else to do. Only effective before the library starts, so it
    // comes first (mofeas-label also calls io::prepare_hdf5() first thing).
    H5dont_atexit();
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  });
}

bool has_attribute(hid_t object, const char* name) { return H5Aexists(object, name) > 0; }

std::string read_string_attribute(const Context& ctx, hid_t object, const std::string& where, const char* name) {
  if (!has_attribute(object, name)) ctx.fail(where, std::string("missing attribute '") + name + "'");
  Handle attr(H5Aopen(object, name, H5P_DEFAULT), H5Aclose);
  if (!attr.valid()) ctx.fail(where, std::string("cannot open attribute '") + name + "'");
  Handle type(H5Aget_type(attr.get()), H5Tclose);
  if (!type.valid() || H5Tget_class(type.get()) != H5T_STRING)
    ctx.fail(where, std::string("attribute '") + name + "' is not a string");
  Handle space(H5Aget_space(attr.get()), H5Sclose);
  if (!space.valid() || H5Sget_simple_extent_npoints(space.get()) != 1)
    ctx.fail(where, std::string("attribute '") + name + "' is not a scalar");
  const htri_t variable = H5Tis_variable_str(type.get());
  if (variable < 0) ctx.fail(where, std::string("attribute '") + name + "' has an unreadable string type");
  if (variable > 0) {
    Handle memtype(H5Tcopy(H5T_C_S1), H5Tclose);
    H5Tset_size(memtype.get(), H5T_VARIABLE);
    H5Tset_cset(memtype.get(), H5Tget_cset(type.get()));
    char* value = nullptr;
    if (H5Aread(attr.get(), memtype.get(), &value) < 0 || value == nullptr)
      ctx.fail(where, std::string("cannot read attribute '") + name + "'");
    std::string out(value);
    H5free_memory(value);
    return out;
  }
  const std::size_t size = H5Tget_size(type.get());
  if (size == 0 || size > (1u << 24)) ctx.fail(where, std::string("attribute '") + name + "' has a bad size");
  std::string buffer(size, '\0');
  if (H5Aread(attr.get(), type.get(), buffer.data()) < 0)
    ctx.fail(where, std::string("cannot read attribute '") + name + "'");
  const auto end = buffer.find('\0');
  if (end != std::string::npos) buffer.resize(end);
  while (!buffer.empty() && buffer.back() == ' ') buffer.pop_back();  // space-padded strings
  return buffer;
}

std::vector<std::string> list_groups(const Context& ctx, hid_t group, const std::string& where) {
  H5G_info_t info;
  if (H5Gget_info(group, &info) < 0) ctx.fail(where, "cannot list group");
  std::vector<std::string> names;
  for (hsize_t i = 0; i < info.nlinks; ++i) {
    const ssize_t length = H5Lget_name_by_idx(group, ".", H5_INDEX_NAME, H5_ITER_INC, i, nullptr, 0, H5P_DEFAULT);
    if (length < 0) ctx.fail(where, "cannot read link name " + std::to_string(i));
    std::string name(static_cast<std::size_t>(length) + 1, '\0');
    H5Lget_name_by_idx(group, ".", H5_INDEX_NAME, H5_ITER_INC, i, name.data(), name.size(), H5P_DEFAULT);
    name.resize(static_cast<std::size_t>(length));
    if (printable(name) != name)
      ctx.fail(where, "link name '" + printable(name) + "' has non-printable bytes (corrupt link table)");
    names.push_back(name);
  }
  std::sort(names.begin(), names.end());
  // A damaged link table can list a name twice; HDF5 itself never allows that.
  const auto duplicate = std::adjacent_find(names.begin(), names.end());
  if (duplicate != names.end()) ctx.fail(where, "group '" + *duplicate + "' is listed twice (corrupt link table)");
  return names;
}

Handle open_file_readonly(const Context& ctx) {
  silence_hdf5();
  std::error_code ec;
  if (fs::is_directory(ctx.file, ec)) throw FileError(ctx.file + ": is a directory, not a shard or label file");
  if (!fs::is_regular_file(ctx.file, ec)) throw FileError(ctx.file + ": no such file");
  if (H5Fis_hdf5(ctx.file.c_str()) <= 0) throw FileError(ctx.file + ": not an HDF5 file (truncated or corrupt?)");
  Handle file(H5Fopen(ctx.file.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  if (!file.valid()) throw FileError(ctx.file + ": cannot open as HDF5 (truncated or corrupt?)");
  return file;
}

// ---- writing ------------------------------------------------------------------------------------
Writer::Writer(const std::string& path) {
  silence_hdf5();
  ctx.file = path;
  Handle fcpl(H5Pcreate(H5P_FILE_CREATE), H5Pclose);
  H5Pset_obj_track_times(fcpl.get(), 0);  // the root group's object header (v2) would carry times
  Handle fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
  // The HDF5 1.10 format checksums all file metadata, so a damaged file fails to open instead of
  // misbehaving (docs/shard-format.md); Fletcher-32 below does the same for the data.
  H5Pset_libver_bounds(fapl.get(), H5F_LIBVER_V110, H5F_LIBVER_V110);
  file = Handle(H5Fcreate(path.c_str(), H5F_ACC_TRUNC, fcpl.get(), fapl.get()), H5Fclose);
  if (!file.valid()) throw FileError(path + ": cannot create");
  dcpl = Handle(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
  gcpl = Handle(H5Pcreate(H5P_GROUP_CREATE), H5Pclose);
  // No timestamps: equal content, equal bytes.
  H5Pset_obj_track_times(dcpl.get(), 0);
  H5Pset_obj_track_times(gcpl.get(), 0);
}

Handle Writer::group(hid_t parent, const std::string& name) {
  Handle g(H5Gcreate2(parent, name.c_str(), H5P_DEFAULT, gcpl.get(), H5P_DEFAULT), H5Gclose);
  if (!g.valid()) ctx.fail(name, "cannot create group");
  return g;
}

void Writer::string_attribute(hid_t object, const char* name, const std::string& value) {
  Handle type(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(type.get(), value.size() + 1);
  H5Tset_strpad(type.get(), H5T_STR_NULLTERM);
  H5Tset_cset(type.get(), H5T_CSET_UTF8);
  Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  Handle attr(H5Acreate2(object, name, type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  if (!attr.valid() || H5Awrite(attr.get(), type.get(), value.c_str()) < 0) ctx.fail(name, "cannot write attribute");
}

void Writer::dataset(hid_t group, const char* name, hid_t file_type, hid_t mem_type, const std::vector<hsize_t>& dims,
                     const void* data) {
  Handle space(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr), H5Sclose);
  std::size_t count = 1;
  for (hsize_t d : dims) count *= d;
  Handle layout(H5Pcopy(dcpl.get()), H5Pclose);
  if (count > 0) {
    // Chunked (at most 64k rows per chunk) with a Fletcher-32 checksum per chunk.
    std::vector<hsize_t> chunk = dims;
    chunk[0] = std::min<hsize_t>(chunk[0], hsize_t{1} << 16);
    H5Pset_chunk(layout.get(), static_cast<int>(chunk.size()), chunk.data());
    H5Pset_fletcher32(layout.get());
  }
  Handle ds(H5Dcreate2(group, name, file_type, space.get(), H5P_DEFAULT, layout.get(), H5P_DEFAULT), H5Dclose);
  if (!ds.valid()) ctx.fail(name, "cannot create dataset");
  if (count > 0 && H5Dwrite(ds.get(), mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0)
    ctx.fail(name, "cannot write dataset");
}

void Writer::header(const LabelHeader& h, const char* format, std::int64_t version) {
  string_attribute(file.get(), "format", format);
  scalar_attribute<std::int64_t>(file.get(), "schema_version", H5T_STD_I64LE, H5T_NATIVE_INT64, version);
  string_attribute(file.get(), "shard", h.shard);
  string_attribute(file.get(), "shard_sha256", h.shard_sha256);
  scalar_attribute<std::uint64_t>(file.get(), "seed", H5T_STD_U64LE, H5T_NATIVE_UINT64, h.seed);
  scalar_attribute<std::int64_t>(file.get(), "max_iterations", H5T_STD_I64LE, H5T_NATIVE_INT64, h.max_iterations);
  string_attribute(file.get(), "settings", h.settings);
  if (version >= 2) string_attribute(file.get(), "link_names", h.link_names);
}

void fsync_path(const std::string& path, bool directory) {
  const int fd = ::open(path.c_str(), directory ? O_RDONLY | O_DIRECTORY : O_RDONLY);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
}

}  // namespace mofeas::io::hdf5
