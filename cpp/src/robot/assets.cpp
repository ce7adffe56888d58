// SPDX-License-Identifier: Apache-2.0
#include "mofeas/robot/assets.hpp"

#include <cstdlib>
#include <filesystem>

#include "mofeas/common/error.hpp"

namespace fs = std::filesystem;

namespace mofeas::robot {

std::string panda_description_dir() {
  std::error_code ec;
  if (const char* env = std::getenv("MOFEAS_ASSET_DIR")) {
    const fs::path dir = fs::path(env) / "panda_description";
    if (fs::is_directory(dir, ec)) return dir.string();
    throw FileError("MOFEAS_ASSET_DIR=" + std::string(env) + " has no panda_description/ folder");
  }
  const fs::path source = fs::path(MOFEAS_SOURCE_ASSET_DIR) / "panda_description";
  if (fs::is_directory(source, ec)) return source.string();
  throw FileError("panda_description not found: set MOFEAS_ASSET_DIR to the folder holding it (" +
                  source.string() + " does not exist)");
}

RobotModel load_panda(const std::string& description_dir) {
  const fs::path dir = description_dir.empty() ? fs::path(panda_description_dir()) : fs::path(description_dir);
  RobotLoadOptions options;
  options.srdf_path = (dir / "srdf" / "panda.srdf").string();
  options.tip_link = "panda_hand_tcp";
  options.package_dirs["panda_description"] = dir.string();
  return RobotModel::load((dir / "urdf" / "panda.urdf").string(), options);
}

}  // namespace mofeas::robot
