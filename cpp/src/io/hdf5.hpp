// SPDX-License-Identifier: Apache-2.0
// The HDF5 C API helpers the shard and label-file units share (private to cpp/src/io): handles that close
// themselves, attribute and dataset readers that name the file and object in their errors, the writer with
// this project's file settings (no timestamps, checksummed chunks, the 1.10 format), and the atomic write.
#pragma once

#include <hdf5.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "mofeas/common/error.hpp"
#include "mofeas/io/shard_io.hpp"

namespace mofeas::io::hdf5 {

/// Silences HDF5's error printing and turns off its exit handler (once; see io::prepare_hdf5).
void silence_hdf5();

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

bool has_attribute(hid_t object, const char* name);
/// A scalar string attribute (fixed or variable length; trailing NULs and spaces dropped).
std::string read_string_attribute(const Context& ctx, hid_t object, const std::string& where, const char* name);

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

/// The names of a group's links, sorted; refuses non-printable or repeated names (a damaged link table).
std::vector<std::string> list_groups(const Context& ctx, hid_t group, const std::string& where);
/// Opens an existing HDF5 file read-only, naming a directory, a missing file or a non-HDF5 file.
Handle open_file_readonly(const Context& ctx);

// ---- writing ------------------------------------------------------------------------------------
struct Writer {
  Context ctx;
  Handle file, dcpl, gcpl;

  explicit Writer(const std::string& path);
  Handle group(hid_t parent, const std::string& name);
  void string_attribute(hid_t object, const char* name, const std::string& value);
  template <typename T>
  void scalar_attribute(hid_t object, const char* name, hid_t file_type, hid_t mem_type, T value) {
    Handle space(H5Screate(H5S_SCALAR), H5Sclose);
    Handle attr(H5Acreate2(object, name, file_type, space.get(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
    if (!attr.valid() || H5Awrite(attr.get(), mem_type, &value) < 0) ctx.fail(name, "cannot write attribute");
  }
  /// A chunked, Fletcher-32-checksummed dataset of `dims` from `data` (mem_type), stored as file_type.
  void dataset(hid_t group, const char* name, hid_t file_type, hid_t mem_type, const std::vector<hsize_t>& dims,
               const void* data);
  /// The label-like files' root attributes (docs/shard-format.md): format, schema_version, shard, ...
  void header(const LabelHeader& h, const char* format, std::int64_t version = 1);
};

void fsync_path(const std::string& path, bool directory);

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
    std::filesystem::rename(temp, path, ec);
    if (ec) throw FileError(path + ": cannot rename " + temp + " onto it: " + ec.message());
    const std::filesystem::path parent = std::filesystem::path(path).parent_path();
    fsync_path(parent.empty() ? "." : parent.string(), true);
  } catch (...) {
    std::error_code ec;
    std::filesystem::remove(temp, ec);
    throw;
  }
}

}  // namespace mofeas::io::hdf5
