// SPDX-License-Identifier: Apache-2.0
#include "scene_convert.hpp"

#include <cmath>

#include "mofeas/common/error.hpp"
#include "numpy_convert.hpp"

namespace mofeas::bindings {

std::vector<labelling::Grasp> grasp_rows(const py::handle& grasps, const char* name, bool require_finite) {
  auto rows = as_float64(grasps, name, {-1, 17}, require_finite);
  std::vector<labelling::Grasp> out;
  out.reserve(static_cast<std::size_t>(rows.shape(0)));
  for (py::ssize_t i = 0; i < rows.shape(0); ++i) {
    float row[17];
    for (int c = 0; c < 17; ++c) row[c] = static_cast<float>(rows.at(i, c));
    out.push_back(labelling::Grasp::from_row(row));
  }
  return out;
}

labelling::SceneInput scene_input(const py::handle& cloud_points, const py::handle& object_ids,
                                  const py::handle& grasps, const py::handle& base_pose, const py::handle& table_plane,
                                  bool require_finite_points) {
  auto points = as_float64(cloud_points, "cloud_points", {-1, 3}, require_finite_points);
  const py::ssize_t p = points.shape(0);
  auto ids = as_float64(object_ids, "object_ids", {p});
  labelling::SceneInput input;
  input.points = Eigen::Map<const collision::PointMatrix>(points.data(), p, 3);
  input.base_pose = as_pose(base_pose, "base_pose");
  const Eigen::Matrix3d rotation = input.base_pose.linear();
  const double orthogonality = (rotation.transpose() * rotation - Eigen::Matrix3d::Identity()).norm();
  if (!(orthogonality <= 1e-4) || rotation.determinant() < 0)
    throw mofeas::InvalidInput(
        "base_pose: the rotation is not orthonormal and right-handed (|R^T R - I| = " + std::to_string(orthogonality) +
        ", det = " + std::to_string(rotation.determinant()) + ")");
  if (!table_plane.is_none()) input.table_plane = as_vector(table_plane, "table_plane", 4);
  input.object_ids.resize(p);
  for (py::ssize_t i = 0; i < p; ++i) {
    const double id = ids.at(i);
    if (id != std::floor(id) || id < -1.0 || id > 2147483647.0)
      throw mofeas::InvalidInput("object_ids[" + std::to_string(i) + "] = " + std::to_string(id) +
                                 ": object ids must be integers >= -1 (-1: table) within int32");
    input.object_ids[i] = static_cast<int>(id);
  }
  input.grasps = grasp_rows(grasps, "grasps", /*require_finite=*/false);
  return input;
}

}  // namespace mofeas::bindings
