// SPDX-License-Identifier: Apache-2.0
// Collision queries. Every verdict comes from FCL (mesh/primitive vs octree, half-space, other links);
// the optional early-out only skips FCL tests that conservative sphere covers prove cannot touch.
#include "mofeas/collision/checker.hpp"

#include <fcl/geometry/shape/utility.h>
#include <fcl/math/bv/utility.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>

#include "internal.hpp"
#include "mofeas/common/error.hpp"
#include "mofeas/common/validate.hpp"
#include "mofeas/robot/kinematics.hpp"

namespace mofeas::collision {

struct CollisionChecker::Impl {
  Impl(std::shared_ptr<const RobotGeometry> geometry_in, CheckerSettings settings_in)
      : geometry(std::move(geometry_in)),
        robot(&geometry->impl()),
        settings(settings_in),
        kinematics(geometry->model()) {
    request.num_max_contacts = 1;
    request.enable_contact = false;
    sphere_begin.push_back(0);
    for (const auto& link : robot->links)
      sphere_begin.push_back(sphere_begin.back() + static_cast<int>(link.spheres.size()));
    centres.resize(sphere_begin.back());
    link_world.resize(robot->links.size());
    bound_centres.resize(robot->links.size());
    centres_ready.assign(robot->links.size(), 0);
    sphere_overlaps.assign(sphere_begin.back(), 0.0);
    overlaps_at.assign(robot->links.size(), 0);
    for (const auto& link : robot->links) {
      shape_slot.push_back(last_separating.size());
      last_separating.resize(last_separating.size() + link.shapes.size(), 0);
    }
    world_planes.resize(last_separating.size());
    plane_placed.resize(last_separating.size());
    active.assign(robot->links.size(), 1);
    // reach[l][j]: an upper bound, valid in every configuration, on the distance from joint j's axis to
    // any point of link l's cover. The axis passes through the joint's child-link origin; from there
    // the chain to link l is a sum of fixed offsets (joint origins, plus the finger travel), then the
    // cover's farthest sphere surface from link l's origin (triangle inequality).
    const robot::RobotModel& model = geometry->model();
    reach.assign(robot->links.size(), std::vector<double>(model.dof(), 0.0));
    for (size_t l = 0; l < robot->links.size(); ++l) {
      const LinkGeometry& link = robot->links[l];
      double r = link.bound.center.norm() + link.bound.radius;
      for (const Sphere& s : link.spheres) r = std::max(r, s.center.norm() + s.radius);
      for (int k = link.link_index; k >= 0; k = model.links()[k].parent) {
        const robot::Link& at = model.links()[k];
        if (at.joint_type == robot::JointType::kArm)
          reach[l][at.joint_index] = std::max(reach[l][at.joint_index], r * (1.0 + 1e-9));  // rounding
        r += at.joint_origin.translation().norm();
        if (at.joint_type == robot::JointType::kFinger)
          r += std::max(std::abs(at.finger_lower), std::abs(at.finger_upper)) * at.axis.norm();
      }
    }
    speed.assign(robot->links.size(), 0.0);
  }

  // The certificate of free_extent_unchecked for the placed links (all active, arm configuration):
  // > 0 proves every configuration q + t * direction, |t| <= result, free; 0: no proof, run the exact
  // test. Scene clearances come from the field's one-lookup bound first and its 8-lookup bound only
  // where the first leaves a sphere within the margin.
  double certified_extent(const double* direction) {
    if (!settings.early_out || offset_mode) return 0.0;
    if (world->octree && !field) return 0.0;
    const int dof = geometry->model().dof();
    const double margin = settings.early_out_margin_m;
    const bool has_points = points && points->points().rows() > 0;
    const double point_reach = has_points ? points->clearance_m() : 0.0;
    double tau = std::numeric_limits<double>::infinity();
    for (size_t l = 0; l < robot->links.size(); ++l) {
      double v = 0.0;
      for (int j = 0; j < dof; ++j) v += reach[l][j] * std::abs(direction[j]);
      speed[l] = v;
      const LinkGeometry& link = robot->links[l];
      // Links that never move keep their exact, per-scene verdicts against the octree and the table.
      if (link.is_static && (static_scene[l] || static_table[l])) return 0.0;
      if (link.is_static && !has_points) continue;
      // Clearance of one sphere from the field (8 lookups only near it), the table and the points' box;
      // static links keep their exact per-scene verdicts against the first two.
      auto clearance = [&](const Eigen::Vector3d& centre, double radius) {
        double c = std::numeric_limits<double>::infinity();
        if (field && !link.is_static) {
          c = field->lower_bound(centre) - radius;
          if (c <= margin) c = field->tight_lower_bound(centre) - radius;
        }
        if (world->table && !link.is_static) {
          const Eigen::Vector4d& plane = *world->settings.table_plane;
          c = std::min(c, plane.head<3>().dot(centre) + plane[3] - radius);
        }
        if (has_points) {
          const Eigen::Vector3d outside = (points->lower() - centre).cwiseMax(centre - points->upper()).cwiseMax(0.0);
          c = std::min(c, outside.norm() - radius - point_reach);
        }
        return c;
      };
      // The bounding sphere alone first; the cover only where it is not clear.
      double c = clearance(bound_centres[l], link.bound.radius);
      if (!(c > margin)) {
        ensure_centres(l);
        c = std::numeric_limits<double>::infinity();
        for (size_t s = 0; s < link.spheres.size() && c > margin; ++s)
          c = std::min(c, clearance(centres[sphere_begin[l] + s], link.spheres[s].radius));
        if (c <= margin) return 0.0;
      }
      if (v > 0) tau = std::min(tau, (c - margin) / v);
    }
    if (settings.self_collision)
      for (const auto& [a, b] : robot->self_pairs) {
        const double v = speed[a] + speed[b];
        const LinkGeometry& la = robot->links[a];
        const LinkGeometry& lb = robot->links[b];
        double c = (bound_centres[a] - bound_centres[b]).norm() - la.bound.radius - lb.bound.radius;
        if (c > margin && (v <= 0 || (c - margin) / v >= tau)) continue;  // the bound spheres settle it
        c = std::numeric_limits<double>::infinity();
        ensure_centres(a);
        ensure_centres(b);
        for (size_t i = 0; i < la.spheres.size(); ++i)
          for (size_t j = 0; j < lb.spheres.size(); ++j)
            c = std::min(c, (centres[sphere_begin[a] + i] - centres[sphere_begin[b] + j]).norm() -
                                la.spheres[i].radius - lb.spheres[j].radius);
        if (c <= margin) return 0.0;
        if (v > 0) tau = std::min(tau, (c - margin) / v);
      }
    return tau;
  }

