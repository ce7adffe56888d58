// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <string>

#include "mofeas/robot/robot_model.hpp"

// An installed CMake package (find_package(mofeas)) defines this for its users as its share/mofeas/assets,
// found relative to the package's own config file: the default argument below then points there.
#ifndef MOFEAS_PACKAGE_ASSET_DIR
#define MOFEAS_PACKAGE_ASSET_DIR ""
#endif

namespace mofeas::robot {

/// The folder holding `panda_description/` (urdf/, srdf/, meshes/): **the asset directory**, the one meaning
/// of MOFEAS_ASSET_DIR and of `mofeas-label --asset-dir`. Looked up in order:
///  1. the MOFEAS_ASSET_DIR environment variable (it must hold panda_description/, else FileError);
///  2. `package_dir`: an installed package's assets (the default is the find_package(mofeas) package's);
///  3. beside the shared library holding this code, when it is one (the Python extension
///     `<site-packages>/mofeas/_core*.so` -> `<site-packages>/mofeas/assets`, whichever interpreter loads it);
///  4. next to the running program, where a pip install puts them (`<venv>/bin/mofeas-label` ->
///     `<venv>/lib/pythonX.Y/site-packages/mofeas/assets`);
///  5. the source tree this library was built from.
/// Throws mofeas::FileError naming every place tried if none holds panda_description/.
std::string asset_dir(const std::string& package_dir = MOFEAS_PACKAGE_ASSET_DIR);

/// `asset_dir(package_dir) + "/panda_description"`.
std::string panda_description_dir(const std::string& package_dir = MOFEAS_PACKAGE_ASSET_DIR);

/// Loads the shipped Franka Panda (URDF + SRDF, TCP `panda_hand_tcp`) from `description_dir` (a
/// panda_description folder); empty: panda_description_dir().
RobotModel load_panda(const std::string& description_dir = "");

}  // namespace mofeas::robot
