// SPDX-License-Identifier: Apache-2.0
// The shard schema's value checks (docs/shard-format.md), shared by the C++ reader and mofeas.io.
#include "mofeas/io/shard_schema.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <set>

#include "mofeas/common/error.hpp"

namespace mofeas::io {
namespace {

template <typename T>
std::string shortest(T value) {
  if (std::isnan(value)) return "nan";
  if (std::isinf(value)) return value > 0 ? "inf" : "-inf";
  char buffer[64];
  const auto result = std::to_chars(buffer, buffer + sizeof buffer, value);
  std::string text(buffer, result.ptr);
  // Python's repr: "1.0" not "1", "1e+20" as to_chars writes it, "1e-05" likewise.
  if (text.find_first_of(".e") == std::string::npos) text += ".0";
  return text;
}

std::string fmt(const char* format, double value) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, format, value);
  return buffer;
}

std::string index_text(std::size_t flat, const std::vector<std::size_t>& shape) {
  std::vector<std::size_t> idx(shape.size());
  for (std::size_t d = shape.size(); d-- > 0;) {
    idx[d] = shape[d] ? flat % shape[d] : 0;
    flat = shape[d] ? flat / shape[d] : 0;
  }
  std::string out = "(";
  for (std::size_t d = 0; d < idx.size(); ++d) out += (d ? ", " : "") + std::to_string(idx[d]);
  return out + (idx.size() == 1 ? ",)" : ")");
}

// A Python list of a 4x4 row-major matrix (or any [rows, cols] block).
std::string matrix_list(const double* m, int rows, int cols) {
  std::string out = "[";
  for (int r = 0; r < rows; ++r) {
    out += r ? ", [" : "[";
    for (int c = 0; c < cols; ++c) out += (c ? ", " : "") + py_float(m[r * cols + c]);
    out += "]";
  }
  return out + "]";
}

std::string vector_list(const double* v, int n) {
  std::string out = "[";
  for (int i = 0; i < n; ++i) out += (i ? ", " : "") + py_float(v[i]);
  return out + "]";
}

[[noreturn]] void fail(const std::string& where, const std::string& what) { throw InvalidInput(where + ": " + what); }

template <typename T>
void check_finite(const std::vector<T>& values, const std::vector<std::size_t>& shape, const std::string& where) {
  for (std::size_t i = 0; i < values.size(); ++i)
    if (!std::isfinite(values[i]))
      fail(where, "non-finite value " +
                      (sizeof(T) == 4 ? py_float32(static_cast<float>(values[i])) : py_float(values[i])) +
                      " at index " + index_text(i, shape));
}