  void attach(std::shared_ptr<const Scene> scene_in) {
    if (!scene_in) throw InvalidInput("CollisionChecker: scene is null");
    scene = std::move(scene_in);
    world = &scene->impl();
    // Build (or fetch) the shared distance field now, not inside the first timed query.
    field = (settings.early_out && world->octree) ? world->distance_field() : nullptr;
    leaves = (settings.early_out && settings.leaf_test && world->octree) ? world->leaf_index() : nullptr;
    if (leaves) leaf_seen.assign(leaves->boxes.size(), 0);
    for (auto& placed : plane_placed) std::fill(placed.begin(), placed.end(), 0);  // stamps restart
    leaf_stamp = 0;
    // Exact verdicts of the links that never move, once per scene (FCL, the same test as below).
    static_table.assign(robot->links.size(), 0);
    static_scene.assign(robot->links.size(), 0);
    std::vector<Eigen::Isometry3d> home_poses;
    kinematics.link_poses_unchecked(geometry->model().home().data(), 0.0, home_poses);
    for (size_t l = 0; l < robot->links.size() && settings.early_out; ++l) {
      if (!robot->links[l].is_static) continue;
      link_world[l] = home_poses[robot->links[l].link_index];
      if (world->table) static_table[l] = link_vs(l, world->table.get()) ? 1 : 0;
      if (world->octree) static_scene[l] = link_vs(l, world->octree.get()) ? 1 : 0;
    }
  }

  // Places every link (or only `active` ones) and their sphere centres in the world.
  void place(const std::vector<Eigen::Isometry3d>& model_poses, const Eigen::Isometry3d* offset) {
    if (++pose_stamp == 0) pose_stamp = 1;  // (overlaps_at is reset below for every placed link)
    for (size_t l = 0; l < robot->links.size(); ++l) {
      if (!active[l]) continue;
      const LinkGeometry& link = robot->links[l];
      link_world[l] = offset ? *offset * model_poses[link.link_index] : model_poses[link.link_index];
      bound_centres[l] = link_world[l] * link.bound.center;
      centres_ready[l] = 0;  // cover centres are placed on first use (ensure_centres)
      overlaps_at[l] = 0;    // and no sphere overlap is known for this pose yet
    }
  }

  // The link's cover sphere centres in the world, placed on first use after place().
  void ensure_centres(size_t l) const {
    if (centres_ready[l]) return;
    const LinkGeometry& link = robot->links[l];
    const Eigen::Isometry3d& pose = link_world[l];
    for (size_t s = 0; s < link.spheres.size(); ++s) centres[sphere_begin[l] + s] = pose * link.spheres[s].center;
    centres_ready[l] = 1;
  }

  bool collide(const fcl::CollisionGeometry<double>* a, const Eigen::Isometry3d& ta,
               const fcl::CollisionGeometry<double>* b, const Eigen::Isometry3d& tb) {
    ++exact;
    result.clear();
    return fcl::collide(a, ta, b, tb, request, result) > 0;
  }

  // A face plane of the shape (world planes of the current test, `planes`) that keeps the whole leaf box
  // more than the margin outside: then GJK cannot find an intersection. Starts at the last plane that
  // separated a leaf from this shape.
  bool separated(const fcl::AABB<double>& bv, size_t shape_index) {
    const Eigen::Vector3d c = bv.center();
    const Eigen::Vector3d h = 0.5 * (bv.max_ - bv.min_);
    const size_t n = shape_planes->size();
    size_t& start = last_separating[shape_index];
    for (size_t k = 0; k < n; ++k) {
      const size_t i = (start + k) % n;
      Eigen::Vector4d& p = (*shape_planes)[i];
      if ((*shape_planes_placed)[i] != leaf_stamp) {  // placed in the world on first use in this test
        const Eigen::Vector4d& local = current_shape->planes[i];
        const Eigen::Vector3d normal = current_pose->linear() * local.head<3>();
        p = Eigen::Vector4d(normal.x(), normal.y(), normal.z(), local.w() + normal.dot(current_pose->translation()));
        (*shape_planes_placed)[i] = leaf_stamp;
      }
      const double lowest = p.x() * c.x() + p.y() * c.y() + p.z() * c.z() -
                            (std::abs(p.x()) * h.x() + std::abs(p.y()) * h.y() + std::abs(p.z()) * h.z());
      if (lowest > p.w() + settings.early_out_margin_m) {
        start = i;
        return true;
      }
    }
    return false;
  }
  template <typename Shape>
  bool shape_vs_leaves(const Shape& shape, const Eigen::Isometry3d& tf, const fcl::OBB<double>& obb, size_t from,
                       size_t shape_index) {
    const fcl::Transform3<double> identity = fcl::Transform3<double>::Identity();
    for (size_t i = from; i < leaf_candidates.size(); ++i) {
      const fcl::AABB<double>& bv = leaves->boxes[leaf_candidates[i]];
      if (!shape_planes->empty() && separated(bv, shape_index)) continue;  // cheaper than the OBB test
      fcl::OBB<double> leaf_obb;
      fcl::convertBV(bv, identity, leaf_obb);
      if (!leaf_obb.overlap(obb)) continue;
      fcl::Box<double> box;
      fcl::Transform3<double> box_tf;
      fcl::constructBox(bv, identity, box, box_tf);
      if (gjk.shapeIntersect(box, box_tf, shape, tf, nullptr)) return true;
    }
    return false;
  }
  // Points shape_planes at shape k of link l: its face planes, placed in the world lazily (separated()).
  void prepare_planes(size_t l, size_t k) {
    const LinkShape& shape = robot->links[l].shapes[k];
    const size_t index = shape_slot[l] + k;
    // The shape's face planes in the world, once per exact test: n.x <= d in the link frame becomes
    // (R n).x <= d + (R n).t for the link pose (R, t).
    std::vector<Eigen::Vector4d>& planes = world_planes[index];
    std::vector<std::uint32_t>& placed = plane_placed[index];
    if (planes.size() != shape.planes.size()) {
      planes.resize(shape.planes.size());
      placed.assign(shape.planes.size(), 0);
    }
    shape_planes = &planes;
    shape_planes_placed = &placed;
    current_shape = &shape;
    current_pose = &link_world[l];
  }

