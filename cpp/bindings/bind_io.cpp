// SPDX-License-Identifier: Apache-2.0
// The shard schema's one check, for mofeas.io (docs/shard-format.md).
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "mofeas/io/shard_io.hpp"
#include "mofeas/io/shard_schema.hpp"

namespace py = pybind11;

namespace mofeas::bindings {
namespace {

// A numpy array as a flat C-order vector of T (values converted, as the reader's memory type would) and
// its shape.
template <typename T>
std::vector<T> flat(const py::handle& value, std::vector<std::size_t>* shape) {
  auto array = py::array_t<T, py::array::c_style | py::array::forcecast>::ensure(value);
  if (!array) throw py::type_error("expected an array");
  shape->assign(array.shape(), array.shape() + array.ndim());
  return std::vector<T>(array.data(), array.data() + array.size());
}

io::SceneTruth truth_from(const py::handle& t) {
  io::SceneTruth out;
  out.object_ids = flat<std::int32_t>(t.attr("object_ids"), &out.object_ids_shape);
  out.mesh_ids = flat<std::int32_t>(t.attr("mesh_ids"), &out.mesh_ids_shape);
  out.scales = flat<double>(t.attr("scales"), &out.scales_shape);
  out.poses = flat<double>(t.attr("poses"), &out.poses_shape);
  out.fixture_kinds = t.attr("fixture_kinds").cast<std::vector<std::string>>();
  out.fixture_kinds_shape = {out.fixture_kinds.size()};
  out.fixture_poses = flat<double>(t.attr("fixture_poses"), &out.fixture_poses_shape);
  out.fixture_extents = flat<double>(t.attr("fixture_extents"), &out.fixture_extents_shape);
  return out;
}

io::SceneArrays scene_from(const py::handle& s) {
  io::SceneArrays a;
  a.points = flat<float>(s.attr("points"), &a.points_shape);
  a.object_ids = flat<std::int32_t>(s.attr("object_ids"), &a.object_ids_shape);
  a.segmentation = flat<std::uint8_t>(s.attr("segmentation"), &a.segmentation_shape);
  a.robot_base_pose = flat<double>(s.attr("robot_base_pose"), &a.robot_base_pose_shape);
  a.table_plane = flat<double>(s.attr("table_plane"), &a.table_plane_shape);
  a.grasps = flat<float>(s.attr("grasps"), &a.grasps_shape);
  a.grasp_object_ids = flat<std::int32_t>(s.attr("grasp_object_ids"), &a.grasp_object_ids_shape);
  const py::object truth = s.attr("truth");
  if (!truth.is_none()) a.truth = truth_from(truth);
  return a;
}

}  // namespace

void bind_io(py::module_& m) {
  py::dict schema;  // the schema's constants, one home (mofeas.io.shards reads them from here)
  schema["max_object_id"] = io::kMaxObjectId;
  schema["fixture_id_begin"] = io::kFixtureIdBegin;
  schema["max_fixture_id"] = io::kMaxFixtureId;
  schema["seg_table"] = io::kSegTable;
  schema["seg_object"] = io::kSegObject;
  schema["seg_fixture"] = io::kSegFixture;
  schema["max_opening_m"] = io::kMaxOpeningM;
  schema["max_score"] = io::kMaxScore;
  schema["max_dataset_elements"] = io::kMaxDatasetElements;
  m.attr("SHARD_SCHEMA") = schema;
  m.def(
      "check_shard",
      [](const std::string& path, const std::optional<std::string>& key) {
        io::read_shard(path, key ? &*key : nullptr);
      },
      py::arg("path"), py::arg("key") = py::none(),
      "The shard schema's one check (the C++ reader's): raises FileFormatError naming the file, object and value "
      "for anything the schema refuses. `key`: check only that scene (and the root).");
  m.def(
      "validate_shard_scene",
      [](const py::handle& scene, const std::string& where) { io::validate_scene(scene_from(scene), where); },
      py::arg("scene"), py::arg("where"),
      "mofeas.io.validate_scene's check of an in-memory ShardScene (the reader's value checks): raises "
      "InvalidInputError (a ValueError) naming `where`/<dataset> and the value.");
  m.def(
      "validate_shard_truth",
      [](const py::handle& truth, const std::string& where, const py::handle& scene) {
        const io::SceneTruth t = truth_from(truth);
        if (scene.is_none()) {
          io::validate_truth(t, where);
        } else {
          const io::SceneArrays a = scene_from(scene);
          io::validate_truth(t, where, &a);
        }
      },
      py::arg("truth"), py::arg("where"), py::arg("scene") = py::none(),
      "mofeas.io.validate_truth's check of a SceneTruth (with `scene`, also the ids the scene uses).");
}

}  // namespace mofeas::bindings
