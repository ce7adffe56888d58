// SPDX-License-Identifier: Apache-2.0
// Shards and label files over the HDF5 C API (docs/shard-format.md, schema v1).
#include "mofeas/io/shard_io.hpp"

#include <fcntl.h>
#include <hdf5.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <mutex>

#include "mofeas/common/error.hpp"
#include "mofeas/io/shard_schema.hpp"

namespace mofeas::io {
namespace {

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

// Owns an hid_t and closes it with the right H5*close.
class Handle {
 public:
  using Closer = herr_t (*)(hid_t);
  Handle() = default;
  Handle(hid_t id, Closer close) : id_(id), close_(close) {}
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  Handle(Handle&& other) noexcept : id_(other.id_), close_(other.close_) { other.id_ = -1; }
  Handle& operator=(Handle&& other) noexcept {
    reset();
    id_ = other.id_, close_ = other.close_, other.id_ = -1;
    return *this;
  }
  ~Handle() { reset(); }
  void reset() {
    if (id_ >= 0 && close_) close_(id_);
    id_ = -1;
  }
  hid_t get() const { return id_; }
  bool valid() const { return id_ >= 0; }

 private:
  hid_t id_ = -1;
  Closer close_ = nullptr;
};

struct Context {
  std::string file;
  [[noreturn]] void fail(const std::string& where, const std::string& what) const {
    throw FileError(file + ": " + where + ": " + what);
  }
};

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

template <typename T = std::int64_t>
T read_int_attribute(const Context& ctx, hid_t object, const std::string& where, const char* name,
                     hid_t memtype = H5T_NATIVE_INT64) {
  if (!has_attribute(object, name)) ctx.fail(where, std::string("missing attribute '") + name + "'");
  Handle attr(H5Aopen(object, name, H5P_DEFAULT), H5Aclose);
  Handle type(attr.valid() ? H5Aget_type(attr.get()) : -1, H5Tclose);
  if (!type.valid() || H5Tget_class(type.get()) != H5T_INTEGER)
    ctx.fail(where, std::string("attribute '") + name + "' is not an integer");
  Handle space(H5Aget_space(attr.get()), H5Sclose);
  if (!space.valid() || H5Sget_simple_extent_npoints(space.get()) != 1)
    ctx.fail(where, std::string("attribute '") + name + "' is not a scalar");
  T value = 0;
  if (H5Aread(attr.get(), memtype, &value) < 0) ctx.fail(where, std::string("cannot read attribute '") + name + "'");
  return value;
}

// Reads a whole dataset converted to `memtype`, checking its type class and shape (-1 = any size).
template <typename T>
std::vector<T> read_dataset(const Context& ctx, hid_t group, const std::string& where, const char* name,
                            H5T_class_t want_class, hid_t memtype, const std::vector<long long>& shape,
                            std::vector<hsize_t>* dims_out = nullptr) {
  const std::string object = where + "/" + name;
  if (H5Lexists(group, name, H5P_DEFAULT) <= 0) ctx.fail(object, "missing dataset");
  Handle dataset(H5Dopen2(group, name, H5P_DEFAULT), H5Dclose);
  if (!dataset.valid()) ctx.fail(object, "cannot open dataset");
  Handle type(H5Dget_type(dataset.get()), H5Tclose);
  if (!type.valid() || H5Tget_class(type.get()) != want_class)
    ctx.fail(object, want_class == H5T_FLOAT ? "dtype is not floating point" : "dtype is not an integer");
  Handle space(H5Dget_space(dataset.get()), H5Sclose);
  const int rank = space.valid() ? H5Sget_simple_extent_ndims(space.get()) : -1;
  if (rank != static_cast<int>(shape.size()))
    ctx.fail(object, "rank " + std::to_string(rank) + ", expected " + std::to_string(shape.size()));
  std::vector<hsize_t> dims(rank);
  H5Sget_simple_extent_dims(space.get(), dims.data(), nullptr);
  std::size_t count = 1;
  std::string shape_text = "[";
  for (int i = 0; i < rank; ++i) {
    shape_text += (i ? ", " : "") + std::to_string(dims[i]);
    count *= dims[i];
  }
  shape_text += "]";
  for (int i = 0; i < rank; ++i)
    if (shape[i] >= 0 && dims[i] != static_cast<hsize_t>(shape[i]))
      ctx.fail(object, "shape " + shape_text + " does not match the schema");
  if (count > (std::size_t(1) << 31)) ctx.fail(object, "implausibly large shape " + shape_text);
  std::vector<T> data(count);
  if (count > 0 && H5Dread(dataset.get(), memtype, H5S_ALL, H5S_ALL, H5P_DEFAULT, data.data()) < 0)
    ctx.fail(object, "read failed (truncated or corrupt file?)");
  if (dims_out) *dims_out = dims;
  return data;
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
struct Writer {
  Context ctx;
  Handle file, dcpl, gcpl;

  explicit Writer(const std::string& path) {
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
  Handle group(hid_t parent, const std::string& name) {
    Handle g(H5Gcreate2(parent, name.c_str(), H5P_DEFAULT, gcpl.get(), H5P_DEFAULT), H5Gclose);
    if (!g.valid()) ctx.fail(name, "cannot create group");
    return g;
  }
  void string_attribute(hid_t object, const char* name, const std::string& value) {
    Handle type(H5Tcopy(H5T_C_S1), H5Tclose);
    H5Tset_size(type.get(), value.size() + 1);
    H5Tset_strpad(type.get(), H5T_STR_NULLTERM);
    H5Tset_cset(type.get(), H5T_CSET_UTF8);
    Handle space(H5Screate(H5S_SCALAR), H5Sclose);
    Handle attr(H5Acreate2(object, name, type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
    if (!attr.valid() || H5Awrite(attr.get(), type.get(), value.c_str()) < 0) ctx.fail(name, "cannot write attribute");
  }
  template <typename T>
  void scalar_attribute(hid_t object, const char* name, hid_t file_type, hid_t mem_type, T value) {
    Handle space(H5Screate(H5S_SCALAR), H5Sclose);
    Handle attr(H5Acreate2(object, name, file_type, space.get(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
    if (!attr.valid() || H5Awrite(attr.get(), mem_type, &value) < 0) ctx.fail(name, "cannot write attribute");
  }
  void dataset(hid_t group, const char* name, hid_t file_type, hid_t mem_type, const std::vector<hsize_t>& dims,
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
  void header(const LabelHeader& h, const char* format, std::int64_t version = 1) {
    string_attribute(file.get(), "format", format);
    scalar_attribute<std::int64_t>(file.get(), "schema_version", H5T_STD_I64LE, H5T_NATIVE_INT64, version);
    string_attribute(file.get(), "shard", h.shard);
    string_attribute(file.get(), "shard_sha256", h.shard_sha256);
    scalar_attribute<std::uint64_t>(file.get(), "seed", H5T_STD_U64LE, H5T_NATIVE_UINT64, h.seed);
    scalar_attribute<std::int64_t>(file.get(), "max_iterations", H5T_STD_I64LE, H5T_NATIVE_INT64, h.max_iterations);
    string_attribute(file.get(), "settings", h.settings);
    if (version >= 2) string_attribute(file.get(), "link_names", h.link_names);
  }
};

}  // namespace

void prepare_hdf5() { silence_hdf5(); }

namespace {

void fsync_path(const std::string& path, bool directory) {
  const int fd = ::open(path.c_str(), directory ? O_RDONLY | O_DIRECTORY : O_RDONLY);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
}

template <typename Fill>
void write_atomically(const std::string& path, Fill fill, bool mark_complete = true) {
  const std::string temp = path + ".tmp-" + std::to_string(::getpid());
  try {
    {
      Writer writer(temp);
      fill(writer);
      // `complete` last: a file without it was cut short.
      if (mark_complete)
        writer.scalar_attribute<std::int64_t>(writer.file.get(), "complete", H5T_STD_I64LE, H5T_NATIVE_INT64, 1);
      errno = 0;
      if (H5Fflush(writer.file.get(), H5F_SCOPE_GLOBAL) < 0) {
        const int error = errno;  // the failed write's, e.g. ENOSPC
        throw FileError(temp + ": flush failed" + (error ? std::string(": ") + std::strerror(error) : std::string()));
      }
    }
    fsync_path(temp, false);
    std::error_code ec;
    fs::rename(temp, path, ec);
    if (ec) throw FileError(path + ": cannot rename " + temp + " onto it: " + ec.message());
    const fs::path parent = fs::path(path).parent_path();
    fsync_path(parent.empty() ? "." : parent.string(), true);
  } catch (...) {
    std::error_code ec;
    fs::remove(temp, ec);
    throw;
  }
}

void check_scene_sizes(const std::string& path, const SceneLabels& s) {
  const std::size_t g = s.feasible.size();
  if (s.failure_stage.size() != g || s.iterations.size() != g || s.seed.size() != g)
    throw FileError(path + ": scene " + s.key + ": label columns differ in length");
  if (!s.trajectory_offsets.empty() && s.trajectory_offsets.size() != g + 1)
    throw FileError(path + ": scene " + s.key + ": trajectory_offsets must have G+1 entries");
}

}  // namespace

std::size_t Shard::grasp_count() const {
  std::size_t n = 0;
  for (const ShardScene& s : scenes) n += static_cast<std::size_t>(s.grasps.rows());
  return n;
}

std::string label_path(const std::string& out_dir, const std::string& shard_name) {
  return (fs::path(out_dir) / (fs::path(shard_name).stem().string() + ".labels.h5")).string();
}
std::string timings_path(const std::string& out_dir, const std::string& shard_name) {
  return (fs::path(out_dir) / (fs::path(shard_name).stem().string() + ".timings.h5")).string();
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
      if (stage > 5) ctx.fail(where + "/failure_stage", "value " + std::to_string(stage) + " is not a stage code");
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
        if (c > 8) ctx.fail(where + "/cause_class", "value " + std::to_string(c) + " is not a cause code");
    }
    out.scenes.push_back(std::move(s));
  }
  return out;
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
  if (file.header.settings != expected.settings) return reject("different settings");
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
