// SPDX-License-Identifier: Apache-2.0
#include <gtest/gtest.h>
#include <hdf5.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <thread>

#include "mofeas/common/error.hpp"
#include "mofeas/io/shard_io.hpp"

namespace {

namespace fs = std::filesystem;
using namespace mofeas::io;

fs::path tmp_dir(const std::string& name) {
  const fs::path dir = fs::path(MOFEAS_TEST_TMP_DIR) / ("io_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

Shard make_shard() {
  Shard shard;
  shard.split = "train";
  shard.source = "synthetic";
  shard.generator = "test_io";
  for (int s = 0; s < 2; ++s) {
    ShardScene scene;
    scene.key = s == 0 ? "000000" : "000001";
    scene.scene_id = s;
    scene.camera = "kinect";
    scene.frame = 3 * s;
    const int p = 50 + 10 * s, g = 3 + s;
    scene.points = FloatPoints::Random(p, 3);
    scene.object_ids.assign(p, 7);
    scene.segmentation.assign(p, 1);
    scene.robot_base_pose(0, 3) = -0.5;
    scene.grasps = GraspRows::Zero(g, 17);
    for (int i = 0; i < g; ++i) {  // valid rows: score, width, identity rotation, object 7
      scene.grasps(i, 0) = 0.5f + 0.1f * i;
      scene.grasps(i, 1) = 0.04f;
      scene.grasps(i, 4) = scene.grasps(i, 8) = scene.grasps(i, 12) = 1.0f;
      scene.grasps(i, 13) = 0.01f * i;
      scene.grasps(i, 16) = 7.0f;
    }
    scene.grasp_object_ids.assign(g, 7);
    shard.scenes.push_back(scene);
  }
  return shard;
}

std::vector<SceneLabels> make_labels(const Shard& shard) {
  std::vector<SceneLabels> out;
  for (const ShardScene& scene : shard.scenes) {
    SceneLabels l;
    l.key = scene.key;
    const std::size_t g = scene.grasps.rows();
    for (std::size_t i = 0; i < g; ++i) {
      l.feasible.push_back(i % 2);
      l.failure_stage.push_back(i % 2 ? 0 : 3);
      l.iterations.push_back(static_cast<int>(100 * i));
      l.seed.push_back(0xFFFFFFFFFFFFFFF0ull + i);  // > 2^63: must survive unsigned
      l.cause_class.push_back(i % 2 ? 0 : 7);
      l.cause_link.push_back(static_cast<std::int16_t>(i % 2 ? -1 : 10));
      l.cause_object.push_back(i % 2 ? -1 : static_cast<std::int32_t>(i));
      l.cause_step.push_back(static_cast<std::int16_t>(i % 2 ? -1 : 20));
      for (int j = 0; j < 7; ++j) l.cause_q.push_back(i % 2 ? std::nanf("") : 0.1f * j);
      l.stage_seconds.insert(l.stage_seconds.end(), {0.1, 0.2, 0.3, 0.4});
    }
    l.trajectory_offsets.push_back(0);
    for (std::size_t i = 0; i < g; ++i) l.trajectory_offsets.push_back(l.trajectory_offsets.back() + (i % 2) * 2);
    l.trajectory.assign(static_cast<std::size_t>(l.trajectory_offsets.back()) * 7, 0.25f);
    out.push_back(l);
  }
  return out;
}

std::string bytes_of(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// Expects a FileError whose message names the file and contains `fragment`.
void expect_file_error(const fs::path& path, const std::string& fragment) {
  try {
    read_shard(path.string());
    ADD_FAILURE() << "no error for " << path;
  } catch (const mofeas::FileError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find(path.string()), std::string::npos) << what;
    EXPECT_NE(what.find(fragment), std::string::npos) << what;
  }
}

TEST(Io, ShardRoundTrip) {
  const fs::path dir = tmp_dir("roundtrip");
  const Shard shard = make_shard();
  write_shard((dir / "a.h5").string(), shard);
  const Shard back = read_shard((dir / "a.h5").string());
  EXPECT_EQ(back.name, "a.h5");
  EXPECT_EQ(back.split, "train");
  EXPECT_EQ(back.generator, "test_io");
  ASSERT_EQ(back.scenes.size(), 2u);
  EXPECT_EQ(back.grasp_count(), 7u);
  for (int s = 0; s < 2; ++s) {
    EXPECT_EQ(back.scenes[s].key, shard.scenes[s].key);
    EXPECT_EQ(back.scenes[s].frame, shard.scenes[s].frame);
    EXPECT_EQ(back.scenes[s].camera, "kinect");
    EXPECT_EQ(back.scenes[s].points, shard.scenes[s].points);
    EXPECT_EQ(back.scenes[s].grasps, shard.scenes[s].grasps);
    EXPECT_EQ(back.scenes[s].robot_base_pose, shard.scenes[s].robot_base_pose);
    EXPECT_EQ(back.scenes[s].object_ids, shard.scenes[s].object_ids);
  }
}

TEST(Io, LabelFilesAreByteReproducibleAndComplete) {
  const fs::path dir = tmp_dir("labels");
  const Shard shard = make_shard();
  write_shard((dir / "s.h5").string(), shard);
  LabelHeader header{"s.h5", sha256_file((dir / "s.h5").string()), 42, 10000, "{\"x\": 1}"};
  const auto labels = make_labels(shard);
  write_label_file((dir / "one.labels.h5").string(), header, labels);
  std::this_thread::sleep_for(std::chrono::milliseconds(1100));  // a timestamp would now differ
  write_label_file((dir / "two.labels.h5").string(), header, labels);
  EXPECT_EQ(bytes_of(dir / "one.labels.h5"), bytes_of(dir / "two.labels.h5"));
  for (const auto& entry : fs::directory_iterator(dir))
    EXPECT_EQ(entry.path().string().find(".tmp-"), std::string::npos) << "temp file left: " << entry.path();

  const LabelFile back = read_label_file((dir / "one.labels.h5").string());
  EXPECT_TRUE(back.complete);
  EXPECT_EQ(back.header.seed, 42u);
  EXPECT_EQ(back.header.settings, "{\"x\": 1}");
  ASSERT_EQ(back.scenes.size(), 2u);
  EXPECT_EQ(back.scenes[1].seed, labels[1].seed);
  EXPECT_EQ(back.scenes[1].failure_stage, labels[1].failure_stage);
  EXPECT_EQ(back.scenes[1].trajectory_offsets, labels[1].trajectory_offsets);
  EXPECT_EQ(back.scenes[1].trajectory, labels[1].trajectory);
  EXPECT_EQ(back.scenes[1].cause_class, labels[1].cause_class);
  EXPECT_EQ(back.scenes[1].cause_link, labels[1].cause_link);
  EXPECT_EQ(back.scenes[1].cause_object, labels[1].cause_object);
  EXPECT_EQ(back.scenes[1].cause_step, labels[1].cause_step);
  ASSERT_EQ(back.scenes[1].cause_q.size(), labels[1].cause_q.size());
  for (std::size_t i = 0; i < labels[1].cause_q.size(); ++i)
    EXPECT_TRUE(back.scenes[1].cause_q[i] == labels[1].cause_q[i] ||
                (std::isnan(back.scenes[1].cause_q[i]) && std::isnan(labels[1].cause_q[i])));

  std::string why;
  EXPECT_TRUE(label_file_matches((dir / "one.labels.h5").string(), shard, header, &why)) << why;
  LabelHeader other = header;
  other.seed = 43;
  EXPECT_FALSE(label_file_matches((dir / "one.labels.h5").string(), shard, other, &why));
  EXPECT_NE(why.find("seed"), std::string::npos);
  other = header;
  other.shard_sha256 = "00";
  EXPECT_FALSE(label_file_matches((dir / "one.labels.h5").string(), shard, other, &why));

  // Settings are compared by value: spacing, key order and number format do not matter (files written
  // before nlohmann::json printed 17 significant digits), a different value does.
  LabelHeader old_format = header;
  old_format.settings = "{\"a\": 0.10000000000000001, \"x\": 1}";
  write_label_file((dir / "old.labels.h5").string(), old_format, labels);
  LabelHeader now = header;
  now.settings = "{\"x\":1,\"a\":0.1}";
  EXPECT_TRUE(label_file_matches((dir / "old.labels.h5").string(), shard, now, &why)) << why;
  now.settings = "{\"x\":1,\"a\":0.1000001}";
  EXPECT_FALSE(label_file_matches((dir / "old.labels.h5").string(), shard, now, &why));
  EXPECT_NE(why.find("settings"), std::string::npos);
  now.settings = "{not json";
  EXPECT_FALSE(label_file_matches((dir / "old.labels.h5").string(), shard, now, &why));

  // A file cut short is never taken as complete.
  const std::string full = bytes_of(dir / "one.labels.h5");
  std::ofstream((dir / "cut.labels.h5"), std::ios::binary) << full.substr(0, full.size() / 2);
  EXPECT_FALSE(label_file_matches((dir / "cut.labels.h5").string(), shard, header, &why));

  write_timings_file((dir / "s.timings.h5").string(), header, labels);
  EXPECT_TRUE(fs::exists(dir / "s.timings.h5"));
}

TEST(Io, Sha256KnownAnswers) {
  const fs::path dir = tmp_dir("sha");
  std::ofstream(dir / "empty", std::ios::binary).close();
  std::ofstream(dir / "abc", std::ios::binary) << "abc";
  std::ofstream(dir / "long", std::ios::binary) << std::string(1000000, 'a');
  // FIPS 180-4 / NIST test vectors.
  EXPECT_EQ(sha256_file((dir / "empty").string()), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(sha256_file((dir / "abc").string()), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(sha256_file((dir / "long").string()), "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
}

// Opens a shard for editing with the raw C API, to build schema violations.
struct Editor {
  hid_t file;
  explicit Editor(const fs::path& path) : file(H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT)) {}
  ~Editor() { H5Fclose(file); }
};

TEST(Io, CorruptAndMismatchedShardsAreNamedErrors) {
  const fs::path dir = tmp_dir("corrupt");
  const Shard shard = make_shard();
  const fs::path good = dir / "good.h5";
  write_shard(good.string(), shard);
  const std::string bytes = bytes_of(good);

  expect_file_error(dir / "missing.h5", "no such file");
  expect_file_error(dir, "is a directory");
  std::ofstream(dir / "truncated.h5", std::ios::binary) << bytes.substr(0, bytes.size() / 3);
  EXPECT_THROW(read_shard((dir / "truncated.h5").string()), mofeas::FileError);
  std::ofstream(dir / "text.h5", std::ios::binary) << "not hdf5 at all";
  expect_file_error(dir / "text.h5", "not an HDF5 file");

  auto variant = [&](const std::string& name, auto edit) {
    const fs::path path = dir / name;
    fs::copy_file(good, path, fs::copy_options::overwrite_existing);
    {
      Editor e(path);
      edit(e.file);
    }
    return path;
  };
  expect_file_error(variant("noformat.h5", [](hid_t f) { H5Adelete(f, "format"); }), "format");
  expect_file_error(variant("v3.h5",
                            [](hid_t f) {
                              const std::int64_t two = 3;
                              hid_t a = H5Aopen(f, "schema_version", H5P_DEFAULT);
                              H5Awrite(a, H5T_NATIVE_INT64, &two);
                              H5Aclose(a);
                            }),
                    "attribute 'schema_version': 3, this reader supports 1 and 2");
  expect_file_error(variant("nograsps.h5", [](hid_t f) { H5Ldelete(f, "/scenes/000001/grasps", H5P_DEFAULT); }),
                    "/scenes/000001/grasps: missing dataset");
  expect_file_error(variant("shape.h5",
                            [](hid_t f) {
                              H5Ldelete(f, "/scenes/000000/grasps", H5P_DEFAULT);
                              const hsize_t dims[2] = {3, 16};
                              hid_t space = H5Screate_simple(2, dims, nullptr);
                              hid_t ds = H5Dcreate2(f, "/scenes/000000/grasps", H5T_IEEE_F32LE, space, H5P_DEFAULT,
                                                    H5P_DEFAULT, H5P_DEFAULT);
                              const std::vector<float> zeros(3 * 16, 0.0f);
                              H5Dwrite(ds, H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, zeros.data());
                              H5Dclose(ds);
                              H5Sclose(space);
                            }),
                    "/scenes/000000/grasps: bad shape (3, 16)");
  // The 281 KB file declaring 10M grasp rows that were never written: refused before allocating.
  expect_file_error(variant("unwritten.h5",
                            [](hid_t f) {
                              H5Ldelete(f, "/scenes/000000/grasps", H5P_DEFAULT);
                              const hsize_t dims[2] = {2000000, 17};  // 10M rows: "implausibly large"
                              hid_t space = H5Screate_simple(2, dims, nullptr);
                              hid_t ds = H5Dcreate2(f, "/scenes/000000/grasps", H5T_IEEE_F32LE, space, H5P_DEFAULT,
                                                    H5P_DEFAULT, H5P_DEFAULT);
                              H5Dclose(ds);
                              H5Sclose(space);
                            }),
                    "/scenes/000000/grasps: declares shape (2000000, 17) but its data was never written");
  expect_file_error(variant("badscore.h5",
                            [](hid_t f) {
                              hid_t ds = H5Dopen2(f, "/scenes/000001/grasps", H5P_DEFAULT);
                              std::vector<float> rows(4 * 17);
                              H5Dread(ds, H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, rows.data());
                              rows[2 * 17] = -3.0f;
                              H5Dwrite(ds, H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, rows.data());
                              H5Dclose(ds);
                            }),
                    "/scenes/000001/grasps: score -3.0 of row 2 outside (0, 1.1]");

  // Bit flips anywhere: every outcome is a clean read or a FileError, never a crash.
  std::mt19937 rng(7);
  int rejected = 0;
  for (int trial = 0; trial < 200; ++trial) {
    std::string flipped = bytes;
    for (int k = 0; k < 4; ++k) flipped[rng() % flipped.size()] ^= static_cast<char>(1u << (rng() % 8));
    const fs::path path = dir / "flipped.h5";
    std::ofstream(path, std::ios::binary | std::ios::trunc) << flipped;
    try {
      read_shard(path.string());
    } catch (const mofeas::FileError& e) {
      ++rejected;
      EXPECT_NE(std::string(e.what()).find(path.string()), std::string::npos);
    }
  }
  EXPECT_GT(rejected, 0);
}

}  // namespace
