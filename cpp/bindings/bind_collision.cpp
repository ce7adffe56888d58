// SPDX-License-Identifier: Apache-2.0
// Bindings for mofeas::collision: conversion only. Batch checks release the GIL.
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <mutex>
#include <optional>

#include "mofeas/collision/checker.hpp"
#include "mofeas/collision/scene.hpp"
#include "mofeas/common/error.hpp"
#include "mofeas/robot/robot_model.hpp"
#include "numpy_convert.hpp"

namespace mofeas::bindings {

namespace {

using collision::CheckerSettings;
using collision::CollisionChecker;
using collision::Contact;
using collision::GeometrySettings;
using collision::PointMatrix;
using collision::RobotGeometry;
using collision::Scene;
using collision::SceneSettings;
using robot::RobotModel;

// Scenes and geometry are immutable in C++; pybind11 holds them through non-const shared_ptrs.
using ScenePtr = std::shared_ptr<Scene>;
using GeometryPtr = std::shared_ptr<RobotGeometry>;

ScenePtr to_python(std::shared_ptr<const Scene> scene) { return std::const_pointer_cast<Scene>(std::move(scene)); }
GeometryPtr to_python(std::shared_ptr<const RobotGeometry> geometry) {
  return std::const_pointer_cast<RobotGeometry>(std::move(geometry));
}

// The checker is not thread-safe; the mutex serialises Python threads sharing one object.
struct PyChecker {
  PyChecker(GeometryPtr geometry, ScenePtr scene, CheckerSettings settings)
      : checker(std::move(geometry), scene, settings), scene(scene) {}
  CollisionChecker checker;
  ScenePtr scene;  ///< Keeps the Python-visible scene object.
  std::mutex mutex;
};

py::list contact_list(const std::vector<Contact>& contacts) {
  py::list out;
  for (const auto& c : contacts) out.append(py::make_tuple(c.link, c.other));
  return out;
}

py::object table_plane_of(const SceneSettings& s) {
  if (!s.table_plane) return py::none();
  return py::cast(Eigen::Vector4d(*s.table_plane));
}

void set_table_plane(SceneSettings& s, const py::handle& plane, const char* name) {
  if (plane.is_none())
    s.table_plane.reset();
  else
    s.table_plane = as_vector(plane, name, 4);
}

}  // namespace

void bind_collision(py::module_& m) {
  py::class_<GeometrySettings>(m, "GeometrySettings", "How the robot's collision geometry is prepared.")
      .def(py::init([](int max_spheres_per_link, bool solid_links) {
             GeometrySettings s;
             s.max_spheres_per_link = max_spheres_per_link;
             s.solid_links = solid_links;
             return s;
           }),
           py::kw_only(), py::arg("max_spheres_per_link") = GeometrySettings{}.max_spheres_per_link,
           py::arg("solid_links") = GeometrySettings{}.solid_links)
      .def_readwrite("max_spheres_per_link", &GeometrySettings::max_spheres_per_link,
                     "Upper bound on the spheres of each link's conservative cover (the early-out only); >= 1.")
      .def_readwrite("solid_links", &GeometrySettings::solid_links,
                     "Link meshes as solid convex hulls (default); False: triangle surfaces, which miss obstacles "
                     "wholly inside a link (for comparison only).")
      .def("validate", &GeometrySettings::validate, py::arg("prefix") = "GeometrySettings.")
      .def(
          "__eq__", [](const GeometrySettings& a, const GeometrySettings& b) { return a == b; }, py::is_operator(),
          py::arg("other"))
      .def("__repr__", [](const GeometrySettings& s) {
        return "GeometrySettings(max_spheres_per_link=" + std::to_string(s.max_spheres_per_link) +
               ", solid_links=" + (s.solid_links ? "True" : "False") + ")";
      });

  py::class_<SceneSettings>(m, "SceneSettings", "How a point cloud becomes an obstacle scene.")
      .def(py::init([](double resolution_m, const py::object& table_plane, double distance_field_margin_m,
                       std::size_t distance_field_max_cells) {
             SceneSettings s;
             s.resolution_m = resolution_m;
             set_table_plane(s, table_plane, "table_plane");
             s.distance_field_margin_m = distance_field_margin_m;
             s.distance_field_max_cells = distance_field_max_cells;
             return s;
           }),
           py::kw_only(), py::arg("resolution_m") = SceneSettings{}.resolution_m, py::arg("table_plane") = py::none(),
           py::arg("distance_field_margin_m") = SceneSettings{}.distance_field_margin_m,
           py::arg("distance_field_max_cells") = SceneSettings{}.distance_field_max_cells)
      .def_readwrite("resolution_m", &SceneSettings::resolution_m, "OctoMap leaf size, [0.002, 0.1] m.")
      .def_property(
          "table_plane", &table_plane_of,
          [](SceneSettings& s, const py::object& plane) { set_table_plane(s, plane, "SceneSettings.table_plane"); },
          "(nx, ny, nz, d) in the robot base frame: solid where n.x + d <= 0; None: no table.")
      .def_readwrite("distance_field_margin_m", &SceneSettings::distance_field_margin_m,
                     "Padding of the checker's conservative distance field around the occupied leaves, [0, 1] m.")
      .def_readwrite("distance_field_max_cells", &SceneSettings::distance_field_max_cells,
                     "Cell budget of that field; beyond it the field coarsens (still conservative).")
      .def("validate", &SceneSettings::validate, py::arg("prefix") = "SceneSettings.")
      .def("__repr__", [](const SceneSettings& s) {
        return "SceneSettings(resolution_m=" + float_repr(s.resolution_m) +
               ", table_plane=" + py::repr(table_plane_of(s)).cast<std::string>() +
               ", distance_field_margin_m=" + float_repr(s.distance_field_margin_m) +
               ", distance_field_max_cells=" + std::to_string(s.distance_field_max_cells) + ")";
      });

  py::class_<CheckerSettings>(m, "CheckerSettings",
                              "The collision checker's levers: the early-out and the leaf test change speed, never "
                              "verdicts.")
      .def(py::init([](bool self_collision, bool early_out, double early_out_margin_m, bool leaf_test) {
             CheckerSettings s;
             s.self_collision = self_collision;
             s.early_out = early_out;
             s.early_out_margin_m = early_out_margin_m;
             s.leaf_test = leaf_test;
             return s;
           }),
           py::kw_only(), py::arg("self_collision") = CheckerSettings{}.self_collision,
           py::arg("early_out") = CheckerSettings{}.early_out,
           py::arg("early_out_margin_m") = CheckerSettings{}.early_out_margin_m,
           py::arg("leaf_test") = CheckerSettings{}.leaf_test)
      .def_readwrite("self_collision", &CheckerSettings::self_collision,
                     "Check link pairs except the model's allowed pairs.")
      .def_readwrite("early_out", &CheckerSettings::early_out,
                     "Certify 'free' early with conservative sphere covers; False: every exact test (the reference).")
      .def_readwrite("early_out_margin_m", &CheckerSettings::early_out_margin_m,
                     "Clearance a cover must keep to skip the exact test, [0, 0.01] m.")
      .def_readwrite("leaf_test", &CheckerSettings::leaf_test,
                     "With the early-out: FCL's leaf test on the occupied leaves near a link instead of FCL's "
                     "traversal from the octree's root.")
      .def("validate", &CheckerSettings::validate, py::arg("prefix") = "CheckerSettings.")
      .def("__repr__", [](const CheckerSettings& s) {
        auto b = [](bool v) { return std::string(v ? "True" : "False"); };
        return "CheckerSettings(self_collision=" + b(s.self_collision) + ", early_out=" + b(s.early_out) +
               ", early_out_margin_m=" + float_repr(s.early_out_margin_m) + ", leaf_test=" + b(s.leaf_test) + ")";
      });

  py::class_<Scene, ScenePtr>(m, "Scene",
                              "An obstacle scene: OctoMap octree of a point cloud (robot base frame), wrapped for "
                              "FCL, plus an optional table half-space. Immutable.")
      .def_static(
          "from_points",
          [](const py::handle& points_in, SceneSettings settings, const std::optional<double>& resolution_m,
             const py::object& table_plane) {
            auto points = as_float64(points_in, "points", {-1, 3});
            if (resolution_m) settings.resolution_m = *resolution_m;
            if (!table_plane.is_none()) settings.table_plane = as_vector(table_plane, "table_plane", 4);
            PointMatrix matrix = Eigen::Map<const PointMatrix>(points.data(), points.shape(0), 3);
            py::gil_scoped_release release;
            return to_python(Scene::from_points(matrix, settings));
          },
          py::arg("points"), py::arg_v("settings", SceneSettings{}, "SceneSettings()"), py::kw_only(),
          py::arg("resolution_m") = py::none(), py::arg("table_plane") = py::none(),
          "Builds the scene from points (N, 3) under `settings`; `resolution_m` and `table_plane` (nx, ny, nz, d: "
          "solid where n.x + d <= 0), when given, replace those fields. An empty cloud needs a table plane.")
      .def(
          "without_ball",
          [](const Scene& scene, const py::handle& center, double radius_m) {
            const Eigen::Vector3d c = as_vector(center, "center", 3);
            py::gil_scoped_release release;
            return to_python(scene.without_ball(c, radius_m));
          },
          py::arg("center"), py::arg("radius_m"),
          "The same scene with every point within radius_m of center removed (a new Scene).")
      .def_property_readonly(
          "points", [](const Scene& s) { return Eigen::MatrixXd(s.points()); }, "(N, 3) float64, the cloud.")
      .def_property_readonly(
          "settings", [](const Scene& s) { return s.settings(); }, "The SceneSettings it was built with (a copy).")
      .def_property_readonly("occupied_leaf_count", &Scene::occupied_leaf_count, "Number of occupied octree voxels.")
      .def("__repr__", [](const Scene& s) {
        return "Scene(points=" + std::to_string(s.points().rows()) +
               ", voxels=" + std::to_string(s.occupied_leaf_count()) +
               ", resolution_m=" + std::to_string(s.settings().resolution_m) +
               (s.settings().table_plane ? ", table)" : ")");
      });

  py::class_<RobotGeometry, GeometryPtr>(m, "RobotGeometry", "FCL geometry of a robot's links; immutable, shared.")
      .def(py::init([](const std::shared_ptr<RobotModel>& model, GeometrySettings settings,
                       const std::optional<bool>& solid_links) {
             if (solid_links) settings.solid_links = *solid_links;
             return to_python(collision::shared_geometry(model, settings));
           }),
           py::arg("model"), py::arg_v("settings", GeometrySettings{}, "GeometrySettings()"), py::kw_only(),
           py::arg("solid_links") = py::none(),
           "The one geometry of (model, settings) in this process (built on first use, then shared). "
           "`solid_links`, when given, replaces that field.")
      .def_property_readonly(
          "settings", [](const RobotGeometry& g) { return g.settings(); }, "Its GeometrySettings (a copy).");

  py::class_<PyChecker>(m, "CollisionChecker",
                        "Collision queries of a robot against a Scene (FCL exact verdicts; the early-out only "
                        "skips FCL tests that conservative bounds prove free). One per thread is fastest.")
      .def(py::init([](const py::object& robot, const ScenePtr& scene, CheckerSettings settings,
                       const std::optional<bool>& early_out, const std::optional<bool>& leaf_test) {
             GeometryPtr geometry;
             if (py::isinstance<RobotGeometry>(robot))
               geometry = robot.cast<GeometryPtr>();
             else if (py::isinstance<RobotModel>(robot))
               geometry = to_python(collision::shared_geometry(robot.cast<std::shared_ptr<RobotModel>>()));
             else
               throw InvalidInput("robot_model: expected a RobotModel or a RobotGeometry, got " +
                                  std::string(py::str(py::type::of(robot))));
             if (early_out) settings.early_out = *early_out;
             if (leaf_test) settings.leaf_test = *leaf_test;
             return std::make_unique<PyChecker>(geometry, scene, settings);
           }),
           py::arg("robot_model"), py::arg("scene"), py::arg_v("settings", CheckerSettings{}, "CheckerSettings()"),
           py::kw_only(), py::arg("early_out") = py::none(), py::arg("leaf_test") = py::none(),
           "robot_model: a RobotModel (its shared geometry, default settings) or a RobotGeometry. `early_out` "
           "and `leaf_test`, when given, replace those fields of `settings`.")
      .def(
          "is_valid",
          [](PyChecker& c, const py::handle& q_in, double opening_m) {
            const Eigen::VectorXd q = as_vector(q_in, "q", c.checker.model().dof());
            std::lock_guard<std::mutex> lock(c.mutex);
            return c.checker.is_valid(q, opening_m);
          },
          py::arg("q"), py::arg("opening_m") = 0.0, "True if q is free of scene, table and self contact.")
      .def(
          "free_extent",
          [](PyChecker& c, const py::handle& q_in, const py::handle& direction_in, double opening_m) {
            const int dof = c.checker.model().dof();
            const Eigen::VectorXd q = as_vector(q_in, "q", dof);
            const Eigen::VectorXd direction = as_vector(direction_in, "direction", dof);
            if (!direction.allFinite()) throw mofeas::InvalidInput("direction: must be finite");
            std::lock_guard<std::mutex> lock(c.mutex);
            c.checker.validate(q, opening_m);
            return c.checker.free_extent_unchecked(q.data(), direction.data(), opening_m);
          },
          py::arg("q"), py::arg("direction"), py::arg("opening_m") = 0.0,
          "-1 if q is in contact; otherwise tau >= 0 such that q + t * direction is free for every |t| <= tau "
          "(the certificate the planner uses to skip edge states; docs/labeller.md).")
      .def_property_readonly(
          "joint_reach", [](PyChecker& c) { return c.checker.joint_reach(); },
          "Per checked link and joint: the bound on the distance of the link's cover from the joint's axis.")
      .def(
          "is_valid_batch",
          [](PyChecker& c, const py::handle& q_in, double opening_m) {
            auto q = as_float64(q_in, "q", {-1, c.checker.model().dof()});
            const Eigen::Map<const robot::ConfigurationMatrix> rows(q.data(), q.shape(0), q.shape(1));
            py::gil_scoped_release release;
            std::lock_guard<std::mutex> lock(c.mutex);
            return c.checker.is_valid_batch(rows, opening_m);
          },
          py::arg("q"), py::arg("opening_m") = 0.0, "Batch is_valid over q (N, dof) -> bool (N,). Releases the GIL.")
      .def(
          "contacts",
          [](PyChecker& c, const py::handle& q_in, double opening_m) {
            const Eigen::VectorXd q = as_vector(q_in, "q", c.checker.model().dof());
            std::lock_guard<std::mutex> lock(c.mutex);
            return contact_list(c.checker.contacts(q, opening_m));
          },
          py::arg("q"), py::arg("opening_m") = 0.0,
          "Every contact at q as (link, other); other is a link name, 'scene', 'table' or 'points'.")
      .def(
          "gripper_in_collision",
          [](PyChecker& c, const py::handle& pose_in, double opening_m) {
            const Eigen::Isometry3d pose = as_pose(pose_in, "tcp_pose");
            std::lock_guard<std::mutex> lock(c.mutex);
            return c.checker.gripper_in_collision(pose, opening_m);
          },
          py::arg("tcp_pose"), py::arg("opening_m") = 0.0,
          "The hand and fingers alone with the TCP at tcp_pose (4, 4): True if they touch scene or table.")
      .def(
          "gripper_in_collision_batch",
          [](PyChecker& c, const py::handle& poses_in, double opening_m) {
            const std::vector<Eigen::Isometry3d> poses = as_poses(poses_in, "tcp_poses");
            py::gil_scoped_release release;
            std::lock_guard<std::mutex> lock(c.mutex);
            return c.checker.gripper_in_collision_batch(poses, opening_m);
          },
          py::arg("tcp_poses"), py::arg("opening_m") = 0.0,
          "Batch gripper_in_collision over tcp_poses (N, 4, 4) -> bool (N,). Releases the GIL.")
      .def(
          "gripper_contacts",
          [](PyChecker& c, const py::handle& pose_in, double opening_m) {
            const Eigen::Isometry3d pose = as_pose(pose_in, "tcp_pose");
            std::lock_guard<std::mutex> lock(c.mutex);
            return contact_list(c.checker.gripper_contacts(pose, opening_m));
          },
          py::arg("tcp_pose"), py::arg("opening_m") = 0.0,
          "The contacts of the gripper alone at tcp_pose (4, 4), as (link, other).")
      .def(
          "set_scene",
          [](PyChecker& c, const ScenePtr& scene) {
            std::lock_guard<std::mutex> lock(c.mutex);
            c.checker.set_scene(scene);
            c.scene = scene;
          },
          py::arg("scene"))
      .def(
          "set_point_obstacles",
          [](PyChecker& c, const py::handle& points_in, double clearance_m) {
            auto points = as_float64(points_in, "points", {-1, 3});
            PointMatrix matrix = Eigen::Map<const PointMatrix>(points.data(), points.shape(0), 3);
            auto obstacles = collision::PointObstacles::make(std::move(matrix), clearance_m);
            std::lock_guard<std::mutex> lock(c.mutex);
            c.checker.set_point_obstacles(points.shape(0) > 0 ? obstacles : nullptr);
          },
          py::arg("points"), py::arg("clearance_m"),
          "Obstacles judged as points (scene frame) with a clearance, beside the scene's voxels: a link within "
          "clearance_m of a point touches it (the jaw rule's target points; docs/labeller.md). An empty array "
          "removes them.")
      .def_property_readonly(
          "scene", [](PyChecker& c) { return c.scene; }, "The Scene it checks against.")
      .def_property_readonly(
          "settings", [](PyChecker& c) { return c.checker.settings(); }, "Its CheckerSettings (a copy).")
      .def_property_readonly(
          "exact_tests", [](PyChecker& c) { return c.checker.exact_tests(); }, "FCL narrow-phase tests run so far.");
}

}  // namespace mofeas::bindings
