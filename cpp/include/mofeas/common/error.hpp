// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <cstdio>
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

/// File-derived text quoted in an error message, with anything but printable ASCII escaped (\xNN), so
/// that a message about a corrupt file stays valid UTF-8 (Python decodes every message).
inline std::string printable(const std::string& text) {
  std::string out;
  for (unsigned char c : text) {
    if (c >= 0x20 && c < 0x7f) {
      out += static_cast<char>(c);
    } else {
      char buffer[8];
      std::snprintf(buffer, sizeof buffer, "\\x%02x", c);
      out += buffer;
    }
  }
  return out;
}

}  // namespace mofeas