  // FCL's leaf test of one shape against leaf_candidates[from...].
  bool shape_vs_candidates(size_t l, size_t k, const Eigen::Isometry3d& tf, const fcl::OBB<double>& obb, size_t from) {
    const LinkShape& shape = robot->links[l].shapes[k];
    const size_t index = shape_slot[l] + k;
    prepare_planes(l, k);
    switch (shape.geometry->getNodeType()) {
      case fcl::GEOM_CONVEX:
        return shape_vs_leaves(static_cast<const fcl::Convex<double>&>(*shape.geometry), tf, obb, from, index);
      case fcl::GEOM_BOX:
        return shape_vs_leaves(static_cast<const fcl::Box<double>&>(*shape.geometry), tf, obb, from, index);
      case fcl::GEOM_SPHERE:
        return shape_vs_leaves(static_cast<const fcl::Sphere<double>&>(*shape.geometry), tf, obb, from, index);
      case fcl::GEOM_CYLINDER:
        return shape_vs_leaves(static_cast<const fcl::Cylinder<double>&>(*shape.geometry), tf, obb, from, index);
      default:
        return false;  // not reached: link_vs_scene sends other shapes to FCL's traversal
    }
  }
  static bool leaf_testable(const LinkShape& shape) {
    const auto type = shape.geometry->getNodeType();
    return type == fcl::GEOM_CONVEX || type == fcl::GEOM_BOX || type == fcl::GEOM_SPHERE || type == fcl::GEOM_CYLINDER;
  }

  // Exact link vs the octree: FCL's own leaf test (OBB overlap, then its GJK shape-box intersection on
  // the leaf box as its traversal computes it) on every occupied leaf that comes within the margin of
  // one of the link's cover spheres, instead of FCL's traversal from the root. Leaves farther from the
  // cover than the margin cannot touch the link (the cover contains it), so the verdict is FCL's. The
  // spheres go deepest first and each one's new leaves are tested at once, so a contact ends the test
  // early. Falls back to FCL's traversal without an index or for other shapes.
  bool link_vs_scene(size_t l) {
    if (!leaves) return link_vs(l, world->octree.get());
    const LinkGeometry& link = robot->links[l];
    for (const LinkShape& shape : link.shapes)
      if (!leaf_testable(shape)) return link_vs(l, world->octree.get());
    ensure_centres(l);
    if (++leaf_stamp == 0) {
      std::fill(leaf_seen.begin(), leaf_seen.end(), 0);
      for (auto& placed : plane_placed) std::fill(placed.begin(), placed.end(), 0);
      leaf_stamp = 1;
    }
    const double margin = settings.early_out_margin_m;
    // Cover spheres that may reach a leaf, deepest overlap with the field's bound first: scene_overlap's
    // per-sphere values (usually just computed by the early-out for this pose). When it stops at the
    // bounding sphere, no cover sphere comes within the margin of any leaf.
    if (overlaps_at[l] != pose_stamp) scene_overlap(l);
    if (overlaps_at[l] != pose_stamp) return false;
    sphere_order.clear();
    for (size_t s = 0; s < link.spheres.size(); ++s) {
      const double overlap = sphere_overlaps[sphere_begin[l] + s];
      if (overlap >= 0) sphere_order.push_back({overlap, static_cast<int>(s)});
    }
    std::sort(sphere_order.begin(), sphere_order.end(),
              [](const std::pair<double, int>& x, const std::pair<double, int>& y) { return x.first > y.first; });
    shape_obbs.resize(link.shapes.size());
    shape_tfs.resize(link.shapes.size());
    for (size_t k = 0; k < link.shapes.size(); ++k) {
      shape_tfs[k] = link_world[l] * link.shapes[k].origin;
      fcl::convertBV(link.shapes[k].local_aabb, shape_tfs[k], shape_obbs[k]);
    }
    ++exact;
    const LeafIndex& index = *leaves;
    leaf_candidates.clear();
    for (const auto& [depth, s] : sphere_order) {
      const Eigen::Vector3d& c = centres[sphere_begin[l] + s];
      const double reach = link.spheres[s].radius + margin, reach2 = reach * reach;
      // Blocks of cells the ball can reach, then their leaves.
      const double block_m = LeafIndex::kBlock * index.cell;
      const long bdims[3] = {index.bnx, index.bny, index.bnz};
      long from[3], to[3];
      bool empty = false;
      for (int a = 0; a < 3; ++a) {
        from[a] = std::max(0L, static_cast<long>(std::floor((c[a] - reach - index.origin[a]) / block_m - 1e-6)));
        to[a] =
            std::min(bdims[a] - 1, static_cast<long>(std::floor((c[a] + reach - index.origin[a]) / block_m + 1e-6)));
        empty |= from[a] > to[a];
      }
      if (empty) continue;
      const size_t first_new = leaf_candidates.size();
      const double pad = 1e-9 * index.cell;
      for (long z = from[2]; z <= to[2]; ++z) {
        const double z0 = index.origin.z() + z * block_m;
        const double dz = std::max({z0 - c.z(), c.z() - (z0 + block_m), 0.0});
        for (long y = from[1]; y <= to[1]; ++y) {
          const double y0 = index.origin.y() + y * block_m;
          const double dy = std::max({y0 - c.y(), c.y() - (y0 + block_m), 0.0});
          for (long x = from[0]; x <= to[0]; ++x) {
            const double x0 = index.origin.x() + x * block_m;
            const double dx = std::max({x0 - c.x(), c.x() - (x0 + block_m), 0.0});
            if (dx * dx + dy * dy + dz * dz > (reach + pad) * (reach + pad)) continue;
            const long block = (z * index.bny + y) * index.bnx + x;
            if (index.block_start[block] == index.block_start[block + 1]) continue;
            for (int k = index.block_start[block]; k < index.block_start[block + 1]; ++k) {
              const int id = index.block_leaves[k];
              if (leaf_seen[id] == leaf_stamp) continue;
              const fcl::AABB<double>& bv = index.boxes[id];
              const Eigen::Vector3d gap = (bv.min_ - c).cwiseMax(c - bv.max_).cwiseMax(0.0);
              if (gap.squaredNorm() > reach2) continue;
              leaf_seen[id] = leaf_stamp;
              leaf_candidates.push_back(id);
            }
          }
        }
      }
      if (leaf_candidates.size() == first_new) continue;
      for (size_t k = 0; k < link.shapes.size(); ++k)
        if (shape_vs_candidates(l, k, shape_tfs[k], shape_obbs[k], first_new)) return true;
    }
    return false;
  }

