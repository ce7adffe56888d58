// SPDX-License-Identifier: Apache-2.0
// Bindings for mofeas::labelling: settings and the batch labeller over one scene.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <cmath>

#include "mofeas/common/error.hpp"
#include "mofeas/labelling/batch.hpp"
#include "mofeas/labelling/labeller.hpp"
#include "numpy_convert.hpp"
#include "scene_convert.hpp"

namespace mofeas::bindings {

std::shared_ptr<const collision::RobotGeometry> geometry_for(const std::shared_ptr<robot::RobotModel>& model);

using labelling::LabelSettings;

void bind_labelling(py::module_& m) {
  // The label file's codes, bound from their one home (labeller.hpp). mofeas.io keeps its own names so that it
  // imports without this extension; tests/python/test_labels.py checks the two agree.
  py::enum_<labelling::FailureStage>(m, "FailureStage", "failure_stage codes of a label file")
      .value("NONE", labelling::FailureStage::kNone)
      .value("IK", labelling::FailureStage::kIk)
      .value("PREGRASP_IK", labelling::FailureStage::kPregraspIk)
      .value("PATH", labelling::FailureStage::kPath)
      .value("APPROACH_COLLISION", labelling::FailureStage::kApproachCollision)
      .value("INVALID_INPUT", labelling::FailureStage::kInvalidInput);
  py::enum_<labelling::Cause>(m, "Cause", "cause_class codes of a label file")
      .value("NONE", labelling::Cause::kNone)
      .value("TARGET", labelling::Cause::kTarget)
      .value("DISTRACTOR", labelling::Cause::kDistractor)
      .value("FIXTURE", labelling::Cause::kFixture)
      .value("TABLE", labelling::Cause::kTable)
      .value("SELF", labelling::Cause::kSelf)
      .value("KINEMATICS", labelling::Cause::kKinematics)
      .value("BUDGET", labelling::Cause::kBudget)
      .value("INVALID_INPUT", labelling::Cause::kInvalidInput);
  {
    py::list stages, causes;
    for (int k = 0; k <= static_cast<int>(labelling::FailureStage::kInvalidInput); ++k)
      stages.append(labelling::to_string(static_cast<labelling::FailureStage>(k)));
    for (int k = 0; k <= static_cast<int>(labelling::Cause::kInvalidInput); ++k)
      causes.append(labelling::to_string(static_cast<labelling::Cause>(k)));
    m.attr("FAILURE_STAGES") = py::tuple(stages);
    m.attr("CAUSE_CLASSES") = py::tuple(causes);
    m.attr("TIMED_STAGES") = labelling::kStageCount;
  }

  py::class_<LabelSettings>(m, "LabelSettings", "Every labeller knob (see docs/labeller.md).")
      .def(py::init<>())
      .def_readwrite("planner", &LabelSettings::planner)
      .def_readwrite("ik", &LabelSettings::ik)
      .def_readwrite("pregrasp_standoff_m", &LabelSettings::pregrasp_standoff_m)
      .def_readwrite("approach_steps", &LabelSettings::approach_steps)
      .def_readwrite("max_approach_joint_step_rad", &LabelSettings::max_approach_joint_step_rad)
      .def_readwrite("epsilon_m", &LabelSettings::epsilon_m)
      .def_property(
          "target_exclusion", [](const LabelSettings& s) { return labelling::to_string(s.target_exclusion); },
          [](LabelSettings& s, const std::string& name) {
            s.target_exclusion = labelling::target_exclusion_from_string(name);
          },
          "'jaw' (default) or 'ball' (the paper's epsilon-ball); docs/labeller.md")
      .def_readwrite("target_clearance_m", &LabelSettings::target_clearance_m)
      .def_readwrite("ik_candidates", &LabelSettings::ik_candidates)
      .def_readwrite("scene_resolution_m", &LabelSettings::scene_resolution_m)
      .def_readwrite("scene_distance_field_margin_m", &LabelSettings::scene_distance_field_margin_m)
      .def_readwrite("use_table_plane", &LabelSettings::use_table_plane)
      .def_readwrite("table_clearance_m", &LabelSettings::table_clearance_m)
      .def_readwrite("drop_table_points", &LabelSettings::drop_table_points)
      .def_readwrite("self_collision", &LabelSettings::self_collision)
      .def_readwrite("leaf_test", &LabelSettings::leaf_test)
      .def_readwrite("keep_trajectory", &LabelSettings::keep_trajectory)
      .def("validate", &LabelSettings::validate)
      .def("to_json", &LabelSettings::to_json);

  m.def(
      "jaw_region",
      [](const std::shared_ptr<robot::RobotModel>& model, double opening_m) {
        const collision::JawRegion jaw = collision::jaw_region(*geometry_for(model), opening_m);
        py::dict out;
        out["half_breadth_m"] = jaw.half_breadth_m;
        out["half_gap_m"] = jaw.half_gap_m;
        out["palm_z_m"] = jaw.palm_z_m;
        out["tip_z_m"] = jaw.tip_z_m;
        return out;
      },
      py::arg("robot"), py::arg("opening_m"),
      "The region the open jaw closes over, in the TCP frame (the jaw rule's exclusion; docs/labeller.md): "
      "|x| <= half_breadth_m, |y| < half_gap_m, palm_z_m < z <= tip_z_m.");

  m.def(
      "jaw_region_contains",
      [](const std::shared_ptr<robot::RobotModel>& model, const py::handle& grasps_in, const py::handle& points_in) {
        auto grasps = as_float64(grasps_in, "grasps", {-1, 17});
        auto points = as_float64(points_in, "points", {-1, 3});
        const py::ssize_t g = grasps.shape(0), p = points.shape(0);
        py::array_t<bool> out({g, p});
        auto geometry = geometry_for(model);
        auto dst = out.mutable_unchecked<2>();
        auto pts = points.unchecked<2>();
        for (py::ssize_t i = 0; i < g; ++i) {
          float row[17];
          for (int k = 0; k < 17; ++k) row[k] = static_cast<float>(grasps.at(i, k));
          const labelling::Grasp grasp = labelling::Grasp::from_row(row);
          const std::string error = grasp.validation_error(model->max_opening());
          if (!error.empty()) throw InvalidInput("grasps[" + std::to_string(i) + "]: " + error);
          // As the labeller does (Labeller::label): the opening is the width capped at the hand's maximum.
          const collision::JawRegion jaw =
              collision::jaw_region(*geometry, std::min(grasp.width, model->max_opening()));
          const Eigen::Isometry3d tcp_from_table = labelling::grasp_tcp_pose(grasp).inverse();
          for (py::ssize_t j = 0; j < p; ++j)
            dst(i, j) = jaw.contains(tcp_from_table * Eigen::Vector3d(pts(j, 0), pts(j, 1), pts(j, 2)));
        }
        return out;
      },
      py::arg("robot"), py::arg("grasps"), py::arg("points"),
      "Which points [P, 3] (table frame) lie in each grasp's [G, 17] jaw region: the labeller's own grasp -> TCP "
      "rule, opening and JawRegion::contains, as the jaw rule removes a target's points. Returns bool [G, P]. "
      "The grasp rows go through float32, as a shard stores them.");

  m.def(
      "cheap_checks",
      [](const std::shared_ptr<robot::RobotModel>& model, const py::handle& cloud_points, const py::handle& object_ids,
         const py::handle& grasps, const py::handle& base_pose, const py::handle& table_plane, std::uint64_t seed,
         const std::string& shard_name, const std::string& scene_key, const LabelSettings& settings) {
        settings.validate();
        labelling::SceneInput input =
            scene_input(cloud_points, object_ids, grasps, base_pose, table_plane, /*require_finite_points=*/true);
        const py::ssize_t g = static_cast<py::ssize_t>(input.grasps.size());
        py::array_t<bool> ik(g), at_grasp(g), at_pregrasp(g), valid(g);
        std::vector<labelling::CheapChecks> checks(g);
        {
          py::gil_scoped_release release;
          auto geometry = geometry_for(model);
          collision::CheckerSettings checker_settings;
          checker_settings.self_collision = settings.self_collision;
          checker_settings.leaf_test = settings.leaf_test;
          labelling::CheckerValidity validity(geometry, labelling::build_obstacles(input, settings), checker_settings);
          labelling::Labeller labeller(model, settings);
          for (py::ssize_t i = 0; i < g; ++i)
            checks[i] = labeller.cheap_checks(
                input.grasps[i], input.base_pose, validity,
                labelling::grasp_seed(seed, shard_name, scene_key, static_cast<std::uint64_t>(i)));
        }
        for (py::ssize_t i = 0; i < g; ++i) {
          valid.mutable_at(i) = checks[i].valid;
          ik.mutable_at(i) = checks[i].ik;
          at_grasp.mutable_at(i) = checks[i].gripper_at_grasp;
          at_pregrasp.mutable_at(i) = checks[i].gripper_at_pregrasp;
        }
        py::dict out;
        out["valid"] = valid;
        out["ik"] = ik;
        out["gripper_at_grasp"] = at_grasp;
        out["gripper_at_pregrasp"] = at_pregrasp;
        return out;
      },
      py::arg("robot"), py::arg("cloud_points"), py::arg("object_ids"), py::arg("grasps"), py::arg("base_pose"),
      py::arg("table_plane") = py::none(), py::arg("seed") = 0, py::arg("shard_name") = "", py::arg("scene_key") = "",
      py::arg("settings") = LabelSettings{},
      "The non-learned baseline's checks per grasp [G, 17] (table frame): grasp IK from home, and the gripper "
      "alone at the grasp and at the pre-grasp under the settings' target exclusion. No planning.");

  // The grasp -> TCP -> pre-grasp rule (labelling::tcp_pose, its one home) for Python: mofeas.grasp calls these.
  m.attr("TCP_TO_PAD_END_M") = labelling::kTcpToPadEndM;
  m.def("grasp_to_tcp_rotation", &labelling::grasp_to_tcp_rotation,
        "R_gt: the TCP axes in the grasp frame (TCP x = -grasp z, TCP y = grasp y, TCP z = grasp x).");
  m.def(
      "grasp_tcp_poses",
      [](const py::handle& grasps_in, double standoff_m) {
        auto grasps = as_float64(grasps_in, "grasps", {-1, 17});
        const py::ssize_t g = grasps.shape(0);
        py::array_t<double> out({g, py::ssize_t{4}, py::ssize_t{4}});
        auto dst = out.mutable_unchecked<3>();
        for (py::ssize_t i = 0; i < g; ++i) {
          float row[17];  // as the labeller reads a shard: float32 rows
          for (int k = 0; k < 17; ++k) row[k] = static_cast<float>(grasps.at(i, k));
          const labelling::Grasp grasp = labelling::Grasp::from_row(row);
          const Eigen::Matrix4d m4 = labelling::pregrasp_tcp_pose(grasp, standoff_m).matrix();
          for (int r = 0; r < 4; ++r)
            for (int c = 0; c < 4; ++c) dst(i, r, c) = m4(r, c);
        }
        return out;
      },
      py::arg("grasps"), py::arg("standoff_m") = 0.0,
      "The labeller's TCP poses [G, 4, 4] of 17-float grasp rows [G, 17] (read as float32, as from a shard), moved "
      "back by standoff_m along the approach (the pre-grasp at the labeller's standoff).");
  m.def(
      "tcp_poses",
      [](const py::handle& rotation_in, const py::handle& translation_in, const py::handle& depth_in,
         double standoff_m) {
        auto rotation = as_float64(rotation_in, "rotation", {-1, 3, 3});
        const py::ssize_t g = rotation.shape(0);
        auto translation = as_float64(translation_in, "translation", {g, 3});
        auto depth = as_float64(depth_in, "depth", {g});
        py::array_t<double> out({g, py::ssize_t{4}, py::ssize_t{4}});
        auto dst = out.mutable_unchecked<3>();
        for (py::ssize_t i = 0; i < g; ++i) {
          Eigen::Matrix3d r;
          for (int a = 0; a < 3; ++a)
            for (int b = 0; b < 3; ++b) r(a, b) = rotation.at(i, a, b);
          const Eigen::Vector3d t(translation.at(i, 0), translation.at(i, 1), translation.at(i, 2));
          const Eigen::Matrix4d m4 = labelling::tcp_pose(r, t, depth.at(i), standoff_m).matrix();
          for (int a = 0; a < 4; ++a)
            for (int b = 0; b < 4; ++b) dst(i, a, b) = m4(a, b);
        }
        return out;
      },
      py::arg("rotation"), py::arg("translation"), py::arg("depth"), py::arg("standoff_m") = 0.0,
      "The same rule on grasp parts in float64 (rotation [G, 3, 3], translation [G, 3], depth [G]).");

  m.def("grasp_seed", &labelling::grasp_seed, py::arg("run_seed"), py::arg("shard_name"), py::arg("scene_key"),
        py::arg("grasp_index"), "The labeller's stable per-grasp seed.");

  m.def(
      "label",
      [](const std::shared_ptr<robot::RobotModel>& model, const py::handle& cloud_points, const py::handle& object_ids,
         const py::handle& grasps, const py::handle& base_pose, const py::handle& table_plane, std::uint64_t seed,
         const std::string& shard_name, const std::string& scene_key, const LabelSettings& settings, int threads) {
        labelling::SceneInput input =
            scene_input(cloud_points, object_ids, grasps, base_pose, table_plane, /*require_finite_points=*/true);
        const py::ssize_t g = static_cast<py::ssize_t>(input.grasps.size());
        std::vector<std::vector<std::uint64_t>> seeds(1);
        for (py::ssize_t i = 0; i < g; ++i)
          seeds[0].push_back(labelling::grasp_seed(seed, shard_name, scene_key, static_cast<std::uint64_t>(i)));
        std::vector<std::vector<labelling::GraspLabel>> labels;
        {
          py::gil_scoped_release release;
          auto geometry = geometry_for(model);
          labels = labelling::label_batch(geometry, {input}, seeds, settings, threads);
        }
        const auto& l = labels[0];
        py::array_t<bool> feasible(g);
        py::array_t<std::uint8_t> stage(g);
        py::array_t<std::int32_t> iterations(g);
        py::array_t<std::uint64_t> seed_out(g);
        py::array_t<double> seconds({g, static_cast<py::ssize_t>(labelling::kStageCount)});
        py::array_t<std::int64_t> offsets(g + 1);
        std::size_t total = 0;
        offsets.mutable_at(0) = 0;
        for (py::ssize_t i = 0; i < g; ++i) {
          feasible.mutable_at(i) = l[i].feasible;
          stage.mutable_at(i) = static_cast<std::uint8_t>(l[i].failure_stage);
          iterations.mutable_at(i) = l[i].iterations;
          seed_out.mutable_at(i) = l[i].seed;
          for (int k = 0; k < labelling::kStageCount; ++k) seconds.mutable_at(i, k) = l[i].stage_seconds[k];
          total += l[i].trajectory.size();
          offsets.mutable_at(i + 1) = static_cast<std::int64_t>(total);
        }
        py::array_t<double> trajectory({static_cast<py::ssize_t>(total), static_cast<py::ssize_t>(model->dof())});
        std::size_t row_index = 0;
        for (const auto& label : l)
          for (const Eigen::VectorXd& q : label.trajectory) {
            for (int j = 0; j < model->dof(); ++j) trajectory.mutable_at(row_index, j) = q[j];
            ++row_index;
          }
        py::dict out;
        py::list messages;
        for (const auto& label : l) messages.append(label.message);
        py::array_t<std::uint8_t> cause_class(g);
        py::array_t<std::int16_t> cause_link(g), cause_step(g);
        py::array_t<std::int32_t> cause_object(g);
        py::array_t<double> cause_q({g, static_cast<py::ssize_t>(model->dof())});
        for (py::ssize_t i = 0; i < g; ++i) {
          cause_class.mutable_at(i) = static_cast<std::uint8_t>(l[i].cause);
          cause_link.mutable_at(i) = static_cast<std::int16_t>(l[i].cause_link);
          cause_object.mutable_at(i) = l[i].cause_object;
          cause_step.mutable_at(i) = static_cast<std::int16_t>(l[i].cause_step);
          for (int j = 0; j < model->dof(); ++j)
            cause_q.mutable_at(i, j) = l[i].cause_q.size() == model->dof() ? l[i].cause_q[j] : std::nan("");
        }
        out["cause_class"] = cause_class;
        out["cause_link"] = cause_link;
        out["cause_object"] = cause_object;
        out["cause_step"] = cause_step;
        out["cause_q"] = cause_q;
        if (settings.planner.keep_trees) {  // per grasp: (tcp [V, 3] base frame, parent [V], tag [V])
          py::list trees;
          for (const auto& label : l) {
            const py::ssize_t v = static_cast<py::ssize_t>(label.tree_tcp.size());
            py::array_t<double> tcp({v, static_cast<py::ssize_t>(3)});
            py::array_t<std::int32_t> parent(v), tag(v);
            for (py::ssize_t k = 0; k < v; ++k) {
              for (int c = 0; c < 3; ++c) tcp.mutable_at(k, c) = label.tree_tcp[k][c];
              parent.mutable_at(k) = label.tree_parent[k];
              tag.mutable_at(k) = label.tree_tag[k];
            }
            trees.append(py::make_tuple(tcp, parent, tag));
          }
          out["trees"] = trees;
        }
        out["feasible"] = feasible;
        out["failure_stage"] = stage;
        out["iterations"] = iterations;
        out["seed"] = seed_out;
        out["stage_seconds"] = seconds;
        out["trajectory_offsets"] = offsets;
        out["trajectory"] = trajectory;
        out["messages"] = messages;
        py::array_t<bool> capped(g);
        for (py::ssize_t i = 0; i < g; ++i) capped.mutable_at(i) = l[i].capped;
        out["capped"] = capped;
        return out;
      },
      py::arg("robot"), py::arg("cloud_points"), py::arg("object_ids"), py::arg("grasps"), py::arg("base_pose"),
      py::arg("table_plane") = py::none(), py::arg("seed") = 0, py::arg("shard_name") = "", py::arg("scene_key") = "",
      py::arg("settings") = LabelSettings{}, py::arg("threads") = 1,
      "Labels grasps [G, 17] (table frame) in one scene. Returns a dict of arrays. The GIL is released.");
}

}  // namespace mofeas::bindings
