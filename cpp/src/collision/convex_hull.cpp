// SPDX-License-Identifier: Apache-2.0
// Convex hulls of link meshes with Qhull (reentrant C API), for FCL's solid fcl::Convex links.
extern "C" {
#include <libqhull_r/qhull_ra.h>
}

#include <cstdio>
#include <vector>

#include "internal.hpp"
#include "mofeas/common/error.hpp"

namespace mofeas::collision {

ConvexHull convex_hull(const std::vector<Eigen::Vector3d>& points, const std::string& what) {
  if (points.size() < 4) throw FileError(what + ": cannot build a solid convex hull: fewer than 4 vertices");
  std::vector<coordT> coordinates;
  coordinates.reserve(points.size() * 3);
  for (const auto& p : points) coordinates.insert(coordinates.end(), {p.x(), p.y(), p.z()});

  qhT qh_storage;
  qhT* qh = &qh_storage;
  // Qhull reports problems on `errfile`; keep them for the exception instead of printing.
  char* error_text = nullptr;
  size_t error_size = 0;
  FILE* errors = open_memstream(&error_text, &error_size);
  qh_zero(qh, errors);
  char options[] = "qhull Qt";  // triangulated output
  const int status =
      qh_new_qhull(qh, 3, static_cast<int>(points.size()), coordinates.data(), False, options, nullptr, errors);
  ConvexHull hull;
  if (status == 0) {
    std::vector<int> index(points.size(), -1);
    auto vertex_index = [&](vertexT* vertex) {
      const int id = qh_pointid(qh, vertex->point);
      if (index[id] < 0) {
        index[id] = static_cast<int>(hull.vertices.size());
        hull.vertices.push_back(points[id]);
      }
      return index[id];
    };
    facetT* facet;
    FORALLfacets {
      std::array<int, 3> face{};
      int corner = 0;
      vertexT* vertex;
      vertexT** vertexp;
      FOREACHvertex_(facet->vertices) {
        if (corner < 3) face[corner] = vertex_index(vertex);
        ++corner;
      }
      if (corner != 3) continue;  // "Qt" triangulates every facet; skip anything else defensively.
      const Eigen::Vector3d outward(facet->normal[0], facet->normal[1], facet->normal[2]);
      const Eigen::Vector3d& a = hull.vertices[face[0]];
      const Eigen::Vector3d& b = hull.vertices[face[1]];
      const Eigen::Vector3d& c = hull.vertices[face[2]];
      if ((b - a).cross(c - a).dot(outward) < 0) std::swap(face[1], face[2]);
      hull.faces.push_back(face);
    }
  }
  int long_bytes = 0, total_bytes = 0;
  qh_freeqhull(qh, !qh_ALL);
  qh_memfreeshort(qh, &long_bytes, &total_bytes);
  std::fclose(errors);
  std::string message(error_text ? error_text : "");
  std::free(error_text);
  if (status != 0 || hull.faces.size() < 4) {
    const auto end = message.find('\n');
    throw FileError(what + ": cannot build a solid convex hull (Qhull: " +
                    (message.empty() ? std::string("degenerate input") : message.substr(0, end)) + ")");
  }
  return hull;
}

}  // namespace mofeas::collision