  bool link_vs(size_t l, const fcl::CollisionGeometry<double>* obstacle) {
    for (const LinkShape& shape : robot->links[l].shapes)
      if (collide(shape.geometry.get(), link_world[l] * shape.origin, obstacle, Eigen::Isometry3d::Identity()))
        return true;
    return false;
  }

  // Exact link vs table without FCL's BVH traversal (whose half-space bounding volume prunes nothing):
  // meshes by the vertex predicate FCL's halfspaceTriangleIntersect applies to every triangle, boxes
  // and other primitives by FCL's own primitive test.
  bool link_vs_table(size_t l) {
    const fcl::Halfspace<double>& table = *world->table;
    for (const LinkShape& shape : robot->links[l].shapes) {
      if (shape.kind == LinkShape::Kind::kMesh) {
        ++exact;
        const Eigen::Isometry3d& pose = link_world[l];
        // n.(R v + t) - d <= 0  <=>  (R^T n).v <= d - n.t
        const Eigen::Vector3d local_normal = pose.linear().transpose() * table.n;
        const double limit = table.d - table.n.dot(pose.translation());
        for (const Eigen::Vector3d& v : shape.link_vertices)
          if (local_normal.dot(v) <= limit) return true;
      } else if (shape.kind == LinkShape::Kind::kBox) {
        ++exact;
        if (fcl::detail::boxHalfspaceIntersect(static_cast<const fcl::Box<double>&>(*shape.geometry),
                                               link_world[l] * shape.origin, table, Eigen::Isometry3d::Identity()))
          return true;
      } else if (collide(shape.geometry.get(), link_world[l] * shape.origin, &table, Eigen::Isometry3d::Identity())) {
        return true;
      }
    }
    return false;
  }

  bool pair_exact(size_t a, size_t b) {
    for (const LinkShape& sa : robot->links[a].shapes)
      for (const LinkShape& sb : robot->links[b].shapes)
        if (collide(sa.geometry.get(), link_world[a] * sa.origin, sb.geometry.get(), link_world[b] * sb.origin))
          return true;
    return false;
  }

  // Conservative tests: true means "may touch, run FCL"; false is a proof of no contact.
  bool may_touch_table(size_t l) const {
    if (!settings.early_out) return true;
    const Eigen::Vector4d& plane = *world->settings.table_plane;
    const LinkGeometry& link = robot->links[l];
    if (plane.head<3>().dot(bound_centres[l]) + plane[3] > link.bound.radius + settings.early_out_margin_m)
      return false;  // the bounding sphere clears the table
    ensure_centres(l);
    for (size_t s = 0; s < link.spheres.size(); ++s) {
      const double clearance = plane.head<3>().dot(centres[sphere_begin[l] + s]) + plane[3];
      if (clearance <= link.spheres[s].radius + settings.early_out_margin_m) return true;
    }
    return false;
  }

  // Largest amount by which a cover sphere reaches into the scene's conservative bound (plus margin):
  // > 0 means "may touch, run FCL"; <= 0 is a proof of no contact. Without a field: always "may touch".
  // Two looks, the second only where the first cannot prove "free": the link's bounding sphere (one
  // lookup), then its cover.
  double scene_overlap(size_t l) const {
    if (!field) return std::numeric_limits<double>::infinity();
    const LinkGeometry& link = robot->links[l];
    const double margin = settings.early_out_margin_m;
    const double bound_gap = field->lower_bound(bound_centres[l]) - (link.bound.radius + margin);
    if (bound_gap > 0) return -bound_gap;
    auto overlap_of = [&](const Eigen::Vector3d& centre, double radius) {
      const double reach = radius + margin;
      const double overlap = reach - field->lower_bound(centre);
      return overlap >= 0 ? reach - field->tight_lower_bound(centre) : overlap;  // second look, 8 lookups
    };
    double worst = -std::numeric_limits<double>::infinity();
    ensure_centres(l);
    for (size_t s = 0; s < link.spheres.size(); ++s) {
      const double overlap = overlap_of(centres[sphere_begin[l] + s], link.spheres[s].radius);
      sphere_overlaps[sphere_begin[l] + s] = overlap;  // kept for link_vs_scene's sphere order
      worst = std::max(worst, overlap);
    }
    overlaps_at[l] = pose_stamp;
    return worst;
  }
  bool may_touch_scene(size_t l) const { return scene_overlap(l) >= 0; }

  // The same for a pair of links' covers.
  double pair_overlap(size_t a, size_t b) const {
    if (!settings.early_out) return std::numeric_limits<double>::infinity();
    const LinkGeometry& la = robot->links[a];
    const LinkGeometry& lb = robot->links[b];
    const double margin = settings.early_out_margin_m;
    const double reach = la.bound.radius + lb.bound.radius + margin;
    double worst = -std::numeric_limits<double>::infinity();
    if ((bound_centres[a] - bound_centres[b]).squaredNorm() > reach * reach) return worst;
    ensure_centres(a);
    ensure_centres(b);
    for (size_t i = 0; i < la.spheres.size(); ++i) {
      const Eigen::Vector3d& ci = centres[sphere_begin[a] + i];
      // A sphere of a clear of b's bounding sphere overlaps none of b's spheres (they lie inside it).
      const double to_bound = la.spheres[i].radius + lb.bound.radius + margin;
      if ((ci - bound_centres[b]).squaredNorm() > to_bound * to_bound) continue;
      for (size_t j = 0; j < lb.spheres.size(); ++j) {
        const double r = la.spheres[i].radius + lb.spheres[j].radius + margin;
        const double d2 = (ci - centres[sphere_begin[b] + j]).squaredNorm();
        if (d2 <= r * r) worst = std::max(worst, r - std::sqrt(d2));
      }
    }
    return worst;
  }
  bool may_touch_pair(size_t a, size_t b) const { return pair_overlap(a, b) >= 0; }

