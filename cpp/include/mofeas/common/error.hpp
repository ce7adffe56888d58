// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <stdexcept>
#include <string>

namespace mofeas {

/// Base of every error mofeas raises. Messages name the file, field and offending value.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A file that is missing, unreadable or malformed. Bound to Python as `mofeas.FileFormatError`.
class FileError : public Error {
 public:
  using Error::Error;
};

/// An argument that is NaN/inf, of the wrong shape, empty, or outside its valid range.
/// Bound to Python as `ValueError`.
class InvalidInput : public Error {
 public:
  using Error::Error;
};

/// The machine refused a resource the work needs (a worker thread, memory): not the input's fault, so
/// never reported as a corrupt shard. mofeas-label exits 1 on it.
class ResourceError : public Error {
 public:
  using Error::Error;
};

}  // namespace mofeas
