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

namespace {

using cascade::Cascade;
using cascade::CascadeResult;
using cascade::CascadeSettings;
using cascade::CascadeStats;
using cascade::ModelInfo;
using cascade::PlannerCall;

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

  py::class_<ModelInfo>(m, "ModelInfo", "The export metadata of a model file (docs/models.md); read-only.")
      .def_readonly("path", &ModelInfo::path)
      .def_readonly("family", &ModelInfo::family, "nnet, conv3d or ptx.")
      .def_readonly("descriptor_version", &ModelInfo::descriptor_version)
      .def_readonly("threshold", &ModelInfo::threshold, "The frozen logit threshold.")
      .def_readonly("canonicalization", &ModelInfo::canonicalization, "none or target_azimuth.")
      .def_readonly("training_data_hash", &ModelInfo::training_data_hash)
      .def_readonly("torch_version", &ModelInfo::torch_version)
      .def_readonly("mofeas_version", &ModelInfo::mofeas_version)
      .def_readonly("amortized", &ModelInfo::amortized, "The module encodes a scene once (encode_scene).")
      .def_readonly("shared_sampling", &ModelInfo::shared_sampling,
                    "The module samples the cloud once per scene and shares it across targets.")
      .def_readonly("sample_points", &ModelInfo::sample_points, "Points its farthest-point sampling picks.")
      .def_readonly("metadata_json", &ModelInfo::metadata_json, "The raw metadata.")
      .def("__repr__", [](const ModelInfo& i) {
        return "ModelInfo(family=" + i.family + ", threshold=" + std::to_string(i.threshold) + ", path=" + i.path + ")";
      });

  py::class_<CascadeStats>(m, "CascadeStats", "What find_feasible spent; read-only.")
      .def_readonly("candidates", &CascadeStats::candidates, "Grasps given.")
      .def_readonly("candidates_dropped", &CascadeStats::candidates_dropped, "Below tau (prefilter / both).")
      .def_readonly("planner_calls", &CascadeStats::planner_calls)
      .def_readonly("feasible_found", &CascadeStats::feasible_found)
      .def_readonly("classifier_seconds", &CascadeStats::classifier_seconds, "Scoring, preprocessing included.")
      .def_readonly("planner_seconds", &CascadeStats::planner_seconds, "The labeller's four stages, all calls.")
      .def_readonly("total_seconds", &CascadeStats::total_seconds, "Wall clock of the whole call.");

  py::class_<PlannerCall>(m, "PlannerCall", "One planner call of find_feasible, with its verdict; read-only.")
      .def_readonly("grasp_index", &PlannerCall::grasp_index, "Index into the scene's grasps.")
      .def_readonly("logit", &PlannerCall::logit)
      .def_property_readonly(
          "feasible", [](const PlannerCall& c) { return c.label.feasible; }, "The labeller's verdict.")
      .def_property_readonly(
          "failure_stage", [](const PlannerCall& c) { return static_cast<int>(c.label.failure_stage); },
          "The label file's failure_stage code (FailureStage).")
      .def_property_readonly(
          "iterations", [](const PlannerCall& c) { return c.label.iterations; }, "RRT-Connect iterations.")
      .def_property_readonly(
          "seed", [](const PlannerCall& c) { return c.label.seed; }, "The grasp's planner seed.")
      .def_property_readonly(
          "seconds", [](const PlannerCall& c) { return c.label.total_seconds(); }, "The four stages' time.")
      .def_property_readonly(
          "message", [](const PlannerCall& c) { return c.label.message; }, "Why invalid input (empty otherwise).")
      .def_property_readonly(
          "trajectory",
          [](const PlannerCall& c) {
            const py::ssize_t dof = c.label.trajectory.empty() ? 7 : c.label.trajectory.front().size();
            return rows_to_numpy(c.label.trajectory, dof);
          },
          "(T, dof) float64 when feasible (home ... grasp), no rows otherwise.")
      .def("__repr__", [](const PlannerCall& c) {
        return "PlannerCall(grasp_index=" + std::to_string(c.grasp_index) +
               ", feasible=" + (c.label.feasible ? "True" : "False") + ")";
      });

  py::class_<CascadeResult>(m, "CascadeResult", "The result of find_feasible; read-only.")
      .def_property_readonly(
          "logits", [](const CascadeResult& r) { return to_numpy(r.logits); }, "(G,) float32, one per grasp.")
      .def_readonly("order", &CascadeResult::order, "The retained candidates, in verification order.")
      .def_readonly("calls", &CascadeResult::calls, "The PlannerCalls made, in order (a prefix of order).")
      .def_readonly("feasible", &CascadeResult::feasible, "Indices into calls of the verified feasible grasps.")
      .def_readonly("stats", &CascadeResult::stats, "CascadeStats")
      .def_readonly("stopped", &CascadeResult::stopped, "A stop request ended verification early.")
      .def("__repr__", [](const CascadeResult& r) {
        return "CascadeResult(candidates=" + std::to_string(r.stats.candidates) +
               ", planner_calls=" + std::to_string(r.stats.planner_calls) +
               ", feasible=" + std::to_string(r.feasible.size()) + ")";
      });

  py::class_<Cascade, std::shared_ptr<Cascade>>(m, "Cascade",
                                                "A TorchScript GraspFC classifier + the labeller as verifier "
                                                "(thread-safe: see cascade.hpp).")
      .def_static(
          "load",
          [](const std::string& path, const CascadeSettings& settings, const py::object& robot) {
            std::shared_ptr<const collision::RobotGeometry> geometry;
            if (!robot.is_none())
              geometry = collision::shared_geometry(robot.cast<std::shared_ptr<robot::RobotModel>>());
            py::gil_scoped_release release;
            return std::make_shared<Cascade>(Cascade::load(path, settings, geometry));
          },
          py::arg("path"), py::arg_v("settings", CascadeSettings{}, "CascadeSettings()"), py::arg("robot") = py::none())
      .def_property_readonly("info", &Cascade::info, "The model file's export metadata (ModelInfo).")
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
            return result;
          },
          py::arg("cloud_points"), py::arg("object_ids"), py::arg("grasps"), py::arg("base_pose"),
          py::arg("table_plane") = py::none(), py::arg("k") = 1, py::arg("seeds") = py::none(),
          "Score, order, verify with the labeller until k feasible (k <= 0: all retained) -> CascadeResult.")
      .def_static("set_torch_threads", &Cascade::set_torch_threads, py::arg("threads"));
}

}  // namespace mofeas::bindings
