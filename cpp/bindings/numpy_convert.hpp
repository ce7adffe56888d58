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
/// Python's repr of a float (the shortest string that reads back exactly), for __repr__s.
std::string float_repr(double value);

/// Converts a real-valued array to float64, checking its shape. `shape` entries of -1 match any size.
/// Raises ValueError naming `name` on a wrong dtype, shape, or (if `require_finite`) a NaN/inf entry.
py::array_t<double, py::array::c_style> as_float64(const py::handle& object, const char* name,
                                                   const std::vector<py::ssize_t>& shape, bool require_finite = true);

Eigen::VectorXd as_vector(const py::handle& object, const char* name, py::ssize_t size);
Eigen::Isometry3d as_pose(const py::handle& object, const char* name);
/// Poses (N, 4, 4), each with the last row [0, 0, 0, 1] (ValueError naming `name[i]` otherwise).
std::vector<Eigen::Isometry3d> as_poses(const py::handle& object, const char* name);
py::array_t<double> pose_to_numpy(const Eigen::Isometry3d& pose);
/// (N, 4, 4) float64.
py::array_t<double> poses_to_numpy(const std::vector<Eigen::Isometry3d>& poses);
/// Vectors of `cols` entries each as rows of an (N, cols) float64 array (cols keeps an empty result's shape).
py::array_t<double> rows_to_numpy(const std::vector<Eigen::VectorXd>& rows, py::ssize_t cols);

}  // namespace mofeas::bindings
