// SPDX-License-Identifier: Apache-2.0
// Bindings for mofeas::cascade (built only with libtorch): conversion only; the GIL is released around
// scoring and verification.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>

#include "mofeas/cascade/cascade.hpp"
#include "mofeas/common/error.hpp"
#include "numpy_convert.hpp"
#include "scene_convert.hpp"

namespace mofeas::bindings {

std::shared_ptr<const collision::RobotGeometry> geometry_for(const std::shared_ptr<robot::RobotModel>& model);

namespace {

using cascade::Cascade;
using cascade::CascadeSettings;

cascade::ClassifierScene classifier_scene(const py::handle& points, const py::handle& segmentation) {
  auto p = as_float64(points, "points", {-1, 3}, /*require_finite=*/false);
  const py::ssize_t n = p.shape(0);
  auto s = as_float64(segmentation, "segmentation", {n});
  cascade::ClassifierScene scene;
  scene.points.resize(n, 3);
  scene.segmentation.resize(n);
  for (py::ssize_t i = 0; i < n; ++i) {
    for (int c = 0; c < 3; ++c) scene.points(i, c) = static_cast<float>(p.at(i, c));
    const double v = s.at(i);
    if (v != std::floor(v)) throw InvalidInput("segmentation[" + std::to_string(i) + "] is not an integer");
    scene.segmentation[i] = static_cast<std::int64_t>(v);
  }
  return scene;
}

cascade::GraspRows grasp_rows(const py::handle& grasps) {
  auto g = as_float64(grasps, "grasps", {-1, 17}, /*require_finite=*/false);
  cascade::GraspRows rows(g.shape(0), 17);
  for (py::ssize_t i = 0; i < g.shape(0); ++i)
    for (int c = 0; c < 17; ++c) rows(i, c) = static_cast<float>(g.at(i, c));
  return rows;
}

py::array_t<float> to_numpy(const std::vector<float>& v) {
  py::array_t<float> out(static_cast<py::ssize_t>(v.size()));
  std::copy(v.begin(), v.end(), out.mutable_data());
  return out;
}

py::dict result_dict(const cascade::CascadeResult& r) {
  py::dict stats;
  stats["candidates"] = r.stats.candidates;
  stats["candidates_dropped"] = r.stats.candidates_dropped;
  stats["planner_calls"] = r.stats.planner_calls;
  stats["feasible_found"] = r.stats.feasible_found;
  stats["classifier_seconds"] = r.stats.classifier_seconds;
  stats["planner_seconds"] = r.stats.planner_seconds;
  stats["total_seconds"] = r.stats.total_seconds;
  py::list calls;
  for (const cascade::PlannerCall& c : r.calls) {
    py::dict d;
    d["grasp_index"] = c.grasp_index;
    d["logit"] = c.logit;
    d["feasible"] = c.label.feasible;
    d["failure_stage"] = static_cast<int>(c.label.failure_stage);
    d["iterations"] = c.label.iterations;
    d["seed"] = c.label.seed;
    d["seconds"] = c.label.total_seconds();
    d["message"] = c.label.message;
    const int dof = c.label.trajectory.empty() ? 7 : static_cast<int>(c.label.trajectory.front().size());
    py::array_t<double> traj({static_cast<py::ssize_t>(c.label.trajectory.size()), static_cast<py::ssize_t>(dof)});
    for (std::size_t i = 0; i < c.label.trajectory.size(); ++i)
      for (int j = 0; j < dof; ++j) traj.mutable_at(i, j) = c.label.trajectory[i][j];
    d["trajectory"] = traj;
    calls.append(d);
  }
  py::dict out;
  out["logits"] = to_numpy(r.logits);
  out["order"] = r.order;
  out["calls"] = calls;
  out["feasible"] = r.feasible;
  out["stats"] = stats;
  return out;
}

}  // namespace

void bind_cascade(py::module_& m) {
  m.def("cascade_input_spec_json", &cascade::expected_input_spec_json,
        "The input spec the C++ cascade requires of model files (JSON).");
  py::class_<CascadeSettings>(m, "CascadeSettings", "Cascade knobs (mode, tau, batch size, labeller settings).")
      .def(py::init<>())
      .def_property(
          "mode", [](const CascadeSettings& s) { return cascade::to_string(s.mode); },
          [](CascadeSettings& s, const std::string& v) { s.mode = cascade::parse_mode(v); }, "prefilter, rank or both")
      .def_readwrite("threshold", &CascadeSettings::threshold, "tau on the logit; None = the model's threshold")
      .def_readwrite("batch_size", &CascadeSettings::batch_size)
      .def_readwrite("amortize_scene", &CascadeSettings::amortize_scene)
      .def_readwrite("native_sampling", &CascadeSettings::native_sampling)
      .def_readwrite("expected_family", &CascadeSettings::expected_family)
      .def_readwrite("label", &CascadeSettings::label)
      .def_readwrite("seed", &CascadeSettings::seed)
      .def("validate", &CascadeSettings::validate);

  py::class_<Cascade, std::shared_ptr<Cascade>>(m, "Cascade",
                                                "A TorchScript GraspFC classifier + the labeller as verifier "
                                                "(thread-safe: see cascade.hpp).")
      .def_static(
          "load",
          [](const std::string& path, const CascadeSettings& settings, const py::object& robot) {
            std::shared_ptr<const collision::RobotGeometry> geometry;
            if (!robot.is_none()) geometry = geometry_for(robot.cast<std::shared_ptr<robot::RobotModel>>());
            py::gil_scoped_release release;
            return std::make_shared<Cascade>(Cascade::load(path, settings, geometry));
          },
          py::arg("path"), py::arg("settings") = CascadeSettings{}, py::arg("robot") = py::none())
      .def_property_readonly("info",
                             [](const Cascade& c) {
                               const auto& i = c.info();
                               py::dict d;
                               d["path"] = i.path;
                               d["family"] = i.family;
                               d["descriptor_version"] = i.descriptor_version;
                               d["threshold"] = i.threshold;
                               d["canonicalization"] = i.canonicalization;
                               d["training_data_hash"] = i.training_data_hash;
                               d["torch_version"] = i.torch_version;
                               d["mofeas_version"] = i.mofeas_version;
                               d["amortized"] = i.amortized;
                               d["shared_sampling"] = i.shared_sampling;
                               d["sample_points"] = i.sample_points;
                               d["metadata_json"] = i.metadata_json;
                               return d;
                             })
      .def_property_readonly("threshold", &Cascade::threshold)
      .def_property_readonly("settings", &Cascade::settings)
      .def(
          "score",
          [](const Cascade& c, const py::handle& points, const py::handle& segmentation, const py::handle& grasps) {
            auto scene = classifier_scene(points, segmentation);
            auto rows = grasp_rows(grasps);
            std::vector<float> logits;
            {
              py::gil_scoped_release release;
              logits = c.score(scene, rows);
            }
            return to_numpy(logits);
          },
          py::arg("points"), py::arg("segmentation"), py::arg("grasps"),
          "Logits [B] of grasps [B, 17] against points [N, 3] / segmentation [N] (all robot base frame).")
      .def(
          "score_scene",
          [](const Cascade& c, const py::handle& cloud_points, const py::handle& object_ids, const py::handle& grasps,
             const py::handle& base_pose) {
            auto input =
                scene_input(cloud_points, object_ids, grasps, base_pose, py::none(), /*require_finite_points=*/false);
            std::vector<float> logits;
            {
              py::gil_scoped_release release;
              logits = c.score_scene(input);
            }
            return to_numpy(logits);
          },
          py::arg("cloud_points"), py::arg("object_ids"), py::arg("grasps"), py::arg("base_pose"),
          "Logits of every grasp of a shard scene (table frame; grouped by target object).")
      .def(
          "candidate_order",
          [](const Cascade& c, const std::vector<float>& logits) { return c.candidate_order(logits); },
          py::arg("logits"))
      .def(
          "find_feasible",
          [](const Cascade& c, const py::handle& cloud_points, const py::handle& object_ids, const py::handle& grasps,
             const py::handle& base_pose, const py::handle& table_plane, int k, const py::object& seeds) {
            auto input =
                scene_input(cloud_points, object_ids, grasps, base_pose, table_plane, /*require_finite_points=*/false);
            std::vector<std::uint64_t> seed_list;
            if (!seeds.is_none()) seed_list = seeds.cast<std::vector<std::uint64_t>>();
            cascade::CascadeResult result;
            {
              py::gil_scoped_release release;
              result = c.find_feasible(input, k, seeds.is_none() ? nullptr : &seed_list);
            }
            return result_dict(result);
          },
          py::arg("cloud_points"), py::arg("object_ids"), py::arg("grasps"), py::arg("base_pose"),
          py::arg("table_plane") = py::none(), py::arg("k") = 1, py::arg("seeds") = py::none(),
          "Score, order, verify with the labeller until k feasible (k <= 0: all retained). Returns a dict.")
      .def_static("set_torch_threads", &Cascade::set_torch_threads, py::arg("threads"));
}

}  // namespace mofeas::bindings
