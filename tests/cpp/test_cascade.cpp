// SPDX-License-Identifier: Apache-2.0
// C++ side of the cascade: refusal of missing/truncated/foreign model files, settings and mode parsing,
// the metadata JSON reader, frame mapping; with the small untrained models the `cascade_test_models` ctest
// fixture exports through Python: the wrong family, bad scenes and grasps, native vs module sampling and
// concurrent scoring. Scoring parity against Python is in tests/python/test_cascade.py.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <thread>
#include <vector>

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
// A model exported by the cascade_test_models fixture (tests/cpp/CMakeLists.txt), or "" (the test skips).
std::string fixture_model(const std::string& family) {
#ifdef MOFEAS_TEST_MODEL_DIR
  const std::string path = std::string(MOFEAS_TEST_MODEL_DIR) + "/" + family + ".ts";
  if (fs::exists(path)) return path;
#endif
  return "";
}

#define REQUIRE_MODEL(var, family)                                                          \
  const std::string var = fixture_model(family);                                            \
  if (var.empty())                                                                          \
  GTEST_SKIP() << "no " family                                                              \
                  ".ts from the cascade_test_models fixture (needs Python with mofeas and " \
                  "torch; run through ctest)"

// A table, a target blob and a distractor blob in the base frame, and top-down grasps at the target.
struct Inputs {
  ClassifierScene scene;
  GraspRows grasps;
};

