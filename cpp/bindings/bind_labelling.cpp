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
#include "mofeas/labelling/shard_input.hpp"
#include "numpy_convert.hpp"
#include "scene_convert.hpp"

namespace mofeas::bindings {

using labelling::LabelSettings;

namespace {

/// What `label` returns: its labels as numpy arrays (SceneLabels in Python).
struct SceneLabelsResult {
  py::array_t<bool> feasible;
  py::array_t<std::uint8_t> failure_stage;
  py::array_t<std::int32_t> iterations;
  py::array_t<std::uint64_t> seed;
  py::array_t<double> stage_seconds;
  py::array_t<std::int64_t> trajectory_offsets;
  py::array_t<double> trajectory;
  py::list messages;
  py::array_t<std::uint8_t> cause_class;
  py::array_t<std::int16_t> cause_link;
  py::array_t<std::int32_t> cause_object;
  py::array_t<std::int16_t> cause_step;
  py::array_t<double> cause_q;
  py::array_t<bool> capped;
  py::object trees = py::none();
};

/// What `gripper_solids` returns (GripperSolids in Python).
struct GripperSolidsResult {
  std::string hand_link;
  std::vector<std::string> box_links;
  py::array_t<double> box_poses, box_half_extents, box_travel, hand_planes, hand_vertices, tcp_pose;
  py::array_t<bool> box_inside_hand;
};

/// What `cheap_checks` returns (CheapChecks in Python).
struct CheapChecksResult {
  py::array_t<bool> valid, ik, gripper_at_grasp, gripper_at_pregrasp;
};

SceneLabelsResult to_python(const std::vector<labelling::GraspLabel>& l, int dof, bool keep_trees) {
  const py::ssize_t g = static_cast<py::ssize_t>(l.size());
  SceneLabelsResult out;
  out.feasible = py::array_t<bool>(g);
  out.failure_stage = py::array_t<std::uint8_t>(g);
  out.iterations = py::array_t<std::int32_t>(g);
  out.seed = py::array_t<std::uint64_t>(g);
  out.stage_seconds = py::array_t<double>({g, static_cast<py::ssize_t>(labelling::kStageCount)});
  out.trajectory_offsets = py::array_t<std::int64_t>(g + 1);
  out.cause_class = py::array_t<std::uint8_t>(g);
  out.cause_link = py::array_t<std::int16_t>(g);
  out.cause_object = py::array_t<std::int32_t>(g);
  out.cause_step = py::array_t<std::int16_t>(g);
  out.cause_q = py::array_t<double>({g, static_cast<py::ssize_t>(dof)});
  out.capped = py::array_t<bool>(g);
  std::size_t total = 0;
  out.trajectory_offsets.mutable_at(0) = 0;
  for (py::ssize_t i = 0; i < g; ++i) {
    out.feasible.mutable_at(i) = l[i].feasible;
    out.failure_stage.mutable_at(i) = static_cast<std::uint8_t>(l[i].failure_stage);
    out.iterations.mutable_at(i) = l[i].iterations;
    out.seed.mutable_at(i) = l[i].seed;
    for (int k = 0; k < labelling::kStageCount; ++k) out.stage_seconds.mutable_at(i, k) = l[i].stage_seconds[k];
    total += l[i].trajectory.size();
    out.trajectory_offsets.mutable_at(i + 1) = static_cast<std::int64_t>(total);
    out.messages.append(l[i].message);
    out.cause_class.mutable_at(i) = static_cast<std::uint8_t>(l[i].cause);
    out.cause_link.mutable_at(i) = static_cast<std::int16_t>(l[i].cause_link);
    out.cause_object.mutable_at(i) = l[i].cause_object;
    out.cause_step.mutable_at(i) = static_cast<std::int16_t>(l[i].cause_step);
    for (int j = 0; j < dof; ++j)
      out.cause_q.mutable_at(i, j) = static_cast<int>(l[i].cause_q.size()) == dof ? l[i].cause_q[j] : std::nan("");
    out.capped.mutable_at(i) = l[i].capped;
  }
  out.trajectory = py::array_t<double>({static_cast<py::ssize_t>(total), static_cast<py::ssize_t>(dof)});
  std::size_t row = 0;
  for (const auto& label : l)
    for (const Eigen::VectorXd& q : label.trajectory) {
      for (int j = 0; j < dof; ++j) out.trajectory.mutable_at(row, j) = q[j];
      ++row;
    }
  if (keep_trees) {  // per grasp: (tcp [V, 3] base frame, parent [V], tag [V])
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
    out.trees = std::move(trees);
  }
  return out;
}

}  // namespace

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

