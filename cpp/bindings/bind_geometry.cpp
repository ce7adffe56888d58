// SPDX-License-Identifier: Apache-2.0
// Bindings for mofeas::geometry.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <cstdint>
#include <string>
#include <vector>

#include "mofeas/common/error.hpp"
#include "mofeas/geometry/farthest_point_sampling.hpp"
#include "numpy_convert.hpp"

namespace mofeas::bindings {

void bind_geometry(py::module_& m) {
  m.def(
      "farthest_point_sample",
      [](const py::handle& points, std::int64_t k) {
        py::array arr = py::array::ensure(points);
        if (!arr || arr.ndim() != 2 || arr.shape(1) != 3)
          throw InvalidInput("farthest_point_sample: points must have shape [N, 3], got " +
                             (arr ? shape_string(arr) : std::string("a non-array")));
        // float32 exactly (the sampling's distances are float32 ones); no silent float64 -> float32 surprise
        // for a caller who passes float64: it is converted the way torch's .float() would.
        auto xyz = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(arr);
        if (!xyz) {
          PyErr_Clear();  // ensure() leaves the failed conversion's error set
          throw InvalidInput("farthest_point_sample: points of dtype " + py::str(arr.dtype()).cast<std::string>() +
                             " do not convert to float32");
        }
        std::vector<std::int64_t> idx;
        {
          py::gil_scoped_release release;
          idx = geometry::farthest_point_sample(xyz.data(), xyz.shape(0), k);
        }
        py::array_t<std::int64_t> out(static_cast<py::ssize_t>(idx.size()));
        std::copy(idx.begin(), idx.end(), out.mutable_data());
        return out;
      },
      py::arg("points"), py::arg("k"),
      R"doc(Farthest-point sampling: `k` int64 indices into `points` (N, 3), the exported models' own sampling.

The points are converted to float32 as torch's .float() does; the indices are, index for index, those of
mofeas.models.preprocess.descriptors.farthest_point_sample on that float32 cloud (start at index 0, then always the
point farthest from the chosen ones, lowest index on ties; with N < k the N indices repeat cyclically), in a
fraction of its time. Raises InvalidInputError for a wrong shape, a dtype that does not convert, no points,
k < 0 or a non-finite coordinate. Releases the GIL.)doc");
}

}  // namespace mofeas::bindings