Inputs toy_inputs(int n_grasps, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  Inputs in;
  const int n_table = 600, n_obj = 150;
  in.scene.points.resize(n_table + 2 * n_obj, 3);
  for (int i = 0; i < n_table; ++i) {
    in.scene.points.row(i) << 0.55f + 0.25f * u(rng), 0.3f * u(rng), 0.0f;
    in.scene.segmentation.push_back(0);
  }
  for (int i = 0; i < 2 * n_obj; ++i) {
    const float cy = i < n_obj ? 0.0f : 0.12f;
    in.scene.points.row(n_table + i) << 0.55f + 0.03f * u(rng), cy + 0.03f * u(rng), 0.04f + 0.03f * u(rng);
    in.scene.segmentation.push_back(i < n_obj ? 1 : 2);
  }
  in.grasps = GraspRows::Zero(n_grasps, 17);
  for (int g = 0; g < n_grasps; ++g) {
    const double yaw = 3.14159 * g / n_grasps;
    // approach x = -z (top-down), closing y rotated by yaw, z = x cross y
    const Eigen::Vector3d x(0, 0, -1), y(std::cos(yaw), std::sin(yaw), 0), z = x.cross(y);
    in.grasps(g, 0) = 0.9f;
    in.grasps(g, 1) = 0.04f;
    in.grasps(g, 2) = 0.02f;
    in.grasps(g, 3) = 0.02f;
    for (int r = 0; r < 3; ++r) {
      in.grasps(g, 4 + 3 * r + 0) = static_cast<float>(x[r]);
      in.grasps(g, 4 + 3 * r + 1) = static_cast<float>(y[r]);
      in.grasps(g, 4 + 3 * r + 2) = static_cast<float>(z[r]);
    }
    in.grasps(g, 13) = 0.55f + 0.01f * u(rng);
    in.grasps(g, 14) = 0.01f * u(rng);
    in.grasps(g, 15) = 0.06f;
    in.grasps(g, 16) = 1.0f;
  }
  return in;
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

TEST(Cascade, WrongFamilyIsRefused) {
  REQUIRE_MODEL(conv3d, "conv3d");
  CascadeSettings settings;
  settings.expected_family = "nnet";
  const std::string e = error_of([&] { Cascade::load(conv3d, settings); });
  EXPECT_NE(e.find("FileError"), std::string::npos) << e;
  EXPECT_NE(e.find("wrong model family"), std::string::npos) << e;
  EXPECT_NE(e.find("conv3d"), std::string::npos) << e;
  settings.expected_family = "conv3d";
  EXPECT_EQ(Cascade::load(conv3d, settings).info().family, "conv3d");
}

TEST(Cascade, BadScenesAndGraspsAreInvalidInput) {
  REQUIRE_MODEL(nnet, "nnet");
  const Cascade cascade = Cascade::load(nnet);
  Inputs in = toy_inputs(4, 1);
  ASSERT_EQ(cascade.score(in.scene, in.grasps).size(), 4u);

  Inputs nan_grasp = in;
  nan_grasp.grasps(2, 5) = std::nanf("");  // R01
  std::string e = error_of([&] { cascade.score(nan_grasp.scene, nan_grasp.grasps); });
  EXPECT_NE(e.find("InvalidInput"), std::string::npos) << e;
  EXPECT_NE(e.find("grasp 2 field R01 is NaN"), std::string::npos) << e;

  Inputs empty = in;
  empty.scene.points.resize(0, 3);
  empty.scene.segmentation.clear();
  e = error_of([&] { cascade.score(empty.scene, empty.grasps); });
  EXPECT_NE(e.find("scene cloud is empty"), std::string::npos) << e;

  Inputs nan_point = in;
  nan_point.scene.points(7, 1) = std::nanf("");
  e = error_of([&] { cascade.score(nan_point.scene, nan_point.grasps); });
  EXPECT_NE(e.find("scene point 7 is not finite"), std::string::npos) << e;

  // find_feasible on a shard-style scene: a NaN grasp and an empty cloud, before any planning.
  labelling::SceneInput scene;
  scene.points = in.scene.points.cast<double>();
  for (std::int64_t s : in.scene.segmentation) scene.object_ids.push_back(s == 0 ? -1 : static_cast<int>(s));
  labelling::Grasp g;
  g.rotation = Eigen::Matrix3d::Identity();
  g.translation = Eigen::Vector3d(0.55, 0.0, 0.06);
  g.width = 0.04;
  g.depth = 0.02;
  g.object_id = 1;
  scene.grasps = {g, g};
  scene.grasps[1].translation[2] = std::nan("");
  e = error_of([&] { cascade.find_feasible(scene, 1); });
  EXPECT_NE(e.find("InvalidInput"), std::string::npos) << e;
  EXPECT_NE(e.find("grasp 1 field tz is NaN"), std::string::npos) << e;
  scene.grasps.pop_back();
  scene.points.resize(0, 3);
  scene.object_ids.clear();
  e = error_of([&] { cascade.find_feasible(scene, 1); });
  EXPECT_NE(e.find("InvalidInput"), std::string::npos) << e;
}

TEST(Cascade, NativeSamplingScoresAsTheModuleSampling) {
  REQUIRE_MODEL(nnet, "nnet");
  const Cascade native = Cascade::load(nnet);
  CascadeSettings settings;
  settings.native_sampling = false;
  const Cascade module = Cascade::load(nnet, settings);
  ASSERT_GT(native.info().sample_points, 0);
  const Inputs in = toy_inputs(9, 2);
  const auto a = native.score(in.scene, in.grasps);
  const auto b = module.score(in.scene, in.grasps);
  ASSERT_EQ(a.size(), b.size());
  float spread = 0.0f;
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_NEAR(a[i], b[i], 1e-5) << "grasp " << i;
    spread = std::max(spread, std::abs(a[i] - a[0]));
  }
  EXPECT_GT(spread, 1e-4f);  // the logits depend on the grasp, so equality means something
}

TEST(Cascade, ConcurrentScoringOnOneCascadeEqualsSerial) {
  REQUIRE_MODEL(nnet, "nnet");
  const Cascade cascade = Cascade::load(nnet);
  std::vector<Inputs> inputs;
  std::vector<std::vector<float>> serial;
  for (unsigned s = 0; s < 4; ++s) {
    inputs.push_back(toy_inputs(6, 10 + s));
    serial.push_back(cascade.score(inputs.back().scene, inputs.back().grasps));
  }
  std::vector<std::vector<float>> parallel(inputs.size());
  std::vector<std::thread> threads;
  for (std::size_t t = 0; t < inputs.size(); ++t)
    threads.emplace_back([&, t] {
      for (int repeat = 0; repeat < 3; ++repeat) parallel[t] = cascade.score(inputs[t].scene, inputs[t].grasps);
    });
  for (auto& th : threads) th.join();
  for (std::size_t t = 0; t < inputs.size(); ++t)
    for (std::size_t i = 0; i < serial[t].size(); ++i) EXPECT_NEAR(parallel[t][i], serial[t][i], 1e-5);
}

#else
TEST(Cascade, Skipped) {
  GTEST_SKIP() << "mofeas was configured without libtorch (MOFEAS_WITH_TORCH=OFF or Torch not found): "
                  "the C++ cascade is not built, so its tests do not run";
}
#endif
