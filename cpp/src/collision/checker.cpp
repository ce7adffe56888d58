// SPDX-License-Identifier: Apache-2.0
// Collision queries. Every verdict comes from FCL (mesh/primitive vs octree, half-space, other links);
// the optional early-out only skips FCL tests that conservative sphere covers prove cannot touch.
#include "mofeas/collision/checker.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "internal.hpp"
#include "mofeas/common/error.hpp"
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
    active.assign(robot->links.size(), 1);
  }

  void attach(std::shared_ptr<const Scene> scene_in) {
    if (!scene_in) throw InvalidInput("CollisionChecker: scene is null");
    scene = std::move(scene_in);
    world = &scene->impl();
    // Build (or fetch) the shared distance field now, not inside the first timed query.
    field = (settings.early_out && world->octree) ? world->distance_field() : nullptr;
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
    for (size_t l = 0; l < robot->links.size(); ++l) {
      if (!active[l]) continue;
      const LinkGeometry& link = robot->links[l];
      link_world[l] = offset ? *offset * model_poses[link.link_index] : model_poses[link.link_index];
      const Eigen::Isometry3d& pose = link_world[l];
      for (size_t s = 0; s < link.spheres.size(); ++s) centres[sphere_begin[l] + s] = pose * link.spheres[s].center;
      bound_centres[l] = pose * link.bound.center;
    }
  }

  bool collide(const fcl::CollisionGeometry<double>* a, const Eigen::Isometry3d& ta,
               const fcl::CollisionGeometry<double>* b, const Eigen::Isometry3d& tb) {
    ++exact;
    result.clear();
    return fcl::collide(a, ta, b, tb, request, result) > 0;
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
    for (size_t s = 0; s < link.spheres.size(); ++s) {
      const double clearance = plane.head<3>().dot(centres[sphere_begin[l] + s]) + plane[3];
      if (clearance <= link.spheres[s].radius + settings.early_out_margin_m) return true;
    }
    return false;
  }

  // Largest amount by which a cover sphere reaches into the scene's conservative bound (plus margin):
  // > 0 means "may touch, run FCL"; <= 0 is a proof of no contact. Without a field: always "may touch".
  double scene_overlap(size_t l) const {
    if (!field) return std::numeric_limits<double>::infinity();
    const LinkGeometry& link = robot->links[l];
    double worst = -std::numeric_limits<double>::infinity();
    for (size_t s = 0; s < link.spheres.size(); ++s) {
      const Eigen::Vector3d& centre = centres[sphere_begin[l] + s];
      const double reach = link.spheres[s].radius + settings.early_out_margin_m;
      double overlap = reach - field->lower_bound(centre);
      if (overlap >= 0) overlap = reach - field->tight_lower_bound(centre);  // Second look, 8 lookups.
      worst = std::max(worst, overlap);
    }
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
    for (size_t i = 0; i < la.spheres.size(); ++i)
      for (size_t j = 0; j < lb.spheres.size(); ++j) {
        const double r = la.spheres[i].radius + lb.spheres[j].radius + margin;
        const double d2 = (centres[sphere_begin[a] + i] - centres[sphere_begin[b] + j]).squaredNorm();
        if (d2 <= r * r) worst = std::max(worst, r - std::sqrt(d2));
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
      } else if (link_vs(c.index, world->octree.get())) {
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
        const bool touches = use_static ? static_table[l]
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
        if (use_static ? !static_scene[l] : (!may_touch_scene(l) || !link_vs(l, world->octree.get()))) continue;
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
  std::vector<Eigen::Vector3d> centres, bound_centres;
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

CollisionChecker::CollisionChecker(std::shared_ptr<const RobotGeometry> geometry, std::shared_ptr<const Scene> scene,
                                   CheckerSettings settings) {
  if (!geometry) throw InvalidInput("CollisionChecker: geometry is null");
  if (!std::isfinite(settings.early_out_margin_m) || settings.early_out_margin_m < 0)
    throw InvalidInput("early_out_margin_m: must be finite and >= 0, got " +
                       std::to_string(settings.early_out_margin_m));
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
