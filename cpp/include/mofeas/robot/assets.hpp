// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <string>

#include "mofeas/robot/robot_model.hpp"

namespace mofeas::robot {

/// Directory holding the shipped `panda_description` (urdf/, srdf/, meshes/). Looked up in order: the
/// MOFEAS_ASSET_DIR environment variable, then the source tree this library was built from.
/// Throws mofeas::FileError if none exists.
std::string panda_description_dir();

/// Loads the shipped Franka Panda (URDF + SRDF, TCP `panda_hand_tcp`). `description_dir` overrides
/// the lookup above.
RobotModel load_panda(const std::string& description_dir = "");

}  // namespace mofeas::robot
