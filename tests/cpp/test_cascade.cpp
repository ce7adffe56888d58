// SPDX-License-Identifier: Apache-2.0
// C++ side of the cascade: refusal of missing/truncated/foreign model files, settings and mode parsing,
// the metadata JSON reader, frame mapping. Scoring parity against Python is in tests/python/test_cascade.py
// (it needs models exported by Python).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#ifdef MOFEAS_HAVE_TORCH
#include "mofeas/cascade/cascade.hpp"
#include "mofeas/common/error.hpp"

namespace fs = std::filesystem;
using namespace mofeas;
using namespace mofeas::cascade;

namespace {
std::string write_file(const std::string& name, const std::string& bytes) {
  fs::create_directories(MOFEAS_TEST_TMP_DIR);
  const std::string path = std::string(MOFEAS_TEST_TMP_DIR) + "/" + name;
  std::ofstream(path, std::ios::binary) << bytes;
  return path;
}

template <class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const FileError& e) {
    return std::string("FileError: ") + e.what();
  } catch (const InvalidInput& e) {
    return std::string("InvalidInput: ") + e.what();
  }
  return "no error";
}
}  // namespace

TEST(Cascade, MissingFileIsAFileError) {
  const std::string e = error_of([] { Cascade::load(std::string(MOFEAS_TEST_TMP_DIR) + "/nope.ts"); });
  EXPECT_NE(e.find("FileError"), std::string::npos) << e;
  EXPECT_NE(e.find("nope.ts: no such exported model file"), std::string::npos) << e;
}

TEST(Cascade, JunkAndTruncatedArchivesAreFileErrors) {
  const std::string junk = write_file("junk.ts", "this is not a zip archive");
  std::string e = error_of([&] { Cascade::load(junk); });
  EXPECT_NE(e.find("FileError"), std::string::npos) << e;
  EXPECT_NE(e.find("not a readable TorchScript archive"), std::string::npos) << e;
  // A zip local-file header followed by nothing: what a download cut short looks like.
  const std::string truncated = write_file("truncated.ts", std::string("PK\x03\x04\x14\x00\x00\x00", 8));
  e = error_of([&] { Cascade::load(truncated); });
  EXPECT_NE(e.find("not a readable TorchScript archive"), std::string::npos) << e;
  const std::string empty = write_file("empty.ts", "");
  e = error_of([&] { Cascade::load(empty); });
  EXPECT_NE(e.find("FileError"), std::string::npos) << e;
}

TEST(Cascade, SettingsAndModesAreValidated) {
  EXPECT_EQ(parse_mode("prefilter"), Mode::kPrefilter);
  EXPECT_EQ(parse_mode("rank"), Mode::kRank);
  EXPECT_EQ(parse_mode("both"), Mode::kBoth);
  EXPECT_EQ(to_string(parse_mode("both")), "both");
  EXPECT_THROW(parse_mode("fast"), InvalidInput);
  CascadeSettings s;
  s.batch_size = 0;
  EXPECT_THROW(s.validate(), InvalidInput);
  s.batch_size = 8;
  s.expected_family = "resnet";
  EXPECT_THROW(s.validate(), InvalidInput);
  s.expected_family = "ptx";
  s.threshold = std::nan("");
  EXPECT_THROW(s.validate(), InvalidInput);
  // Settings are checked before the file is touched.
  EXPECT_NE(error_of([&] { Cascade::load("whatever.ts", s); }).find("InvalidInput"), std::string::npos);
}

TEST(Cascade, ClassifierSceneMapsTheTableFrameToTheBase) {
  labelling::SceneInput scene;
  scene.points.resize(3, 3);
  scene.points << 1.0, 0.0, 0.0, 0.0, 1.0, 0.5, 0.2, 0.2, 0.0;
  scene.object_ids = {-1, 4, 9};
  scene.base_pose = Eigen::Translation3d(-0.5, 0.0, 0.0) * Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ());
  const ClassifierScene c = ClassifierScene::from_scene_input(scene, 4);
  EXPECT_EQ(c.segmentation, (std::vector<std::int64_t>{0, 1, 2}));
  // Base-frame point = R^T (p - t): (1,0,0) - (-0.5,0,0) = (1.5,0,0), rotated by -90 deg -> (0,-1.5,0).
  EXPECT_NEAR(c.points(0, 0), 0.0, 1e-6);
  EXPECT_NEAR(c.points(0, 1), -1.5, 1e-6);
  EXPECT_NEAR(c.points(1, 2), 0.5, 1e-6);
  labelling::Grasp g;
  g.translation = Eigen::Vector3d(1.0, 0.0, 0.0);
  g.object_id = 4;
  const GraspRows rows = grasps_to_base({g}, scene.base_pose);
  EXPECT_NEAR(rows(0, 14), -1.5, 1e-6);
  EXPECT_NEAR(rows(0, 4 + 1), 1.0, 1e-6);  // R_base = R_b^T: row 0 = (0, 1, 0)
  EXPECT_EQ(rows(0, 16), 4.0f);
  scene.object_ids.clear();
  EXPECT_THROW(ClassifierScene::from_scene_input(scene, 4), InvalidInput);
}

#else
TEST(Cascade, Skipped) {
  GTEST_SKIP() << "mofeas was configured without libtorch (MOFEAS_WITH_TORCH=OFF or Torch not found): "
                  "the C++ cascade is not built, so its tests do not run";
}
#endif