  // Early-out path, first contact only: run the FCL tests the covers could not rule out, deepest
  // cover overlap first, so that a colliding configuration usually needs a single FCL call.
  bool first_contact_ordered(bool self) {
    candidates.clear();
    if (self && settings.self_collision)
      for (int p = 0; p < static_cast<int>(robot->self_pairs.size()); ++p) {
        const auto [a, b] = robot->self_pairs[p];
        const double overlap = pair_overlap(a, b);
        if (overlap >= 0) candidates.push_back({overlap, p, true});
      }
    if (world->octree)
      for (size_t l = 0; l < robot->links.size(); ++l) {
        if (!active[l]) continue;
        if (robot->links[l].is_static && !offset_mode) {
          if (static_scene[l]) return true;
          continue;
        }
        const double overlap = scene_overlap(l);
        if (overlap >= 0) candidates.push_back({overlap, static_cast<int>(l), false});
      }
    std::sort(candidates.begin(), candidates.end(),
              [](const Candidate& x, const Candidate& y) { return x.overlap > y.overlap; });
    for (const Candidate& c : candidates) {
      if (c.is_pair) {
        const auto [a, b] = robot->self_pairs[c.index];
        if (pair_exact(a, b)) return true;
      } else if (link_vs_scene(c.index)) {
        return true;
      }
    }
    return false;
  }

  // Scene and table first pass for the active links; then self pairs. Stops at the first contact
  // unless `all` is given, in which case every contact is collected.
  bool any_contact(bool self, std::vector<Contact>* all) {
    const bool has_table = static_cast<bool>(world->table);
    const bool has_octree = static_cast<bool>(world->octree);
    bool hit = false;
    // Cheap exact tests first: the half-space.
    if (has_table)
      for (size_t l = 0; l < robot->links.size(); ++l) {
        if (!active[l]) continue;
        const bool use_static = robot->links[l].is_static && !offset_mode && settings.early_out;
        const bool touches = use_static           ? static_table[l]
                             : settings.early_out ? (may_touch_table(l) && link_vs_table(l))
                                                  : link_vs(l, world->table.get());
        if (!touches) continue;
        {
          if (!all) return true;
          hit = true;
          all->push_back({robot->links[l].name, "table"});
        }
      }
    if (!all && settings.early_out) return first_contact_ordered(self) || any_point_contact(nullptr);
    if (self && settings.self_collision)
      for (const auto& [a, b] : robot->self_pairs) {
        if (!may_touch_pair(a, b)) continue;
        if (pair_exact(a, b)) {
          if (!all) return true;
          hit = true;
          all->push_back({robot->links[a].name, robot->links[b].name});
        }
      }
    if (has_octree)
      for (size_t l = 0; l < robot->links.size(); ++l) {
        if (!active[l]) continue;
        const bool use_static = robot->links[l].is_static && !offset_mode && settings.early_out;
        if (use_static
                ? !static_scene[l]
                : (!may_touch_scene(l) || !(settings.early_out ? link_vs_scene(l) : link_vs(l, world->octree.get()))))
          continue;
        {
          if (!all) return true;
          hit = true;
          all->push_back({robot->links[l].name, "scene"});
        }
      }
    if (any_point_contact(all)) {
      if (!all) return true;
      hit = true;
    }
    return hit;
  }

  void check_opening(double opening_m) const {
    const double max_opening = geometry->model().max_opening();
    if (!std::isfinite(opening_m) || opening_m < -1e-12 || opening_m > max_opening + 1e-12) {
      std::ostringstream msg;
      msg << "opening_m: must be a finite finger opening in [0, " << max_opening << "] m, got " << opening_m;
      throw InvalidInput(msg.str());
    }
  }

  void check_q(const Eigen::VectorXd& q) const { geometry->model().check_configuration(q); }

  void check_pose(const Eigen::Isometry3d& pose) const {
    const Eigen::Matrix4d& m = pose.matrix();
    if (!m.allFinite()) {
      std::ostringstream msg;
      msg << "tcp_pose: must be finite, got\n" << m;
      throw InvalidInput(msg.str());
    }
    const Eigen::Matrix3d r = pose.linear();
    const double orthogonality = (r.transpose() * r - Eigen::Matrix3d::Identity()).norm();
    if (orthogonality > 1e-6 || r.determinant() < 0) {
      std::ostringstream msg;
      msg << "tcp_pose: rotation block is not a proper rotation (|R^T R - I| = " << orthogonality
          << ", det = " << r.determinant() << ")";
      throw InvalidInput(msg.str());
    }
  }

  // Poses the gripper links so that the TCP lands on `tcp_pose`; only gripper links stay active.
  void place_gripper(const Eigen::Isometry3d& tcp_pose, double opening_m) {
    const robot::RobotModel& model = geometry->model();
    kinematics.link_poses_unchecked(model.home().data(), opening_m, poses);
    const Eigen::Isometry3d offset = tcp_pose * poses[model.tip_index()].inverse();
    active.assign(robot->links.size(), 0);
    for (int l : robot->gripper) active[l] = 1;
    offset_mode = true;
    place(poses, &offset);
  }

  void activate_all() {
    active.assign(robot->links.size(), 1);
    offset_mode = false;
  }

