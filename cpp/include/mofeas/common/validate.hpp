// SPDX-License-Identifier: Apache-2.0
// How every settings struct's validate() words a refusal: "<prefix><field> = <value>: must be <range>", the value
// printed round-trip exact (%.17g). One helper, so that the C++ and Python messages stay alike.
#pragma once

#include <cstdio>
#include <string>

#include "mofeas/common/error.hpp"

namespace mofeas::common {

/// `value` printed so that it reads back exactly (%.17g).
inline std::string format_value(double value) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%.17g", value);
  return buffer;
}

/// Throws InvalidInput "<prefix><field> = <value>: must be <want>".
[[noreturn]] inline void bad_setting(const std::string& prefix, const std::string& field, double value,
                                     const std::string& want) {
  throw InvalidInput(prefix + field + " = " + format_value(value) + ": must be " + want);
}

}  // namespace mofeas::common
