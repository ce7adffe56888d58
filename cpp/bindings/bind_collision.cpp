// SPDX-License-Identifier: Apache-2.0
// Bindings for mofeas::collision: conversion only. Batch checks release the GIL.
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <map>
#include <mutex>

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
using collision::PointMatrix;
using collision::RobotGeometry;
using collision::Scene;
using collision::SceneSettings;
using robot::RobotModel;

// Scenes and geometry are immutable in C++; pybind11 holds them through non-const shared_ptrs.
using ScenePtr = std::shared_ptr<Scene>;
using GeometryPtr = std::shared_ptr<RobotGeometry>;

ScenePtr to_python(std::shared_ptr<const Scene> scene) { return std::const_pointer_cast<Scene>(std::move(scene)); }

// One RobotGeometry per live RobotModel (and solid_links setting), so checkers built from the same
// model share the meshes.
GeometryPtr geometry_for(const std::shared_ptr<RobotModel>& model, bool solid_links = true) {
  static std::mutex mutex;
  static std::map<std::pair<const RobotModel*, bool>, std::weak_ptr<const RobotGeometry>> cache;
  std::lock_guard<std::mutex> lock(mutex);
  auto& slot = cache[{model.get(), solid_links}];
  std::shared_ptr<const RobotGeometry> geometry = slot.lock();
  if (!geometry) {
    collision::GeometrySettings settings;
    settings.solid_links = solid_links;
    geometry = RobotGeometry::build(model, settings);
    slot = geometry;
  }
  return std::const_pointer_cast<RobotGeometry>(geometry);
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

}  // namespace