  std::shared_ptr<const RobotGeometry> geometry;
  const RobotGeometry::Impl* robot;
  std::shared_ptr<const Scene> scene;
  const Scene::Impl* world = nullptr;
  const DistanceField* field = nullptr;
  CheckerSettings settings;
  robot::Kinematics kinematics;
  std::vector<Eigen::Isometry3d> poses, link_world;
  mutable std::vector<Eigen::Vector3d> centres;
  std::vector<Eigen::Vector3d> bound_centres;
  mutable std::vector<char> centres_ready;         ///< Per link: centres placed for the current pose.
  mutable std::vector<double> sphere_overlaps;     ///< Per cover sphere: scene_overlap's value ...
  mutable std::vector<std::uint32_t> overlaps_at;  ///< ... valid for the link while this equals pose_stamp.
  std::uint32_t pose_stamp = 0;
  std::vector<int> sphere_begin;
  std::vector<char> active;
  struct Candidate {
    double overlap;
    int index;  ///< self_pairs index or link index
    bool is_pair;
  };
  std::vector<Candidate> candidates;
  std::vector<char> static_table, static_scene;  ///< Cached verdicts of static links, per scene.
  bool offset_mode = false;                      ///< Gripper query: links placed relative to a TCP pose.
  fcl::CollisionRequest<double> request;
  fcl::CollisionResult<double> result;
  std::uint64_t exact = 0;
  std::shared_ptr<const PointObstacles> points;
  std::shared_ptr<fcl::Sphere<double>> point_sphere;
  std::vector<std::vector<double>> reach;  ///< [link][joint], see the constructor.
  std::vector<double> speed;               ///< Per link: sum_j reach * |direction_j| of the current query.
  const LeafIndex* leaves = nullptr;       ///< The scene's leaf index (early-out only).
  std::vector<std::uint32_t> leaf_seen;    ///< Per leaf: the stamp of the last query that took it.
  std::uint32_t leaf_stamp = 0;
  std::vector<int> leaf_candidates;
  std::vector<std::pair<double, int>> sphere_order;
  std::vector<fcl::OBB<double>> shape_obbs;
  std::vector<std::vector<Eigen::Vector4d>> world_planes;     ///< Per shape: face planes in the world ...
  std::vector<std::vector<std::uint32_t>> plane_placed;       ///< ... each for the exact test of this stamp.
  std::vector<Eigen::Vector4d>* shape_planes = nullptr;       ///< The shape under test: its world planes,
  std::vector<std::uint32_t>* shape_planes_placed = nullptr;  ///< their stamps,
  const LinkShape* current_shape = nullptr;                   ///< the shape
  const Eigen::Isometry3d* current_pose = nullptr;            ///< and its link's pose.
  std::vector<size_t> shape_slot;       ///< Per link: index of its first shape in last_separating.
  std::vector<size_t> last_separating;  ///< Per shape: the plane that last separated a leaf.
  std::vector<Eigen::Isometry3d> shape_tfs;
  fcl::detail::GJKSolver_libccd<double> gjk = [] {
    fcl::detail::GJKSolver_libccd<double> solver;  // as fcl::collide sets it up for our request
    solver.collision_tolerance = fcl::CollisionRequest<double>().gjk_tolerance;
    return solver;
  }();

  // Exact link vs the point obstacles: FCL's solid link shapes against a sphere of the clearance radius
  // at every point that the link's bounding sphere can reach.
  bool link_vs_points(size_t l) {
    const PointObstacles& p = *points;
    const LinkGeometry& link = robot->links[l];
    const double c = p.clearance_m();
    const double reach = link.bound.radius + c + settings.early_out_margin_m;
    const Eigen::Vector3d& centre = bound_centres[l];
    const Eigen::Vector3d outside = (p.lower() - centre).cwiseMax(centre - p.upper()).cwiseMax(0.0);
    if (outside.squaredNorm() > reach * reach) return false;
    const double reach2 = reach * reach;
    const PointMatrix& pts = p.points();
    for (Eigen::Index i = 0; i < pts.rows(); ++i) {
      const Eigen::Vector3d x = pts.row(i).transpose();
      if ((x - centre).squaredNorm() > reach2) continue;
      ensure_centres(l);
      bool near = !settings.early_out;
      for (size_t s = 0; s < link.spheres.size() && !near; ++s) {
        const double r = link.spheres[s].radius + c + settings.early_out_margin_m;
        near = (centres[sphere_begin[l] + s] - x).squaredNorm() <= r * r;
      }
      if (!near) continue;
      Eigen::Isometry3d at = Eigen::Isometry3d::Identity();
      at.translation() = x;
      for (const LinkShape& shape : link.shapes)
        if (collide(shape.geometry.get(), link_world[l] * shape.origin, point_sphere.get(), at)) return true;
    }
    return false;
  }
  bool any_point_contact(std::vector<Contact>* all) {
    if (!points || points->points().rows() == 0) return false;
    bool hit = false;
    for (size_t l = 0; l < robot->links.size(); ++l) {
      if (!active[l] || !link_vs_points(l)) continue;
      if (!all) return true;
      hit = true;
      all->push_back({robot->links[l].name, "points"});
    }
    return hit;
  }
};

void CheckerSettings::validate(const std::string& prefix) const {
  if (!(early_out_margin_m >= 0.0 && early_out_margin_m <= 0.01))
    common::bad_setting(prefix, "early_out_margin_m", early_out_margin_m, "in [0, 0.01] m");
}

CollisionChecker::CollisionChecker(std::shared_ptr<const RobotGeometry> geometry, std::shared_ptr<const Scene> scene,
                                   CheckerSettings settings) {
  if (!geometry) throw InvalidInput("CollisionChecker: geometry is null");
  settings.validate();
  impl_ = std::make_unique<Impl>(std::move(geometry), settings);
  impl_->attach(std::move(scene));
}

CollisionChecker::~CollisionChecker() = default;

void CollisionChecker::set_scene(std::shared_ptr<const Scene> scene) { impl_->attach(std::move(scene)); }

void CollisionChecker::set_point_obstacles(std::shared_ptr<const PointObstacles> points) {
  Impl& d = *impl_;
  d.points = std::move(points);
  if (d.points && (!d.point_sphere || d.point_sphere->radius != d.points->clearance_m()))
    d.point_sphere = std::make_shared<fcl::Sphere<double>>(d.points->clearance_m());
}

std::shared_ptr<const PointObstacles> PointObstacles::make(PointMatrix points, double clearance_m) {
  if (!std::isfinite(clearance_m) || clearance_m < 0) {
    std::ostringstream msg;
    msg << "clearance_m: must be finite and >= 0, got " << clearance_m;
    throw InvalidInput(msg.str());
  }
  auto out = std::shared_ptr<PointObstacles>(new PointObstacles());
  out->lower_ = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  out->upper_ = -out->lower_;
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    if (!points.row(i).allFinite()) {
      std::ostringstream msg;
      msg << "points row " << i << ": must be finite, got (" << points.row(i) << ")";
      throw InvalidInput(msg.str());
    }
    out->lower_ = out->lower_.cwiseMin(points.row(i).transpose());
    out->upper_ = out->upper_.cwiseMax(points.row(i).transpose());
  }
  out->points_ = std::move(points);
  out->clearance_m_ = clearance_m;
  return out;
}