  py::class_<collision::JawRegion>(m, "JawRegion",
                                   "The region the open jaw closes over, in the TCP frame (the jaw rule's exclusion; "
                                   "docs/labeller.md): |x| <= half_breadth_m, |y| < half_gap_m, palm_z_m < z <= "
                                   "tip_z_m.")
      .def_readonly("half_breadth_m", &collision::JawRegion::half_breadth_m)
      .def_readonly("half_gap_m", &collision::JawRegion::half_gap_m)
      .def_readonly("palm_z_m", &collision::JawRegion::palm_z_m)
      .def_readonly("tip_z_m", &collision::JawRegion::tip_z_m)
      .def(
          "contains", [](const collision::JawRegion& jaw, const Eigen::Vector3d& p_tcp) { return jaw.contains(p_tcp); },
          py::arg("p_tcp"))
      .def("__repr__", [](const collision::JawRegion& j) {
        return "JawRegion(half_breadth_m=" + std::to_string(j.half_breadth_m) +
               ", half_gap_m=" + std::to_string(j.half_gap_m) + ", palm_z_m=" + std::to_string(j.palm_z_m) +
               ", tip_z_m=" + std::to_string(j.tip_z_m) + ")";
      });
  m.def(
      "jaw_region",
      [](const std::shared_ptr<robot::RobotModel>& model, double opening_m) {
        return collision::jaw_region(*collision::shared_geometry(model), opening_m);
      },
      py::arg("robot"), py::arg("opening_m"), "The labeller's jaw region at an opening (JawRegion).");

  py::class_<GripperSolidsResult>(m, "GripperSolids",
                                  "The gripper's collision solids in the hand frame, as the checker holds them "
                                  "(collision::gripper_solids): the finger boxes at zero opening, each moving by "
                                  "travel * opening / 2, and the hand's solid hull.")
      .def_readonly("hand_link", &GripperSolidsResult::hand_link)
      .def_readonly("box_links", &GripperSolidsResult::box_links, "list of str [N]: each box's finger link")
      .def_readonly("box_poses", &GripperSolidsResult::box_poses, "[N, 4, 4]: box frame in the hand frame")
      .def_readonly("box_half_extents", &GripperSolidsResult::box_half_extents, "[N, 3] (m)")
      .def_readonly("box_travel", &GripperSolidsResult::box_travel, "[N, 3]: unit direction its finger moves in")
      .def_readonly("box_inside_hand", &GripperSolidsResult::box_inside_hand,
                    "bool [N]: inside the hand's hull at every opening (never decides a contact)")
      .def_readonly("hand_planes", &GripperSolidsResult::hand_planes, "[F, 4]: the hull as n.x <= d, unit n")
      .def_readonly("hand_vertices", &GripperSolidsResult::hand_vertices, "[V, 3]: the hull's vertices")
      .def_readonly("tcp_pose", &GripperSolidsResult::tcp_pose, "[4, 4]: the TCP in the hand frame");
  m.def(
      "gripper_solids",
      [](const std::shared_ptr<robot::RobotModel>& model) {
        const collision::GripperSolids g = collision::gripper_solids(*collision::shared_geometry(model));
        const py::ssize_t n = static_cast<py::ssize_t>(g.finger_boxes.size());
        GripperSolidsResult out;
        out.hand_link = g.hand_link;
        out.box_poses = py::array_t<double>({n, py::ssize_t{4}, py::ssize_t{4}});
        out.box_half_extents = py::array_t<double>({n, py::ssize_t{3}});
        out.box_travel = py::array_t<double>({n, py::ssize_t{3}});
        out.box_inside_hand = py::array_t<bool>(n);
        for (py::ssize_t i = 0; i < n; ++i) {
          const auto& box = g.finger_boxes[i];
          out.box_links.push_back(box.link);
          for (int r = 0; r < 4; ++r)
            for (int c = 0; c < 4; ++c) out.box_poses.mutable_at(i, r, c) = box.pose.matrix()(r, c);
          for (int c = 0; c < 3; ++c) {
            out.box_half_extents.mutable_at(i, c) = box.half_extents[c];
            out.box_travel.mutable_at(i, c) = box.travel[c];
          }
          out.box_inside_hand.mutable_at(i) = box.inside_hand;
        }
        out.hand_planes = py::array_t<double>({static_cast<py::ssize_t>(g.hand_planes.size()), py::ssize_t{4}});
        for (std::size_t f = 0; f < g.hand_planes.size(); ++f)
          for (int c = 0; c < 4; ++c) out.hand_planes.mutable_at(f, c) = g.hand_planes[f][c];
        out.hand_vertices = py::array_t<double>({static_cast<py::ssize_t>(g.hand_vertices.size()), py::ssize_t{3}});
        for (std::size_t v = 0; v < g.hand_vertices.size(); ++v)
          for (int c = 0; c < 3; ++c) out.hand_vertices.mutable_at(v, c) = g.hand_vertices[v][c];
        out.tcp_pose = py::array_t<double>({py::ssize_t{4}, py::ssize_t{4}});
        for (int r = 0; r < 4; ++r)
          for (int c = 0; c < 4; ++c) out.tcp_pose.mutable_at(r, c) = g.tcp_pose.matrix()(r, c);
        return out;
      },
      py::arg("robot"), "The gripper's collision solids in the hand frame (GripperSolids).");

