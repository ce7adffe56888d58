// SPDX-License-Identifier: Apache-2.0
#include "mofeas/collision/scene.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>

#include "internal.hpp"
#include "mofeas/common/error.hpp"
#include "mofeas/common/validate.hpp"

namespace mofeas::collision {
namespace {

// Felzenszwalb-Huttenlocher 1-D squared distance transform of samples f[0..n) (unit spacing).
void squared_distance_1d(const double* f, long n, double* out, long* hull, double* breaks) {
  long k = 0;
  hull[0] = 0;
  breaks[0] = -std::numeric_limits<double>::infinity();
  breaks[1] = std::numeric_limits<double>::infinity();
  for (long q = 1; q < n; ++q) {
    if (!std::isfinite(f[q])) continue;
    if (!std::isfinite(f[hull[k]])) {  // Only infinite samples so far: restart the envelope here.
      hull[k] = q;
      continue;
    }
    double s;
    while (true) {
      const long v = hull[k];
      s = ((f[q] + double(q) * q) - (f[v] + double(v) * v)) / (2.0 * (q - v));
      if (s <= breaks[k] && k > 0) {
        --k;
        continue;
      }
      break;
    }
    ++k;
    hull[k] = q;
    breaks[k] = s;
    breaks[k + 1] = std::numeric_limits<double>::infinity();
  }
  if (!std::isfinite(f[hull[0]])) {
    for (long q = 0; q < n; ++q) out[q] = std::numeric_limits<double>::infinity();
    return;
  }
  k = 0;
  for (long q = 0; q < n; ++q) {
    while (breaks[k + 1] < q) ++k;
    const double delta = double(q - hull[k]);
    out[q] = delta * delta + f[hull[k]];
  }
}

}  // namespace

DistanceField::DistanceField(const std::vector<std::pair<Eigen::Vector3d, double>>& leaves, double resolution_m,
                             double margin_m, std::size_t max_cells) {
  occupied_min_ = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  occupied_max_ = -occupied_min_;
  for (const auto& [corner, size] : leaves) {
    occupied_min_ = occupied_min_.cwiseMin(corner);
    occupied_max_ = occupied_max_.cwiseMax(corner + Eigen::Vector3d::Constant(size));
  }
  // Coarsen by powers of two until the padded grid fits the cell budget.
  cell_ = resolution_m;
  using Index3 = Eigen::Array<long, 3, 1>;
  Index3 lo, hi;
  while (true) {
    const double pad = std::ceil(margin_m / cell_);
    for (int a = 0; a < 3; ++a) {
      lo[a] = static_cast<long>(std::floor(occupied_min_[a] / cell_) - pad);
      hi[a] = static_cast<long>(std::ceil(occupied_max_[a] / cell_) + pad);
    }
    const Index3 n = hi - lo;
    if (static_cast<double>(n.prod()) <= static_cast<double>(max_cells)) break;
    cell_ *= 2.0;
  }
  nx_ = hi[0] - lo[0];
  ny_ = hi[1] - lo[1];
  nz_ = hi[2] - lo[2];
  origin_ = lo.cast<double>().matrix() * cell_;
  inverse_cell_ = 1.0 / cell_;

  const std::size_t total = static_cast<std::size_t>(nx_ * ny_ * nz_);
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<double> grid(total, inf);
  const long dims[3] = {nx_, ny_, nz_};
  for (const auto& [corner, size] : leaves) {
    // Mark every cell the leaf box overlaps; shrink by a hair so boxes on a cell boundary stay inside.
    const double shrink = 1e-9 * cell_;
    long from[3], to[3];
    for (int a = 0; a < 3; ++a) {
      from[a] = static_cast<long>(std::floor((corner[a] + shrink - origin_[a]) * inverse_cell_));
      to[a] = static_cast<long>(std::floor((corner[a] + size - shrink - origin_[a]) * inverse_cell_));
      from[a] = std::clamp(from[a], 0L, dims[a] - 1);
      to[a] = std::clamp(to[a], 0L, dims[a] - 1);
    }
    for (long z = from[2]; z <= to[2]; ++z)
      for (long y = from[1]; y <= to[1]; ++y)
        for (long x = from[0]; x <= to[0]; ++x) grid[(z * ny_ + y) * nx_ + x] = 0.0;
  }

  // Separable exact squared EDT along x, y, z (in cell units).
  const long longest = std::max({nx_, ny_, nz_});
  std::vector<double> line(longest), result(longest), breaks(longest + 1);
  std::vector<long> hull(longest);
  auto pass = [&](long n, long stride, long count_a, long stride_a, long count_b, long stride_b) {
    for (long a = 0; a < count_a; ++a)
      for (long b = 0; b < count_b; ++b) {
        double* base = grid.data() + a * stride_a + b * stride_b;
        for (long i = 0; i < n; ++i) line[i] = base[i * stride];
        squared_distance_1d(line.data(), n, result.data(), hull.data(), breaks.data());
        for (long i = 0; i < n; ++i) base[i * stride] = result[i];
      }
  };
  pass(nx_, 1, nz_, nx_ * ny_, ny_, nx_);
  pass(ny_, nx_, nz_, nx_ * ny_, nx_, 1);
  pass(nz_, nx_ * ny_, ny_, nx_, nx_, 1);

  // The EDT gives k = squared distance (cell units, an integer) to the nearest occupied cell centre.
  // Every occupied centre is then at an integer offset d with |d|^2 >= k, and the distance to its
  // cell box is |max(|d| - 1/2, 0)|: so box_bound(k) = min over such d is an exact lower bound of the
  // distance from this centre to every occupied box. Tabulated for small k (where the early-out decides);
  // beyond, sqrt(k) - sqrt(3)/2 (the diagonal worst case) is used.
  const int reach = 40;
  const long table_size = static_cast<long>(reach) * reach;
  std::vector<double> best_at(3 * table_size + 1, inf);
  for (int x = 0; x <= reach; ++x)
    for (int y = 0; y <= x; ++y)
      for (int z = 0; z <= y; ++z) {
        const long k = static_cast<long>(x) * x + static_cast<long>(y) * y + static_cast<long>(z) * z;
        if (k > 3 * table_size) continue;
        const double ex = std::max(x - 0.5, 0.0), ey = std::max(y - 0.5, 0.0), ez = std::max(z - 0.5, 0.0);
        best_at[k] = std::min(best_at[k], std::sqrt(ex * ex + ey * ey + ez * ez));
      }
  // box_bound(k) = min over offsets with |d|^2 >= k; only valid while every such offset is enumerated,
  // i.e. for k <= reach^2 (larger |d| lie outside the enumerated cube in some direction).
  std::vector<double> box_bound(table_size + 1);
  double suffix = inf;
  for (long k = 3 * table_size; k >= 0; --k) {
    suffix = std::min(suffix, best_at[k]);
    if (k <= table_size) box_bound[k] = suffix;
  }
  for (long k = 0; k <= table_size; ++k)  // Far offsets (beyond the cube) are at least reach - 1/2 away.
    box_bound[k] = std::min(box_bound[k], reach - 0.5);
  distance_.resize(total);
  for (std::size_t i = 0; i < total; ++i) {
    const double k = grid[i];
    double d;
    if (!std::isfinite(k))
      d = std::numeric_limits<float>::max();
    else if (k <= static_cast<double>(table_size))
      d = box_bound[static_cast<long>(k + 0.5)] * cell_;
    else
      d = std::max(0.0, std::sqrt(k) - 0.5 * std::sqrt(3.0)) * cell_;
    // Round down so the stored float never exceeds the bound.
    float stored = static_cast<float>(d);
    if (static_cast<double>(stored) > d) stored = std::nextafter(stored, 0.0f);
    distance_[i] = stored;
  }
}

namespace {
// FCL's OcTreeShapeIntersectRecurse, visiting only: leaves that are occupied, under inner nodes that are
// not free, with the bounding boxes it computes on the way down.
void collect_leaves(const fcl::OcTree<double>& tree, const fcl::OcTree<double>::OcTreeNode* node,
                    const fcl::AABB<double>& bv, std::vector<fcl::AABB<double>>& out) {
  if (!tree.nodeHasChildren(node)) {
    if (tree.isNodeOccupied(node)) out.push_back(bv);
    return;
  }
  if (tree.isNodeFree(node)) return;
  for (unsigned i = 0; i < 8; ++i) {
    if (!tree.nodeChildExists(node, i)) continue;
    fcl::AABB<double> child_bv;
    fcl::computeChildBV(bv, i, child_bv);
    collect_leaves(tree, tree.getNodeChild(node, i), child_bv, out);
  }
}
}  // namespace

const LeafIndex* Scene::Impl::leaf_index() const {
  std::call_once(leaf_once_, [this] {
    if (!octree || !octree->getRoot()) return;
    auto index = std::make_unique<LeafIndex>();
    collect_leaves(*octree, octree->getRoot(), octree->getRootBV(), index->boxes);
    if (index->boxes.empty()) return;
    // One leaf per resolution cell is what the grid holds; a tree with larger (pruned) leaves keeps FCL's
    // traversal. Scenes built here never prune, so every leaf is resolution-sized.
    for (const auto& box : index->boxes)
      for (int a = 0; a < 3; ++a)
        if (std::abs((box.max_[a] - box.min_[a]) - settings.resolution_m) > 1e-9 * settings.resolution_m) return;
    index->cell = settings.resolution_m;
    index->inverse_cell = 1.0 / index->cell;
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
    for (const auto& box : index->boxes) {
      lo = lo.cwiseMin(box.center());
      hi = hi.cwiseMax(box.center());
    }
    // Cells centred on the leaf centres: cell k spans origin + [k, k + 1) * cell.
    index->origin = lo - Eigen::Vector3d::Constant(0.5 * index->cell);
    const Eigen::Vector3d span = (hi - index->origin) * index->inverse_cell;
    index->nx = static_cast<long>(std::floor(span.x())) + 1;
    index->ny = static_cast<long>(std::floor(span.y())) + 1;
    index->nz = static_cast<long>(std::floor(span.z())) + 1;
    // A scene spread far and wide (outliers) would need a huge grid: it keeps FCL's traversal instead.
    if (static_cast<double>(index->nx) * index->ny * index->nz > static_cast<double>(settings.distance_field_max_cells))
      return;
    index->grid.assign(static_cast<std::size_t>(index->nx * index->ny * index->nz), -1);
    // Each leaf's cell (by its centre) in the grid, and its block, counted for a counting sort by block.
    const long b = LeafIndex::kBlock;
    index->bnx = (index->nx + b - 1) / b;
    index->bny = (index->ny + b - 1) / b;
    index->bnz = (index->nz + b - 1) / b;
    std::vector<int> block_of(index->boxes.size());
    index->block_start.assign(static_cast<std::size_t>(index->bnx * index->bny * index->bnz) + 1, 0);
    for (std::size_t i = 0; i < index->boxes.size(); ++i) {
      const Eigen::Vector3d k = (index->boxes[i].center() - index->origin) * index->inverse_cell;
      const long x = static_cast<long>(std::floor(k.x())), y = static_cast<long>(std::floor(k.y())),
                 z = static_cast<long>(std::floor(k.z()));
      index->grid[(z * index->ny + y) * index->nx + x] = static_cast<int>(i);
      block_of[i] = static_cast<int>(((z / b) * index->bny + y / b) * index->bnx + x / b);
      ++index->block_start[block_of[i] + 1];
    }
    for (std::size_t k = 1; k < index->block_start.size(); ++k) index->block_start[k] += index->block_start[k - 1];
    index->block_leaves.assign(index->boxes.size(), -1);
    std::vector<int> fill(index->block_start.begin(), index->block_start.end() - 1);
    for (std::size_t i = 0; i < index->boxes.size(); ++i)  // leaf order within each block
      index->block_leaves[fill[block_of[i]]++] = static_cast<int>(i);
    leaf_index_ = std::move(index);
  });
  return leaf_index_.get();
}

std::shared_ptr<const DistanceField> Scene::Impl::shared_distance_field() const {
  std::call_once(field_once_, [this] {
    if (leaves.empty()) return;
    if (inherited_field)
      field_ = inherited_field;
    else
      field_ = std::make_shared<const DistanceField>(leaves, settings.resolution_m, settings.distance_field_margin_m,
                                                     settings.distance_field_max_cells);
  });
  return field_;
}

Scene::Scene(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Scene::~Scene() = default;

const PointMatrix& Scene::points() const { return impl_->points; }
const SceneSettings& Scene::settings() const { return impl_->settings; }
const std::shared_ptr<const fcl::OcTree<double>>& Scene::octree() const { return impl_->octree; }
std::size_t Scene::occupied_leaf_count() const { return impl_->leaves.size(); }

std::shared_ptr<const Scene> Scene::build(PointMatrix points, SceneSettings settings,
                                          std::shared_ptr<const DistanceField> inherited_field) {
  auto impl = std::make_unique<Impl>();
  impl->inherited_field = std::move(inherited_field);
  const double resolution = settings.resolution_m;
  if (settings.table_plane) {
    const Eigen::Vector4d& plane = *settings.table_plane;
    const double norm = plane.head<3>().norm();
    if (!plane.allFinite() || !(norm > 1e-9)) {
      std::ostringstream msg;
      msg << "table_plane: expected (nx, ny, nz, d) with a finite non-zero normal, got (" << plane.transpose() << ")";
      throw InvalidInput(msg.str());
    }
    settings.table_plane = plane / norm;  // Same half-space, unit normal.
    const Eigen::Vector4d unit = *settings.table_plane;
    // Solid where n.x + d <= 0, i.e. FCL's n.x <= -d.
    impl->table = std::make_shared<fcl::Halfspace<double>>(unit.head<3>(), -unit[3]);
  }
  if (points.rows() > 0) {
    auto tree = std::make_shared<octomap::OcTree>(resolution);
    for (Eigen::Index i = 0; i < points.rows(); ++i) {
      octomap::OcTreeKey key;
      if (!tree->coordToKeyChecked(points(i, 0), points(i, 1), points(i, 2), key)) {
        std::ostringstream msg;
        msg << "points: row " << i << " (" << points.row(i) << ") is outside the octree's range at resolution "
            << resolution << " m";
        throw InvalidInput(msg.str());
      }
      // One voxel per point (no ray casting): the scene is what the cloud touches.
      tree->updateNode(key, true, true);
    }
    tree->updateInnerOccupancy();
    for (auto it = tree->begin_leafs(), end = tree->end_leafs(); it != end; ++it) {
      if (!tree->isNodeOccupied(*it)) continue;
      const double size = it.getSize();
      const unsigned leaf_depth = it.getDepth();
      const octomap::OcTreeKey& key = it.getKey();
      Eigen::Vector3d centre(tree->keyToCoord(key[0], leaf_depth), tree->keyToCoord(key[1], leaf_depth),
                             tree->keyToCoord(key[2], leaf_depth));
      impl->leaves.emplace_back(centre - Eigen::Vector3d::Constant(0.5 * size), size);
    }
    impl->octomap_tree = tree;
    impl->octree = std::make_shared<fcl::OcTree<double>>(std::shared_ptr<const octomap::OcTree>(tree));
  }
  impl->points = std::move(points);
  impl->settings = settings;
  return std::shared_ptr<const Scene>(new Scene(std::move(impl)));
}

void SceneSettings::validate(const std::string& prefix) const {
  auto bad = [&](const char* field, double value, const char* want) {
    common::bad_setting(prefix, field, value, want);
  };
  if (!(resolution_m >= kMinResolutionM && resolution_m <= kMaxResolutionM))
    bad("resolution_m", resolution_m, "in [0.002, 0.1] m");
  if (!(distance_field_margin_m >= 0.0 && distance_field_margin_m <= 1.0))
    bad("distance_field_margin_m", distance_field_margin_m, "in [0, 1] m");
  if (distance_field_max_cells < 64)
    bad("distance_field_max_cells", static_cast<double>(distance_field_max_cells), "at least 64");
  if (table_plane && (!table_plane->allFinite() || table_plane->head<3>().norm() == 0.0))
    throw InvalidInput(prefix + "table_plane: must be finite with a non-zero normal");
}

std::shared_ptr<const Scene> Scene::from_points(const PointMatrix& points, const SceneSettings& settings) {
  settings.validate();
  for (Eigen::Index i = 0; i < points.rows(); ++i)
    for (int a = 0; a < 3; ++a)
      if (!std::isfinite(points(i, a))) {
        std::ostringstream msg;
        msg << "points: row " << i << " column " << a << " is " << points(i, a) << "; NaN and inf are not allowed";
        throw InvalidInput(msg.str());
      }
  if (points.rows() == 0 && !settings.table_plane)
    throw InvalidInput("points: the cloud is empty and no table_plane is given (empty scene)");
  return build(points, settings);
}

std::shared_ptr<const Scene> Scene::without_ball(const Eigen::Vector3d& center, double radius_m) const {
  if (!center.allFinite()) {
    std::ostringstream msg;
    msg << "center: must be finite, got (" << center.transpose() << ")";
    throw InvalidInput(msg.str());
  }
  if (!std::isfinite(radius_m) || radius_m < 0.0) {
    std::ostringstream msg;
    msg << "radius_m: must be finite and >= 0, got " << radius_m;
    throw InvalidInput(msg.str());
  }
  const PointMatrix& all = impl_->points;
  const double radius_squared = radius_m * radius_m;
  PointMatrix kept(all.rows(), 3);
  Eigen::Index count = 0;
  for (Eigen::Index i = 0; i < all.rows(); ++i)
    if ((all.row(i).transpose() - center).squaredNorm() > radius_squared) kept.row(count++) = all.row(i);
  kept.conservativeResize(count, 3);
  // May leave an empty cloud (everything was in the ball): that is a valid, empty scene here.
  // The parent's distance field is a valid lower bound for the carved scene: share it rather than
  // rebuilding one per grasp (the labeller carves a ball per grasp).
  return build(std::move(kept), impl_->settings, count < all.rows() ? impl_->shared_distance_field() : nullptr);
}

std::shared_ptr<const Scene> Scene::without_rows(const std::vector<bool>& remove) const {
  const PointMatrix& all = impl_->points;
  if (remove.size() != static_cast<std::size_t>(all.rows()))
    throw InvalidInput("remove: has " + std::to_string(remove.size()) + " entries for " + std::to_string(all.rows()) +
                       " points");
  PointMatrix kept(all.rows(), 3);
  Eigen::Index count = 0;
  for (Eigen::Index i = 0; i < all.rows(); ++i)
    if (!remove[i]) kept.row(count++) = all.row(i);
  kept.conservativeResize(count, 3);
  return build(std::move(kept), impl_->settings, count < all.rows() ? impl_->shared_distance_field() : nullptr);
}

const Scene::Impl& Scene::impl() const { return *impl_; }

}  // namespace mofeas::collision