GripperSolids gripper_solids(const RobotGeometry& geometry) {
  const robot::RobotModel& model = geometry.model();
  const auto& links = model.links();
  auto is_finger = [&](int link_index) {
    for (int at = link_index; at >= 0; at = links[at].parent) {
      if (links[at].joint_type == robot::JointType::kFinger) return true;
      if (links[at].joint_type == robot::JointType::kArm) return false;
    }
    return false;
  };
  GripperSolids out;
  const LinkGeometry* hand = nullptr;
  for (int g : geometry.impl().gripper) {
    const LinkGeometry& link = geometry.impl().links[g];
    if (is_finger(link.link_index)) continue;
    if (hand)
      throw InvalidInput("gripper_solids: the gripper has two links no finger moves: " + hand->name + ", " + link.name);
    hand = &link;
  }
  if (!hand || hand->shapes.size() != 1 || hand->shapes[0].kind != LinkShape::Kind::kMesh ||
      hand->shapes[0].planes.empty())
    throw InvalidInput("gripper_solids: the hand must be one solid mesh (GeometrySettings::solid_links)");
  // A link's pose in the hand frame with every finger joint at `travel_m`, composed from the URDF's joint
  // origins down the chain (no base-frame round trip, so the URDF's numbers come through unrounded).
  auto in_hand = [&](int link_index, double travel_m) {
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    for (int at = link_index; at != hand->link_index; at = links[at].parent) {
      if (at < 0) throw InvalidInput("gripper_solids: link " + links[link_index].name + " is not below the hand");
      Eigen::Isometry3d joint = links[at].joint_origin;
      if (links[at].joint_type == robot::JointType::kFinger) joint.translate(links[at].axis * travel_m);
      pose = joint * pose;
    }
    return pose;
  };
  out.hand_link = hand->name;
  out.hand_planes = hand->shapes[0].planes;
  out.hand_vertices = hand->shapes[0].link_vertices;
  out.tcp_pose = in_hand(model.tip_index(), 0.0);
  auto inside = [&](const Eigen::Vector3d& p) {
    for (const Eigen::Vector4d& plane : out.hand_planes)
      if (plane.head<3>().dot(p) > plane[3] + 1e-9) return false;
    return true;
  };
  const double half_opening = model.max_opening() / 2;
  for (int g : geometry.impl().gripper) {
    const LinkGeometry& link = geometry.impl().links[g];
    if (!is_finger(link.link_index)) continue;
    for (const LinkShape& shape : link.shapes) {
      if (shape.kind != LinkShape::Kind::kBox)
        throw InvalidInput("gripper_solids: finger link " + link.name + " has a collision shape other than a box");
      GripperSolids::Box box;
      box.link = link.name;
      box.pose = in_hand(link.link_index, 0.0) * shape.origin;
      box.half_extents = static_cast<const fcl::Box<double>&>(*shape.geometry).side / 2;
      const Eigen::Isometry3d at_open = in_hand(link.link_index, half_opening) * shape.origin;
      const Eigen::Vector3d moved = at_open.translation() - box.pose.translation();
      if (!(half_opening > 0) || std::abs(moved.norm() - half_opening) > 1e-9)
        throw InvalidInput("gripper_solids: finger link " + link.name + " does not move by half the opening");
      box.travel = moved / half_opening;
      box.inside_hand = true;
      for (const Eigen::Isometry3d& pose : {box.pose, at_open})
        for (int c = 0; c < 8; ++c) {
          const Eigen::Vector3d corner((c & 1 ? 1 : -1) * box.half_extents.x(), (c & 2 ? 1 : -1) * box.half_extents.y(),
                                       (c & 4 ? 1 : -1) * box.half_extents.z());
          box.inside_hand = box.inside_hand && inside(pose * corner);
        }
      out.finger_boxes.push_back(std::move(box));
    }
  }
  if (out.finger_boxes.empty()) throw InvalidInput("gripper_solids: the gripper has no finger boxes");
  return out;
}

