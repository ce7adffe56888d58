// SPDX-License-Identifier: Apache-2.0
// mofeas._core: the private extension module. Users import `mofeas`.
#include <pybind11/pybind11.h>

#include "mofeas/common/error.hpp"

namespace py = pybind11;

namespace mofeas::bindings {
void bind_robot(py::module_& m);
void bind_collision(py::module_& m);
void bind_planning(py::module_& m);
void bind_labelling(py::module_& m);
void bind_geometry(py::module_& m);
void bind_io(py::module_& m);
#ifdef MOFEAS_HAVE_TORCH
void bind_cascade(py::module_& m);
#endif
}  // namespace mofeas::bindings

PYBIND11_MODULE(_core, m) {
  m.doc() = "mofeas C++ core (private; import mofeas instead)";
  // The C++ exceptions become subclasses of mofeas.errors' classes (pure Python, their one home), so that
  // `except mofeas.FileFormatError` catches both halves. pybind11 tries the most recently registered
  // translator first: register the base class first.
  const py::module_ errors = py::module_::import("mofeas.errors");
  py::register_exception<mofeas::Error>(m, "MofeasError", errors.attr("CoreError"));
  py::register_exception<mofeas::FileError>(m, "FileFormatError", errors.attr("FileFormatError"));
  py::register_exception<mofeas::InvalidInput>(m, "InvalidInputError", errors.attr("InvalidInputError"));
  mofeas::bindings::bind_robot(m);
  mofeas::bindings::bind_collision(m);
  mofeas::bindings::bind_planning(m);
  mofeas::bindings::bind_labelling(m);
  mofeas::bindings::bind_geometry(m);
  mofeas::bindings::bind_io(m);
#ifdef MOFEAS_HAVE_TORCH
  mofeas::bindings::bind_cascade(m);
  m.attr("HAVE_CASCADE") = true;
#else
  m.attr("HAVE_CASCADE") = false;
#endif
}
