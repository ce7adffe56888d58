// SPDX-License-Identifier: Apache-2.0
#include "numpy_convert.hpp"

#include <cmath>
#include <sstream>
#include <stdexcept>

#include "mofeas/common/error.hpp"

namespace mofeas::bindings {

std::string shape_string(const py::array& array) {
  std::ostringstream out;
  out << "(";
  for (py::ssize_t i = 0; i < array.ndim(); ++i) out << (i ? ", " : "") << array.shape(i);
  out << (array.ndim() == 1 ? ",)" : ")");
  return out.str();
}

std::string float_repr(double value) { return py::repr(py::float_(value)).cast<std::string>(); }

py::array_t<double, py::array::c_style> as_float64(const py::handle& object, const char* name,
                                                   const std::vector<py::ssize_t>& shape, bool require_finite) {
  py::array array = py::array::ensure(object);
  if (!array)
    throw mofeas::InvalidInput(std::string(name) + ": expected an array, got " +
                               std::string(py::str(py::type::of(object))));
  const char kind = array.dtype().kind();
  if (kind != 'f' && kind != 'i' && kind != 'u')
    throw mofeas::InvalidInput(std::string(name) + ": expected a real numeric array, got dtype " +
                               std::string(py::str(array.dtype())));
  bool shape_ok = array.ndim() == static_cast<py::ssize_t>(shape.size());
  for (size_t i = 0; shape_ok && i < shape.size(); ++i) shape_ok = shape[i] < 0 || array.shape(i) == shape[i];
  if (!shape_ok) {
    std::ostringstream expected;
    expected << "(";
    for (size_t i = 0; i < shape.size(); ++i)
      expected << (i ? ", " : "") << (shape[i] < 0 ? "N" : std::to_string(shape[i]));
    expected << (shape.size() == 1 ? ",)" : ")");
    throw mofeas::InvalidInput(std::string(name) + ": expected shape " + expected.str() + ", got " +
                               shape_string(array));
  }
  auto converted = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(array);
  if (require_finite) {
    const double* data = converted.data();
    for (py::ssize_t i = 0; i < converted.size(); ++i)
      if (!std::isfinite(data[i])) {
        std::ostringstream msg;
        msg << name << ": entry " << i << " (flat index) is " << data[i] << "; NaN and inf are not allowed";
        throw mofeas::InvalidInput(msg.str());
      }
  }
  return converted;
}

Eigen::VectorXd as_vector(const py::handle& object, const char* name, py::ssize_t size) {
  auto array = as_float64(object, name, {size});
  return Eigen::Map<const Eigen::VectorXd>(array.data(), array.size());
}

Eigen::Isometry3d as_pose(const py::handle& object, const char* name) {
  auto array = as_float64(object, name, {4, 4});
  Eigen::Matrix4d matrix = Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(array.data());
  if ((matrix.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).norm() > 1e-9)
    throw mofeas::InvalidInput(std::string(name) + ": last row of a 4x4 pose must be [0, 0, 0, 1]");
  Eigen::Isometry3d pose;
  pose.matrix() = matrix;
  return pose;
}

std::vector<Eigen::Isometry3d> as_poses(const py::handle& object, const char* name) {
  auto array = as_float64(object, name, {-1, 4, 4});
  std::vector<Eigen::Isometry3d> poses(static_cast<std::size_t>(array.shape(0)));
  for (py::ssize_t i = 0; i < array.shape(0); ++i) {
    const Eigen::Matrix4d matrix = Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(array.data(i, 0, 0));
    if ((matrix.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).norm() > 1e-9)
      throw mofeas::InvalidInput(std::string(name) + "[" + std::to_string(i) +
                                 "]: last row of a 4x4 pose must be [0, 0, 0, 1]");
    poses[static_cast<std::size_t>(i)].matrix() = matrix;
  }
  return poses;
}

py::array_t<double> pose_to_numpy(const Eigen::Isometry3d& pose) {
  py::array_t<double> out({4, 4});
  Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(out.mutable_data()) = pose.matrix();
  return out;
}

py::array_t<double> poses_to_numpy(const std::vector<Eigen::Isometry3d>& poses) {
  py::array_t<double> out({static_cast<py::ssize_t>(poses.size()), py::ssize_t{4}, py::ssize_t{4}});
  double* dst = out.mutable_data();
  for (std::size_t i = 0; i < poses.size(); ++i)
    Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(dst + 16 * i) = poses[i].matrix();
  return out;
}

py::array_t<double> rows_to_numpy(const std::vector<Eigen::VectorXd>& rows, py::ssize_t cols) {
  py::array_t<double> out({static_cast<py::ssize_t>(rows.size()), cols});
  for (std::size_t i = 0; i < rows.size(); ++i) {
    if (rows[i].size() != cols)
      throw std::logic_error("rows_to_numpy: row " + std::to_string(i) + " has " + std::to_string(rows[i].size()) +
                             " entries, expected " + std::to_string(cols));
    for (py::ssize_t j = 0; j < cols; ++j) out.mutable_at(static_cast<py::ssize_t>(i), j) = rows[i][j];
  }
  return out;
}

}  // namespace mofeas::bindings