// The first of `count` 4x4 poses that is not a proper rigid transform, with why; -1 if none.
long first_not_rigid(const std::vector<double>& poses, std::size_t count, std::string* why) {
  for (std::size_t i = 0; i < count; ++i) {
    const Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>> m(poses.data() + 16 * i);
    const double last = (m.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff();
    const Eigen::Matrix3d r = m.topLeftCorner<3, 3>();
    const double err = (r * r.transpose() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
    const double det = r.determinant();
    if (last > 1e-9 || err > 1e-5 || det < 0) {
      *why = "last row " + vector_list(poses.data() + 16 * i + 12, 4) + ", rotation orthogonality error " +
             fmt("%.2g", err) + ", det " + fmt("%.3g", det) + " (pose " + matrix_list(poses.data() + 16 * i, 4, 4) +
             ")";
      return static_cast<long>(i);
    }
  }
  return -1;
}

}  // namespace

std::string py_float(double value) { return shortest(value); }
std::string py_float32(float value) { return shortest(value); }

std::string py_repr(const std::string& text, bool as_bytes) {
  std::string out = as_bytes ? "b'" : "'";
  for (unsigned char c : text) {
    if (c == '\\' || c == '\'') {
      out += '\\';
      out += static_cast<char>(c);
    } else if (c >= 0x20 && c < 0x7f) {
      out += static_cast<char>(c);
    } else {
      char b[8];
      std::snprintf(b, sizeof b, "\\x%02x", c);
      out += b;
    }
  }
  return out + "'";
}

std::string py_shape(const std::vector<std::size_t>& shape) {
  std::string out = "(";
  for (std::size_t d = 0; d < shape.size(); ++d) out += (d ? ", " : "") + std::to_string(shape[d]);
  return out + (shape.size() == 1 ? ",)" : ")");
}

void validate_truth(const SceneTruth& t, const std::string& where, const SceneArrays* scene) {
  if (t.object_ids_shape.size() != 1)
    fail(where + "/object_ids", "shape " + py_shape(t.object_ids_shape) + ", expected [O]");
  if (t.fixture_kinds_shape.size() != 1)
    fail(where + "/fixture_kinds", "shape " + py_shape(t.fixture_kinds_shape) + ", expected [F]");
  const std::size_t o = t.object_ids_shape[0], f = t.fixture_kinds_shape[0];
  struct Expected {
    const char* name;
    const std::vector<std::size_t>* shape;
    std::vector<std::size_t> want;
    const char* rows;
  };
  const Expected expected[] = {
      {"mesh_ids", &t.mesh_ids_shape, {o}, "object_ids"},
      {"scales", &t.scales_shape, {o, 3}, "object_ids"},
      {"poses", &t.poses_shape, {o, 4, 4}, "object_ids"},
      {"fixture_poses", &t.fixture_poses_shape, {f, 4, 4}, "fixture_kinds"},
      {"fixture_extents", &t.fixture_extents_shape, {f, 3}, "fixture_kinds"},
  };
  for (const Expected& e : expected)
    if (*e.shape != e.want)
      fail(where + "/" + e.name,
           "shape " + py_shape(*e.shape) + ", expected " + py_shape(e.want) + " (as many rows as " + e.rows + ")");
  check_finite(t.scales, t.scales_shape, where + "/scales");
  check_finite(t.poses, t.poses_shape, where + "/poses");
  check_finite(t.fixture_poses, t.fixture_poses_shape, where + "/fixture_poses");
  check_finite(t.fixture_extents, t.fixture_extents_shape, where + "/fixture_extents");
  for (const auto& [name, ids] : {std::pair<const char*, const std::vector<std::int32_t>*>{"object_ids", &t.object_ids},
                                  {"mesh_ids", &t.mesh_ids}})
    for (std::size_t i = 0; i < ids->size(); ++i)
      if ((*ids)[i] < 0 || (*ids)[i] > kMaxObjectId)
        fail(where + "/" + name, "value " + std::to_string((*ids)[i]) + " of row " + std::to_string(i) +
                                     " outside [0, " + std::to_string(kMaxObjectId) + "]");
  for (const auto& [name, values, shape] :
       {std::tuple<const char*, const std::vector<double>*, const std::vector<std::size_t>*>{"scales", &t.scales,
                                                                                             &t.scales_shape},
        {"fixture_extents", &t.fixture_extents, &t.fixture_extents_shape}})
    for (std::size_t i = 0; i < values->size(); ++i)
      if (!((*values)[i] > 0))
        fail(where + "/" + name,
             "value " + py_float((*values)[i]) + " at index " + index_text(i, *shape) + " is not positive");
  std::string why;
  long bad = first_not_rigid(t.poses, o, &why);
  if (bad >= 0) fail(where + "/poses", "row " + std::to_string(bad) + " is not a rigid transform: " + why);
  bad = first_not_rigid(t.fixture_poses, f, &why);
  if (bad >= 0) fail(where + "/fixture_poses", "row " + std::to_string(bad) + " is not a rigid transform: " + why);
  for (std::size_t j = 0; j < t.fixture_kinds.size(); ++j) {
    const std::string& kind = t.fixture_kinds[j];
    const bool padded = !kind.empty() && (std::isspace(static_cast<unsigned char>(kind.front())) ||
                                          std::isspace(static_cast<unsigned char>(kind.back())));
    if (kind.empty() || padded || kind.find('\0') != std::string::npos)
      fail(where + "/fixture_kinds",
           "row " + std::to_string(j) + " is " + py_repr(kind) + ", expected a non-empty name");
  }
  if (scene != nullptr) {
    const std::set<std::int32_t> known(t.object_ids.begin(), t.object_ids.end());
    for (const auto& [name, ids] :
         {std::pair<const char*, const std::vector<std::int32_t>*>{"object_ids", &scene->object_ids},
          {"grasp_object_ids", &scene->grasp_object_ids}}) {
      std::set<std::int32_t> missing;
      for (std::int32_t id : *ids)
        if (id >= 0 && id < kFixtureIdBegin && !known.count(id)) missing.insert(id);
      if (!missing.empty()) {
        std::string list = "[";
        for (auto it = known.begin(); it != known.end(); ++it)
          list += (it == known.begin() ? "" : ", ") + std::to_string(*it);
        fail(where + "/object_ids",
             list + "] lacks object id " + std::to_string(*missing.begin()) + ", which the scene's " + name + " use");
      }
    }
  }
}

void validate_scene(const SceneArrays& s, const std::string& where) {
  auto shape_is = [](const std::vector<std::size_t>& shape, const std::vector<std::size_t>& want) {
    return shape == want;
  };
  const bool points_ok = s.points_shape.size() == 2 && s.points_shape[1] == 3;
  if (!points_ok) fail(where + "/points", "bad shape " + py_shape(s.points_shape));
  const std::size_t p = s.points_shape[0];
  if (!shape_is(s.object_ids_shape, {p}))
    fail(where + "/object_ids", "bad shape " + py_shape(s.object_ids_shape) + ", expected " + py_shape({p}));
  if (!shape_is(s.segmentation_shape, {p}))
    fail(where + "/segmentation", "bad shape " + py_shape(s.segmentation_shape));
  if (!shape_is(s.robot_base_pose_shape, {4, 4}))
    fail(where + "/robot_base_pose", "bad shape " + py_shape(s.robot_base_pose_shape));
  if (!shape_is(s.table_plane_shape, {4})) fail(where + "/table_plane", "bad shape " + py_shape(s.table_plane_shape));
  if (!(s.grasps_shape.size() == 2 && s.grasps_shape[1] == 17))
    fail(where + "/grasps", "bad shape " + py_shape(s.grasps_shape));
  const std::size_t g = s.grasps_shape[0];
  if (!shape_is(s.grasp_object_ids_shape, {g}))
    fail(where + "/grasp_object_ids", "shape " + py_shape(s.grasp_object_ids_shape) + ", expected " + py_shape({g}));
  // P may be 0 only if the scene has no objects, hence no grasps.
  if (p == 0 && g > 0) fail(where + "/points", "empty cloud in a scene with grasps");
  check_finite(s.points, s.points_shape, where + "/points");
  check_finite(s.robot_base_pose, s.robot_base_pose_shape, where + "/robot_base_pose");
  check_finite(s.table_plane, s.table_plane_shape, where + "/table_plane");
  check_finite(s.grasps, s.grasps_shape, where + "/grasps");

  // Object ids: -1 table, 0..87 objects, 1001.. fixtures of the truth group (1000 is the table's own slot).
  const long last_fixture =
      s.truth ? kFixtureIdBegin + static_cast<long>(s.truth->fixture_kinds.size()) - 1 : kMaxFixtureId;
  for (std::size_t i = 0; i < p; ++i) {
    const long id = s.object_ids[i];
    if (id < -1 || (id > kMaxObjectId && (id <= kFixtureIdBegin || id > last_fixture))) {
      const std::string fixtures = last_fixture > kFixtureIdBegin
                                       ? "[" + std::to_string(kFixtureIdBegin + 1) + ", " +
                                             std::to_string(last_fixture) + "] (" +
                                             (s.truth ? "the truth group's fixtures)" : "fixture ids)")
                                       : std::string("no fixture ids (the truth group has only the table)");
      fail(where + "/object_ids", "value " + std::to_string(id) + " at point " + std::to_string(i) + " outside [-1, " +
                                      std::to_string(kMaxObjectId) + "] and " + fixtures);
    }
  }
  for (std::size_t i = 0; i < p; ++i)
    if (s.segmentation[i] > kSegFixture)
      fail(where + "/segmentation",
           "value " + std::to_string(s.segmentation[i]) + " at point " + std::to_string(i) + " outside {0, 1, 2}");
  for (std::size_t i = 0; i < p; ++i) {
    const std::int32_t id = s.object_ids[i];
    const std::uint8_t implied = id >= kFixtureIdBegin ? kSegFixture : (id >= 0 ? kSegObject : kSegTable);
    if (s.segmentation[i] != implied)
      fail(where + "/segmentation", "point " + std::to_string(i) + " has segmentation " +
                                        std::to_string(s.segmentation[i]) + " but object id " + std::to_string(id) +
                                        " (0 table = -1, 1 object = 0-" + std::to_string(kMaxObjectId) +
                                        ", 2 fixture = " + std::to_string(kFixtureIdBegin + 1) + "+)");
  }
  {
    const Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>> pose(s.robot_base_pose.data());
    const Eigen::Matrix3d r = pose.topLeftCorner<3, 3>();
    const bool last_ok = (pose.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() <= 1e-8;
    const bool rotation_ok =
        (r * r.transpose() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() <= 1e-5 && r.determinant() > 0;
    if (!last_ok || !rotation_ok)
      fail(where + "/robot_base_pose", "not a rigid transform: " + matrix_list(s.robot_base_pose.data(), 4, 4));
  }
  {
    const Eigen::Vector3d n(s.table_plane[0], s.table_plane[1], s.table_plane[2]);
    if (std::abs(n.norm() - 1.0) > 1e-5)
      fail(where + "/table_plane", "normal " + vector_list(s.table_plane.data(), 3) + " is not unit length");
  }
  for (std::size_t i = 0; i < g; ++i) {
    const float* row = s.grasps.data() + 17 * i;
    const double col = row[16];
    if (col < -0.5 || col > kMaxObjectId + 0.5)
      fail(where + "/grasps", "object id " + py_float(col) + " of row " + std::to_string(i) + " outside [0, " +
                                  std::to_string(kMaxObjectId) + "]");
    if (static_cast<std::int64_t>(std::nearbyint(col)) != s.grasp_object_ids[i])
      fail(where + "/grasp_object_ids", "row " + std::to_string(i) + " is " + std::to_string(s.grasp_object_ids[i]) +
                                            " but grasps[" + std::to_string(i) + ",16] is " + py_float32(row[16]));
    if (!(row[0] > 0.0f) || row[0] > static_cast<float>(kMaxScore + 1e-5))
      fail(where + "/grasps", "score " + py_float32(row[0]) + " of row " + std::to_string(i) + " outside (0, 1.1]");
    if (row[1] < 0.0f || row[1] > static_cast<float>(kMaxOpeningM + 1e-5))
      fail(where + "/grasps", "width " + py_float32(row[1]) + " of row " + std::to_string(i) + " outside [0, 0.08]");
    Eigen::Matrix3d r;
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) r(a, b) = row[4 + 3 * a + b];
    const double err = (r * r.transpose() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
    const double det = r.determinant();
    if (err > 1e-3 || det < 0)
      fail(where + "/grasps", "row " + std::to_string(i) + " rotation is not a rotation (orthogonality error " +
                                  fmt("%.2g", err) + ", det " + fmt("%.3g", det) + ")");
  }
  if (s.truth) validate_truth(*s.truth, where + "/truth", &s);
}

}  // namespace mofeas::io
