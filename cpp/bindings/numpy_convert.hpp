// SPDX-License-Identifier: Apache-2.0
// numpy <-> Eigen conversion with named, explicit errors (shape, dtype, non-finite values).
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <string>
#include <vector>

namespace mofeas::bindings {

namespace py = pybind11;
using RowMatrixXd = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

std::string shape_string(const py::array& array);

/// Converts a real-valued array to float64, checking its shape. `shape` entries of -1 match any size.
/// Raises ValueError naming `name` on a wrong dtype, shape, or (if `require_finite`) a NaN/inf entry.
py::array_t<double, py::array::c_style> as_float64(const py::handle& object, const char* name,
                                                   const std::vector<py::ssize_t>& shape, bool require_finite = true);

Eigen::VectorXd as_vector(const py::handle& object, const char* name, py::ssize_t size);
Eigen::Isometry3d as_pose(const py::handle& object, const char* name);
py::array_t<double> pose_to_numpy(const Eigen::Isometry3d& pose);

}  // namespace mofeas::bindings
