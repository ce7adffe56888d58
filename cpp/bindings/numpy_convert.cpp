// SPDX-License-Identifier: Apache-2.0
#include "numpy_convert.hpp"

#include <cmath>
#include <sstream>

#include "mofeas/common/error.hpp"

namespace mofeas::bindings {

std::string shape_string(const py::array& array) {
  std::ostringstream out;
  out << "(";
  for (py::ssize_t i = 0; i < array.ndim(); ++i) out << (i ? ", " : "") << array.shape(i);
  out << (array.ndim() == 1 ? ",)" : ")");
  return out.str();
}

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

py::array_t<double> pose_to_numpy(const Eigen::Isometry3d& pose) {
  py::array_t<double> out({4, 4});
  Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(out.mutable_data()) = pose.matrix();
  return out;
}

}  // namespace mofeas::bindings