  m.def(
      "jaw_region_contains",
      [](const std::shared_ptr<robot::RobotModel>& model, const py::handle& grasps_in, const py::handle& points_in) {
        const std::vector<labelling::Grasp> grasps = grasp_rows(grasps_in, "grasps");
        auto points = as_float64(points_in, "points", {-1, 3});
        const py::ssize_t g = static_cast<py::ssize_t>(grasps.size()), p = points.shape(0);
        py::array_t<bool> out({g, p});
        auto geometry = collision::shared_geometry(model);
        auto dst = out.mutable_unchecked<2>();
        auto pts = points.unchecked<2>();
        for (py::ssize_t i = 0; i < g; ++i) {
          const labelling::Grasp& grasp = grasps[i];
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

  py::class_<CheapChecksResult>(m, "CheapChecks",
                                "The non-learned baseline's checks of one scene's grasps (cheap_checks), bool [G] "
                                "each; the baseline predicts feasible where all four hold.")
      .def_readonly("valid", &CheapChecksResult::valid, "the grasp row is well formed")
      .def_readonly("ik", &CheapChecksResult::ik, "grasp IK from home succeeds (the labeller's first candidate)")
      .def_readonly("gripper_at_grasp", &CheapChecksResult::gripper_at_grasp,
                    "the gripper alone at the grasp is free under the settings' target exclusion")
      .def_readonly("gripper_at_pregrasp", &CheapChecksResult::gripper_at_pregrasp,
                    "the gripper alone at the pre-grasp is free")
      .def("__repr__",
           [](const CheapChecksResult& r) { return "CheapChecks(" + std::to_string(r.valid.size()) + " grasps)"; });

  m.def(
      "cheap_checks",
      [](const std::shared_ptr<robot::RobotModel>& model, const py::handle& cloud_points, const py::handle& object_ids,
         const py::handle& grasps, const py::handle& base_pose, const py::handle& table_plane, std::uint64_t seed,
         const std::string& shard_name, const std::string& scene_key, const LabelSettings& settings) {
        const labelling::SceneInput input =
            scene_input(cloud_points, object_ids, grasps, base_pose, table_plane, /*require_finite_points=*/true);
        const std::vector<std::uint64_t> seeds =
            labelling::scene_seeds(seed, shard_name, scene_key, input.grasps.size());
        std::vector<labelling::CheapChecks> checks;
        {
          py::gil_scoped_release release;
          checks = labelling::cheap_checks_scene(collision::shared_geometry(model), input, seeds, settings);
        }
        const py::ssize_t g = static_cast<py::ssize_t>(checks.size());
        CheapChecksResult out{py::array_t<bool>(g), py::array_t<bool>(g), py::array_t<bool>(g), py::array_t<bool>(g)};
        for (py::ssize_t i = 0; i < g; ++i) {
          out.valid.mutable_at(i) = checks[i].valid;
          out.ik.mutable_at(i) = checks[i].ik;
          out.gripper_at_grasp.mutable_at(i) = checks[i].gripper_at_grasp;
          out.gripper_at_pregrasp.mutable_at(i) = checks[i].gripper_at_pregrasp;
        }
        return out;
      },
      py::arg("robot"), py::arg("cloud_points"), py::arg("object_ids"), py::arg("grasps"), py::arg("base_pose"),
      py::arg("table_plane") = py::none(), py::arg("seed") = 0, py::arg("shard_name") = "", py::arg("scene_key") = "",
      py::arg_v("settings", LabelSettings{}, "LabelSettings()"),
      "The non-learned baseline's checks per grasp [G, 17] (table frame): grasp IK from home, and the gripper "
      "alone at the grasp and at the pre-grasp under the settings' target exclusion. No planning. Returns "
      "CheapChecks. The GIL is released.");

  // The grasp -> TCP -> pre-grasp rule (labelling::tcp_pose, its one home) for Python: mofeas.grasp calls these.
  m.attr("TCP_TO_PAD_END_M") = labelling::kTcpToPadEndM;
  m.def("grasp_to_tcp_rotation", &labelling::grasp_to_tcp_rotation,
        "R_gt: the TCP axes in the grasp frame (TCP x = -grasp z, TCP y = grasp y, TCP z = grasp x).");
  m.def(
      "grasp_tcp_poses",
      [](const py::handle& grasps_in, double standoff_m) {
        const std::vector<labelling::Grasp> grasps = grasp_rows(grasps_in, "grasps");
        const py::ssize_t g = static_cast<py::ssize_t>(grasps.size());
        py::array_t<double> out({g, py::ssize_t{4}, py::ssize_t{4}});
        auto dst = out.mutable_unchecked<3>();
        for (py::ssize_t i = 0; i < g; ++i) {
          const Eigen::Matrix4d m4 = labelling::pregrasp_tcp_pose(grasps[i], standoff_m).matrix();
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

  py::class_<SceneLabelsResult>(m, "SceneLabels",
                                "The labels of one scene's grasps (label): one row per grasp, in the input's order.")
      .def_readonly("feasible", &SceneLabelsResult::feasible, "bool [G]")
      .def_readonly("failure_stage", &SceneLabelsResult::failure_stage,
                    "uint8 [G], FailureStage codes (mofeas.io.FAILURE_STAGES)")
      .def_readonly("iterations", &SceneLabelsResult::iterations, "int32 [G], RRT-Connect iterations")
      .def_readonly("seed", &SceneLabelsResult::seed, "uint64 [G], the per-grasp seeds")
      .def_readonly("stage_seconds", &SceneLabelsResult::stage_seconds, "float64 [G, 4], time per timed stage")
      .def_readonly("trajectory_offsets", &SceneLabelsResult::trajectory_offsets,
                    "int64 [G + 1]: grasp i's joint path is trajectory[offsets[i]:offsets[i + 1]]")
      .def_readonly("trajectory", &SceneLabelsResult::trajectory,
                    "float64 [T, dof], home -> pre-grasp -> grasp (settings.keep_trajectory)")
      .def_readonly("messages", &SceneLabelsResult::messages, "list of str: why a grasp is invalid input, else ''")
      .def_readonly("cause_class", &SceneLabelsResult::cause_class, "uint8 [G], Cause codes")
      .def_readonly("cause_link", &SceneLabelsResult::cause_link, "int16 [G], index into robot.link_names, -1 none")
      .def_readonly("cause_object", &SceneLabelsResult::cause_object, "int32 [G], obstacle object id, -1 none")
      .def_readonly("cause_step", &SceneLabelsResult::cause_step, "int16 [G], approach step, -1 none")
      .def_readonly("cause_q", &SceneLabelsResult::cause_q, "float64 [G, dof], NaN rows where none")
      .def_readonly("capped", &SceneLabelsResult::capped,
                    "bool [G]: the grasp hit the per-grasp wall-clock cap (settings.planner.time_limit_s)")
      .def_readonly("trees", &SceneLabelsResult::trees,
                    "with settings.planner.keep_trees, per grasp (tcp [V, 3] base frame, parent [V], tag [V]); "
                    "else None")
      .def("__len__", [](const SceneLabelsResult& r) { return r.feasible.size(); })
      .def("__repr__",
           [](const SceneLabelsResult& r) { return "SceneLabels(" + std::to_string(r.feasible.size()) + " grasps)"; });

  m.def(
      "label",
      [](const std::shared_ptr<robot::RobotModel>& model, const py::handle& cloud_points, const py::handle& object_ids,
         const py::handle& grasps, const py::handle& base_pose, const py::handle& table_plane, std::uint64_t seed,
         const std::string& shard_name, const std::string& scene_key, const LabelSettings& settings, int threads) {
        const labelling::SceneInput input =
            scene_input(cloud_points, object_ids, grasps, base_pose, table_plane, /*require_finite_points=*/true);
        const std::vector<std::vector<std::uint64_t>> seeds{
            labelling::scene_seeds(seed, shard_name, scene_key, input.grasps.size())};
        std::vector<std::vector<labelling::GraspLabel>> labels;
        {
          py::gil_scoped_release release;
          labels = labelling::label_batch(collision::shared_geometry(model), {input}, seeds, settings, threads);
        }
        return to_python(labels[0], model->dof(), settings.planner.keep_trees);
      },
      py::arg("robot"), py::arg("cloud_points"), py::arg("object_ids"), py::arg("grasps"), py::arg("base_pose"),
      py::arg("table_plane") = py::none(), py::arg("seed") = 0, py::arg("shard_name") = "", py::arg("scene_key") = "",
      py::arg_v("settings", LabelSettings{}, "LabelSettings()"), py::arg("threads") = 1,
      "Labels grasps [G, 17] (table frame) in one scene. Returns SceneLabels. The GIL is released.");
}

}  // namespace mofeas::bindings
