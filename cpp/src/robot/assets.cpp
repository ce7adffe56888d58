// SPDX-License-Identifier: Apache-2.0
#include "mofeas/robot/assets.hpp"

#include <dlfcn.h>

#include <cstdlib>
#include <filesystem>
#include <vector>

#include "mofeas/common/error.hpp"

namespace fs = std::filesystem;

namespace mofeas::robot {

namespace {

bool holds_panda(const fs::path& dir) {
  std::error_code ec;
  return !dir.empty() && fs::is_regular_file(dir / "panda_description" / "urdf" / "panda.urdf", ec);
}

// The folder of the running program (Linux: /proc/self/exe), empty if unknown.
fs::path program_dir() {
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  return ec ? fs::path() : exe.parent_path();
}

// The folder of the binary that holds this code when it is a shared library loaded by another program (the
// Python extension, loaded by the interpreter), empty otherwise. Its assets sit beside it (mofeas/_core*.so and
// mofeas/assets/ in the installed package), wherever the interpreter itself lives.
fs::path library_dir() {
  Dl_info info{};
  if (dladdr(reinterpret_cast<const void*>(&holds_panda), &info) == 0 || info.dli_fname == nullptr) return {};
  std::error_code ec;
  const fs::path library = fs::canonical(info.dli_fname, ec);
  if (ec) return {};
  const fs::path program = fs::read_symlink("/proc/self/exe", ec);
  if (!ec && fs::equivalent(library, program, ec)) return {};
  return library.parent_path();
}

}  // namespace

std::string asset_dir(const std::string& package_dir) {
  if (const char* env = std::getenv("MOFEAS_ASSET_DIR")) {
    if (holds_panda(env)) return env;
    const fs::path given(env);
    throw FileError("MOFEAS_ASSET_DIR=" + std::string(env) + " holds no panda_description/ folder" +
                    (fs::exists(given / "urdf" / "panda.urdf")
                         ? " (it is one: set it to its parent, " + given.parent_path().string() + ")"
                         : std::string()));
  }
  std::vector<fs::path> tried;
  if (!package_dir.empty()) tried.push_back(package_dir);
  if (const fs::path beside = library_dir(); !beside.empty()) tried.push_back(beside / "assets");
#ifdef MOFEAS_PROGRAM_TO_ASSETS
  if (const fs::path here = program_dir(); !here.empty())
    tried.push_back((here / MOFEAS_PROGRAM_TO_ASSETS).lexically_normal());
#endif
  tried.push_back(fs::path(MOFEAS_SOURCE_ASSET_DIR));
  for (const fs::path& dir : tried)
    if (holds_panda(dir)) return dir.string();
  std::string list;
  for (const fs::path& dir : tried) list += (list.empty() ? "" : ", ") + dir.string();
  throw FileError("panda_description not found (looked in " + list +
                  "): set MOFEAS_ASSET_DIR to the folder holding panda_description/");
}

std::string panda_description_dir(const std::string& package_dir) {
  return (fs::path(asset_dir(package_dir)) / "panda_description").string();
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