JawRegion jaw_region(const RobotGeometry& geometry, double opening_m) {
  const robot::RobotModel& model = geometry.model();
  if (!std::isfinite(opening_m) || opening_m < -1e-12 || opening_m > model.max_opening() + 1e-12) {
    std::ostringstream msg;
    msg << "opening_m: must be a finite finger opening in [0, " << model.max_opening() << "] m, got " << opening_m;
    throw InvalidInput(msg.str());
  }
  robot::Kinematics kinematics(model);
  std::vector<Eigen::Isometry3d> poses;
  kinematics.link_poses_unchecked(model.home().data(), opening_m, poses);
  const Eigen::Isometry3d tcp_from_base = poses[model.tip_index()].inverse();
  const double inf = std::numeric_limits<double>::infinity();
  JawRegion jaw{0.0, inf, -inf, -inf};
  bool any_finger = false;
  for (int g : geometry.impl().gripper) {
    const LinkGeometry& link = geometry.impl().links[g];
    // A finger: a gripper link attached (directly or through fixed joints) by a finger joint.
    bool finger = false;
    for (int at = link.link_index; at >= 0 && !finger; at = model.links()[at].parent) {
      finger = model.links()[at].joint_type == robot::JointType::kFinger;
      if (model.links()[at].joint_type == robot::JointType::kArm) break;
    }
    for (const LinkShape& shape : link.shapes) {
      std::vector<Eigen::Vector3d> vertices = shape.link_vertices;
      if (shape.kind == LinkShape::Kind::kBox) {
        const Eigen::Vector3d half = static_cast<const fcl::Box<double>&>(*shape.geometry).side / 2;
        for (int c = 0; c < 8; ++c)
          vertices.push_back(shape.origin * Eigen::Vector3d((c & 1 ? 1 : -1) * half.x(), (c & 2 ? 1 : -1) * half.y(),
                                                            (c & 4 ? 1 : -1) * half.z()));
      }  // Mesh vertices are stored in the link frame already.
      for (const Eigen::Vector3d& v : vertices) {
        const Eigen::Vector3d p = tcp_from_base * poses[link.link_index] * v;
        if (finger) {
          any_finger = true;
          jaw.half_breadth_m = std::max(jaw.half_breadth_m, std::abs(p.x()));
          jaw.half_gap_m = std::min(jaw.half_gap_m, std::abs(p.y()));
          jaw.tip_z_m = std::max(jaw.tip_z_m, p.z());
        } else {
          jaw.palm_z_m = std::max(jaw.palm_z_m, p.z());
        }
      }
    }
  }
  if (!any_finger || !std::isfinite(jaw.palm_z_m) || jaw.tip_z_m <= jaw.palm_z_m)
    throw InvalidInput("jaw_region: the robot's gripper has no finger geometry ahead of a palm");
  return jaw;
}
const Scene& CollisionChecker::scene() const { return *impl_->scene; }
const robot::RobotModel& CollisionChecker::model() const { return impl_->geometry->model(); }
std::uint64_t CollisionChecker::exact_tests() const { return impl_->exact; }
const CheckerSettings& CollisionChecker::settings() const { return impl_->settings; }

void CollisionChecker::validate(const Eigen::VectorXd& q, double opening_m) const {
  impl_->check_q(q);
  impl_->check_opening(opening_m);
}

void CollisionChecker::validate_opening(double opening_m) const { impl_->check_opening(opening_m); }

bool CollisionChecker::is_valid_unchecked(const double* q, double opening_m) {
  Impl& d = *impl_;
  d.kinematics.link_poses_unchecked(q, opening_m, d.poses);
  d.activate_all();
  d.place(d.poses, nullptr);
  return !d.any_contact(true, nullptr);
}

double CollisionChecker::free_extent_unchecked(const double* q, const double* direction, double opening_m) {
  Impl& d = *impl_;
  d.kinematics.link_poses_unchecked(q, opening_m, d.poses);
  d.activate_all();
  d.place(d.poses, nullptr);
  const double tau = d.certified_extent(direction);
  if (tau > 0) return tau;
  return d.any_contact(true, nullptr) ? -1.0 : 0.0;
}

Eigen::MatrixXd CollisionChecker::joint_reach() const {
  const Impl& d = *impl_;
  Eigen::MatrixXd out(static_cast<Eigen::Index>(d.reach.size()), d.geometry->model().dof());
  for (size_t l = 0; l < d.reach.size(); ++l)
    for (int j = 0; j < out.cols(); ++j) out(static_cast<Eigen::Index>(l), j) = d.reach[l][j];
  return out;
}

bool CollisionChecker::is_valid(const Eigen::VectorXd& q, double opening_m) {
  impl_->check_q(q);
  impl_->check_opening(opening_m);
  return is_valid_unchecked(q.data(), opening_m);
}

std::vector<Contact> CollisionChecker::contacts(const Eigen::VectorXd& q, double opening_m) {
  Impl& d = *impl_;
  d.check_q(q);
  d.check_opening(opening_m);
  d.kinematics.link_poses_unchecked(q.data(), opening_m, d.poses);
  d.activate_all();
  d.place(d.poses, nullptr);
  std::vector<Contact> out;
  d.any_contact(true, &out);
  return out;
}

bool CollisionChecker::gripper_in_collision(const Eigen::Isometry3d& tcp_pose, double opening_m) {
  Impl& d = *impl_;
  d.check_pose(tcp_pose);
  d.check_opening(opening_m);
  d.place_gripper(tcp_pose, opening_m);
  return d.any_contact(false, nullptr);
}

robot::BoolVector CollisionChecker::is_valid_batch(const Eigen::Ref<const robot::ConfigurationMatrix>& q,
                                                   double opening_m) {
  Impl& d = *impl_;
  d.check_opening(opening_m);
  const int dof = model().dof();
  if (q.cols() != dof)
    throw InvalidInput("q: configurations have " + std::to_string(q.cols()) + " values, robot '" + model().name() +
                       "' has " + std::to_string(dof) + " joints");
  for (Eigen::Index i = 0; i < q.rows(); ++i) {
    try {
      d.check_q(q.row(i).transpose());
    } catch (const InvalidInput& error) {
      throw InvalidInput("q[" + std::to_string(i) + "]: " + error.what());
    }
  }
  robot::BoolVector out(q.rows());
  for (Eigen::Index i = 0; i < q.rows(); ++i) out[i] = is_valid_unchecked(q.row(i).data(), opening_m);
  return out;
}

robot::BoolVector CollisionChecker::gripper_in_collision_batch(const std::vector<Eigen::Isometry3d>& tcp_poses,
                                                               double opening_m) {
  robot::BoolVector out(static_cast<Eigen::Index>(tcp_poses.size()));
  for (std::size_t i = 0; i < tcp_poses.size(); ++i) {
    try {
      out[static_cast<Eigen::Index>(i)] = gripper_in_collision(tcp_poses[i], opening_m);
    } catch (const InvalidInput& error) {
      throw InvalidInput("tcp_poses[" + std::to_string(i) + "]: " + error.what());
    }
  }
  return out;
}

std::vector<Contact> CollisionChecker::gripper_contacts(const Eigen::Isometry3d& tcp_pose, double opening_m) {
  Impl& d = *impl_;
  d.check_pose(tcp_pose);
  d.check_opening(opening_m);
  d.place_gripper(tcp_pose, opening_m);
  std::vector<Contact> out;
  d.any_contact(false, &out);
  return out;
}

}  // namespace mofeas::collision