void bind_collision(py::module_& m) {
  py::class_<Scene, ScenePtr>(m, "Scene",
                              "An obstacle scene: OctoMap octree of a point cloud (robot base frame), wrapped for "
                              "FCL, plus an optional table half-space. Immutable.")
      .def_static(
          "from_points",
          [](const py::handle& points_in, double resolution_m, const py::object& table_plane) {
            auto points = as_float64(points_in, "points", {-1, 3});
            SceneSettings settings;
            settings.resolution_m = resolution_m;
            if (!table_plane.is_none()) settings.table_plane = as_vector(table_plane, "table_plane", 4);
            PointMatrix matrix = Eigen::Map<const PointMatrix>(points.data(), points.shape(0), 3);
            py::gil_scoped_release release;
            return to_python(Scene::from_points(matrix, settings));
          },
          py::arg("points"), py::arg("resolution_m") = 0.01, py::arg("table_plane") = py::none(),
          "Builds the scene from points (N, 3). `table_plane` = (nx, ny, nz, d): solid where n.x + d <= 0. "
          "An empty cloud needs a table plane.")
      .def(
          "without_ball",
          [](const Scene& scene, const py::handle& center, double radius_m) {
            const Eigen::Vector3d c = as_vector(center, "center", 3);
            py::gil_scoped_release release;
            return to_python(scene.without_ball(c, radius_m));
          },
          py::arg("center"), py::arg("radius_m"),
          "The same scene with every point within radius_m of center removed (a new Scene).")
      .def_property_readonly("points", [](const Scene& s) { return Eigen::MatrixXd(s.points()); })
      .def_property_readonly("resolution_m", [](const Scene& s) { return s.settings().resolution_m; })
      .def_property_readonly("table_plane",
                             [](const Scene& s) -> py::object {
                               if (!s.settings().table_plane) return py::none();
                               return py::cast(Eigen::Vector4d(*s.settings().table_plane));
                             })
      .def_property_readonly("occupied_leaf_count", &Scene::occupied_leaf_count, "Number of occupied octree voxels.")
      .def("__repr__", [](const Scene& s) {
        return "Scene(points=" + std::to_string(s.points().rows()) +
               ", voxels=" + std::to_string(s.occupied_leaf_count()) +
               ", resolution_m=" + std::to_string(s.settings().resolution_m) +
               (s.settings().table_plane ? ", table)" : ")");
      });

  py::class_<RobotGeometry, GeometryPtr>(m, "RobotGeometry", "FCL geometry of a robot's links; immutable, shared.")
      .def(py::init([](const std::shared_ptr<RobotModel>& model, bool solid_links) {
             return geometry_for(model, solid_links);
           }),
           py::arg("model"), py::arg("solid_links") = true,
           "solid_links: link meshes as solid convex hulls (default); False: triangle surfaces, which miss "
           "obstacles wholly inside a link (for comparison only).")
      .def_property_readonly("solid_links", [](const RobotGeometry& g) { return g.settings().solid_links; });

  py::class_<PyChecker>(m, "CollisionChecker",
                        "Collision queries of a robot against a Scene (FCL exact verdicts; the early-out only "
                        "skips FCL tests that conservative bounds prove free). One per thread is fastest.")
      .def(py::init(
               [](const py::object& robot, const ScenePtr& scene, bool self_collision, bool early_out, bool leaf_test) {
                 GeometryPtr geometry;
                 if (py::isinstance<RobotGeometry>(robot))
                   geometry = robot.cast<GeometryPtr>();
                 else
                   geometry = geometry_for(robot.cast<std::shared_ptr<RobotModel>>());
                 CheckerSettings settings;
                 settings.self_collision = self_collision;
                 settings.early_out = early_out;
                 settings.leaf_test = leaf_test;
                 return std::make_unique<PyChecker>(geometry, scene, settings);
               }),
           py::arg("robot_model"), py::arg("scene"), py::arg("self_collision") = true, py::arg("early_out") = true,
           py::arg("leaf_test") = true)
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
            const int dof = c.checker.model().dof();
            auto q = as_float64(q_in, "q", {-1, dof});
            const py::ssize_t n = q.shape(0);
            c.checker.validate_opening(opening_m);
            for (py::ssize_t i = 0; i < n; ++i) {
              try {
                c.checker.validate(Eigen::Map<const Eigen::VectorXd>(q.data(i, 0), dof), opening_m);
              } catch (const InvalidInput& error) {
                throw InvalidInput("q[" + std::to_string(i) + "]: " + error.what());
              }
            }
            py::array_t<bool> out(n);
            bool* dst = out.mutable_data();
            const double* src = q.data();
            {
              py::gil_scoped_release release;
              std::lock_guard<std::mutex> lock(c.mutex);
              for (py::ssize_t i = 0; i < n; ++i) dst[i] = c.checker.is_valid_unchecked(src + i * dof, opening_m);
            }
            return out;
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
          "Every contact at q as (link, other); other is a link name, 'scene' or 'table'.")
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
            auto poses = as_float64(poses_in, "tcp_poses", {-1, 4, 4});
            const py::ssize_t n = poses.shape(0);
            std::vector<Eigen::Isometry3d> tcp(n);
            for (py::ssize_t i = 0; i < n; ++i) {
              const Eigen::Matrix4d m =
                  Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(poses.data(i, 0, 0));
              if ((m.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).norm() > 1e-9)
                throw InvalidInput("tcp_poses[" + std::to_string(i) + "]: last row of a 4x4 pose must be [0, 0, 0, 1]");
              tcp[i].matrix() = m;
            }
            py::array_t<bool> out(n);
            bool* dst = out.mutable_data();
            {
              py::gil_scoped_release release;
              std::lock_guard<std::mutex> lock(c.mutex);
              for (py::ssize_t i = 0; i < n; ++i) {
                try {
                  dst[i] = c.checker.gripper_in_collision(tcp[i], opening_m);
                } catch (const InvalidInput& error) {
                  throw InvalidInput("tcp_poses[" + std::to_string(i) + "]: " + error.what());
                }
              }
            }
            return out;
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
          py::arg("tcp_pose"), py::arg("opening_m") = 0.0)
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
            PointMatrix matrix(points.shape(0), 3);
            auto view = points.unchecked<2>();
            for (py::ssize_t i = 0; i < points.shape(0); ++i)
              for (int k = 0; k < 3; ++k) matrix(i, k) = view(i, k);
            auto obstacles = collision::PointObstacles::make(std::move(matrix), clearance_m);
            std::lock_guard<std::mutex> lock(c.mutex);
            c.checker.set_point_obstacles(points.shape(0) > 0 ? obstacles : nullptr);
          },
          py::arg("points"), py::arg("clearance_m"),
          "Obstacles judged as points (scene frame) with a clearance, beside the scene's voxels: a link within "
          "clearance_m of a point touches it (the jaw rule's target points; docs/labeller.md). An empty array "
          "removes them.")
      .def_property_readonly("scene", [](PyChecker& c) { return c.scene; })
      .def_property_readonly("self_collision", [](PyChecker& c) { return c.checker.settings().self_collision; })
      .def_property_readonly("early_out", [](PyChecker& c) { return c.checker.settings().early_out; })
      .def_property_readonly(
          "exact_tests", [](PyChecker& c) { return c.checker.exact_tests(); }, "FCL narrow-phase tests run so far.");
}

}  // namespace mofeas::bindings
