// SPDX-License-Identifier: Apache-2.0
// numpy -> labelling::SceneInput, shared by the labelling and cascade bindings.
#pragma once

#include <pybind11/pybind11.h>

#include <vector>

#include "mofeas/labelling/labeller.hpp"

namespace mofeas::bindings {

namespace py = pybind11;

/// Grasp rows [G, 17] (the GraspNet layout) as the labeller reads them from a shard: through float32.
/// `name` names the argument in errors. With `require_finite` false rows may hold NaN (the labeller then reports
/// them as invalid input, Grasp::validation_error).
std::vector<labelling::Grasp> grasp_rows(const py::handle& grasps, const char* name, bool require_finite = true);

/// A scene from numpy: cloud_points [P, 3], object_ids [P], grasps [G, 17] (rows may hold NaN: the labeller
/// reports them as invalid input), base_pose 4x4, table_plane (4,) or None. `require_finite_points` rejects
/// NaN/inf points here with a named ValueError; otherwise the consumer reports them.
labelling::SceneInput scene_input(const py::handle& cloud_points, const py::handle& object_ids,
                                  const py::handle& grasps, const py::handle& base_pose, const py::handle& table_plane,
                                  bool require_finite_points);

}  // namespace mofeas::bindings
