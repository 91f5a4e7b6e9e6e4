#include "perception/occupancy_map.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <octomap/OcTree.h>

namespace craneassist::perception {

struct OccupancyMap::Tree {
  explicit Tree(double resolution) : octree(resolution) {}
  octomap::OcTree octree;
};

OccupancyMap::OccupancyMap(const PerceptionConfig& config, const GridSpec& grid, const ReachRegion& reach)
    : tree_(std::make_unique<Tree>(config.resolution)), config_(config), grid_(grid), reach_(reach),
      cells_(static_cast<std::size_t>(grid.cellCount())) {
  octomap::OcTree& t = tree_->octree;
  t.setProbHit(config.prob_hit);
  t.setProbMiss(config.prob_miss);
  t.setClampingThresMin(config.clamp_min);
  t.setClampingThresMax(config.clamp_max);
  t.enableChangeDetection(true);
  // A cell without a node after k misses holds k * log-odds(miss), clamped below; it
  // reaches the clamp after this many.
  miss_log_odds_ = static_cast<float>(std::log(config.prob_miss / (1.0 - config.prob_miss)));
  for (float lo = 0; lo > t.getClampingThresMinLog() && misses_to_clamp_ < kHasNode - 1; ++misses_to_clamp_)
    lo = std::max(lo + miss_log_odds_, t.getClampingThresMinLog());
  const auto n = static_cast<std::size_t>(grid.cellCount());
  if (config.unknown_policy != UnknownPolicy::kFree) {
    in_reach_.assign(n, 0);
    for (std::int64_t i = 0; i < grid.cellCount(); ++i) in_reach_[i] = inReachGeometric(i) ? 1 : 0;
  }
  if (config.unknown_policy == UnknownPolicy::kOccupiedWithinReach) {
    for (std::int64_t i = 0; i < grid.cellCount(); ++i) cells_[i].obstacle = in_reach_[i];
  }
  if (config.unknown_policy == UnknownPolicy::kNotKnownFree) {
    tracks_known_free_ = true;
    for (std::int64_t i = 0; i < grid.cellCount(); ++i) cells_[i].unobserved = in_reach_[i];
    swept_until_.assign(n, -std::numeric_limits<float>::infinity());
    unobserved_changes_.reserve(1 << 16);
  }
  changes_.reserve(1 << 16);
  newly_seen_.reserve(1 << 16);
  ray_cells_.reserve(static_cast<std::size_t>(grid.size.sum()) + 3);  // a walk crosses at most this many cells
}

OccupancyMap::~OccupancyMap() = default;

bool OccupancyMap::inReachGeometric(std::int64_t index) const {
  const Eigen::Vector3d c = grid_.centerOf(grid_.cellAt(index));
  const double radius = c.head<2>().norm();
  if (radius <= reach_.column_radius && c.z() <= reach_.column_top_z) return false;  // the crane's own column
  return radius <= reach_.radius && c.z() <= reach_.z_max;
}

std::vector<std::int64_t> OccupancyMap::initialUnobserved() const {
  std::vector<std::int64_t> out;
  for (std::int64_t i = 0; i < static_cast<std::int64_t>(cells_.size()); ++i) {
    if (cells_[i].unobserved) out.push_back(i);
  }
  return out;
}

std::size_t OccupancyMap::sweptCount() const {
  std::size_t n = 0;
  for (const float t : swept_until_) n += t > now_ ? 1 : 0;
  return n;
}

// The one rule: unobserved = in reach and neither observed nor swept. (Not known free is
// that or occupied; occupancy never enters here, so a surface flickering between hit and
// miss changes nothing in the unobserved field.)
void OccupancyMap::reevaluate(std::int64_t index) {
  const bool swept = swept_until_[index] > now_;
  const bool unobserved = in_reach_[index] != 0 && cells_[index].seen == 0 && !swept;
  if (unobserved != (cells_[index].unobserved != 0)) {
    cells_[index].unobserved = unobserved ? 1 : 0;
    unobserved_changes_.push_back({index, unobserved});
  }
}

void OccupancyMap::expireSweeps() {
  const auto later = [](const auto& a, const auto& b) { return a.first > b.first; };
  while (!expiry_heap_.empty() && expiry_heap_.front().first <= now_) {
    std::pop_heap(expiry_heap_.begin(), expiry_heap_.end(), later);
    const std::int64_t index = expiry_heap_.back().second;
    expiry_heap_.pop_back();
    if (swept_until_[index] > now_) {  // swept again since: wait for the new time
      expiry_heap_.emplace_back(swept_until_[index], index);
      std::push_heap(expiry_heap_.begin(), expiry_heap_.end(), later);
      continue;
    }
    reevaluate(index);
  }
}

void OccupancyMap::sweep(const std::vector<SweptSphere>& crane) {
  const auto later = [](const auto& a, const auto& b) { return a.first > b.first; };
  const auto until = static_cast<float>(now_ + config_.swept_free_s);
  std::size_t granted_unobserved = 0;
  for (const SweptSphere& sphere : crane) {
    const Eigen::Vector3d r = Eigen::Vector3d::Constant(sphere.radius);
    const Eigen::Vector3i lo = grid_.cellOf(sphere.center - r).cwiseMax(0);
    const Eigen::Vector3i hi = grid_.cellOf(sphere.center + r).cwiseMin(grid_.size - Eigen::Vector3i::Ones());
    const double r2 = sphere.radius * sphere.radius;
    const double g = std::min(sphere.grant_radius, sphere.radius);
    const double g2 = g > 0 ? g * g : -1.0;
    for (int z = lo.z(); z <= hi.z(); ++z) {
      for (int y = lo.y(); y <= hi.y(); ++y) {
        for (int x = lo.x(); x <= hi.x(); ++x) {
          const Eigen::Vector3i cell(x, y, z);
          const double d2 = (grid_.centerOf(cell) - sphere.center).squaredNorm();
          if (d2 > r2) continue;
          const std::int64_t index = grid_.index(cell);
          const bool pending = swept_until_[index] > now_;
          // Beyond the grant radius only what is known free already is kept so.
          if (!pending && d2 > g2 && cells_[index].seen == 0) continue;
          if (!pending && cells_[index].unobserved != 0) ++granted_unobserved;
          swept_until_[index] = until;
          if (!pending) {
            expiry_heap_.emplace_back(until, index);
            std::push_heap(expiry_heap_.begin(), expiry_heap_.end(), later);
            reevaluate(index);
          }
        }
      }
    }
  }
  if (crane.empty()) return;
  (swept_before_ ? unvouched_grants_ : first_sweep_grants_) += granted_unobserved;
  swept_before_ = true;
}

std::vector<std::int64_t> OccupancyMap::initialObstacles() const {
  std::vector<std::int64_t> out;
  for (std::int64_t i = 0; i < grid_.cellCount(); ++i) {
    if (cells_[i].obstacle) out.push_back(i);
  }
  return out;
}

void OccupancyMap::traceFree(const Eigen::Vector3d& from, const Eigen::Vector3d& to, bool skip_first) {
  // Clip the segment from -> to (endpoint towards the sensor) to the grid's box.
  const Eigen::Vector3d lo = grid_.min_corner;
  const Eigen::Vector3d hi = grid_.min_corner + grid_.resolution * grid_.size.cast<double>();
  const Eigen::Vector3d d = to - from;
  double t0 = 0, t1 = 1;
  for (int a = 0; a < 3; ++a) {
    if (std::abs(d[a]) < 1e-12) {
      if (from[a] < lo[a] || from[a] >= hi[a]) return;
      continue;
    }
    double ta = (lo[a] - from[a]) / d[a], tb = (hi[a] - from[a]) / d[a];
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
  }
  if (t0 >= t1) return;
  const bool clipped_start = t0 > 0;
  const double eps = 1e-9;
  const Eigen::Vector3d start = from + d * (t0 + eps);
  const Eigen::Vector3d end = from + d * (t1 - eps);
  if (!(d.norm() > 0)) return;
  // Amanatides-Woo walk over the grid cells from `start` to `end`. Each axis takes exactly
  // as many steps as the two end cells lie apart on it (an axis whose steps are used up
  // drops out), so the walk never leaves the grid whatever the rounding, and the loop runs
  // a known number of times. The axis of each step is chosen without branches: which one
  // comes next is data, and a mispredicted branch per cell used to cost more than the rest
  // of the step.
  const Eigen::Vector3i top = grid_.size - Eigen::Vector3i::Ones();
  const Eigen::Vector3i first = grid_.cellOf(start).cwiseMax(0).cwiseMin(top);
  const Eigen::Vector3i last = grid_.cellOf(end).cwiseMax(0).cwiseMin(top);
  const Eigen::Vector3d dir = d / d.norm();
  const double res = grid_.resolution;
  constexpr double kNever = std::numeric_limits<double>::infinity();
  const std::int64_t stride[3] = {1, grid_.size.x(), std::int64_t{grid_.size.x()} * grid_.size.y()};
  double t_next[3], t_delta[3];
  std::int64_t index_step[3];
  int remaining[3];
  for (int a = 0; a < 3; ++a) {
    remaining[a] = std::abs(last[a] - first[a]);
    const int step = last[a] >= first[a] ? 1 : -1;
    index_step[a] = step * stride[a];
    if (remaining[a] == 0 || dir[a] == 0) {
      remaining[a] = 0;
      t_next[a] = t_delta[a] = kNever;
      continue;
    }
    const double boundary = lo[a] + (first[a] + (step > 0 ? 1 : 0)) * res;
    t_next[a] = std::max(0.0, (boundary - start[a]) / dir[a]);
    t_delta[a] = res / std::abs(dir[a]);
  }
  const int steps = remaining[0] + remaining[1] + remaining[2];
  // The walk first lists the ray's cells, prefetching each record as its index is known,
  // then visits them: the records of a long ray lie far apart in memory, and this way
  // their cache misses overlap instead of following one another.
  ray_cells_.resize(static_cast<std::size_t>(steps) + 1);
  std::int64_t* out = ray_cells_.data();
  const CellRecord* records = cells_.data();
  std::int64_t index = grid_.index(first);
  double tx = t_next[0], ty = t_next[1], tz = t_next[2];
  int nx = remaining[0], ny = remaining[1], nz = remaining[2];
  out[0] = index;
  __builtin_prefetch(records + index, 1);
  for (int k = 1; k <= steps; ++k) {
    const bool x = tx <= ty && tx <= tz;
    const bool y = !x && ty <= tz;
    const bool z = !x && !y;
    index += (x ? index_step[0] : 0) + (y ? index_step[1] : 0) + (z ? index_step[2] : 0);
    nx -= x;
    ny -= y;
    nz -= z;
    tx = nx == 0 ? kNever : tx + (x ? t_delta[0] : 0.0);
    ty = ny == 0 ? kNever : ty + (y ? t_delta[1] : 0.0);
    tz = nz == 0 ? kNever : tz + (z ? t_delta[2] : 0.0);
    out[k] = index;
    __builtin_prefetch(records + index, 1);
  }
  const bool skip = !clipped_start && skip_first;  // the endpoint's own cell
  for (int k = skip ? 1 : 0; k <= steps; ++k) {
    const std::int64_t i = out[k];
    CellRecord& record = cells_[i];
    if (record.free_stamp == scan_) continue;  // each cell once per scan
    record.free_stamp = scan_;
    if (record.hit_stamp != scan_) update(i, false);  // a cell hit in this scan counts as hit
  }
}

void OccupancyMap::update(std::int64_t index, bool hit) {
  CellRecord& cell = cells_[index];
  std::uint8_t& seen = cell.seen;
  if (!(seen & kHasNode)) {
    if (!hit) {  // crossed only: counted here, no node
      if (seen == 0) newly_seen_.push_back(index);
      if (seen < misses_to_clamp_) ++seen;
      return;
    }
    // The first hit: the node starts from the misses so far, as if it had held them.
    if (seen == 0) newly_seen_.push_back(index);
  }
  if (cell.clamped == (hit ? 2 : 1)) return;  // saturated: the update would change nothing
  octomap::OcTree& t = tree_->octree;
  const Eigen::Vector3d c = grid_.centerOf(grid_.cellAt(index));
  const octomap::OcTreeKey key = t.coordToKey(c.x(), c.y(), c.z());
  float delta = hit ? t.getProbHitLog() : t.getProbMissLog();
  if (!(seen & kHasNode)) {
    const float held = std::max(seen * miss_log_odds_, t.getClampingThresMinLog());
    delta += held;
    seen = kHasNode;
  }
  const octomap::OcTreeNode* node = t.updateNode(key, delta, /*lazy_eval=*/false);
  const float log_odds = node->getLogOdds();
  cell.clamped = log_odds <= t.getClampingThresMinLog() ? 1 : log_odds >= t.getClampingThresMaxLog() ? 2 : 0;
}

const std::vector<OccupancyChange>& OccupancyMap::insert(const PointCloud& cloud, const std::vector<SweptSphere>& crane,
                                                         double now) {
  return insert(std::span<const PointCloud>(&cloud, 1), crane, now);
}

const std::vector<OccupancyChange>& OccupancyMap::insert(std::span<const PointCloud> clouds,
                                                         const std::vector<SweptSphere>& crane, double now) {
  changes_.clear();
  unobserved_changes_.clear();
  if (tracksKnownFree()) {
    now_ = std::max(now_, now);
    expireSweeps();
    sweep(crane);
  }
  hit_cells_.clear();
  newly_seen_.clear();
  if (++scan_ == 0) {  // the stamps wrapped (after 2^16 scans, 109 min at 10 Hz): start them afresh
    for (CellRecord& c : cells_) c.free_stamp = c.hit_stamp = 0;
    scan_ = 1;
  }
  // Hits first, so that their cells are not freed by rays crossing them.
  for (const PointCloud& cloud : clouds) {
    const Eigen::Vector3d origin = cloud.origin;
    for (const Eigen::Vector3f& pf : cloud.points) {
      const Eigen::Vector3d p = pf.cast<double>();
      if ((p - origin).norm() > config_.max_range) continue;
      const Eigen::Vector3i cell = grid_.cellOf(p);
      if (!grid_.contains(cell)) continue;
      const std::int64_t index = grid_.index(cell);
      if (cells_[index].hit_stamp != scan_) {
        cells_[index].hit_stamp = scan_;
        hit_cells_.push_back(index);
      }
    }
  }
  for (const PointCloud& cloud : clouds) {
    const Eigen::Vector3d origin = cloud.origin;
    for (const Eigen::Vector3f& pf : cloud.points) {
      Eigen::Vector3d p = pf.cast<double>();
      const double range = (p - origin).norm();
      const bool beyond = range > config_.max_range;
      if (beyond) p = origin + (p - origin) * (config_.max_range / range);
      traceFree(p, origin, /*skip_first=*/!beyond);
    }
    for (const Eigen::Vector3f& pf : cloud.free_ends) {
      Eigen::Vector3d p = pf.cast<double>();
      const double range = (p - origin).norm();
      if (range > config_.max_range) p = origin + (p - origin) * (config_.max_range / range);
      traceFree(p, origin, /*skip_first=*/false);
    }
  }
  octomap::OcTree& t = tree_->octree;
  for (std::int64_t index : hit_cells_) update(index, true);

  // Cells observed for the first time: under kOccupiedWithinReach they stop being
  // obstacles (those hit are corrected by the change detection below).
  const bool unknown_is_obstacle = config_.unknown_policy == UnknownPolicy::kOccupiedWithinReach;
  for (std::int64_t index : newly_seen_) {
    if (tracksKnownFree()) reevaluate(index);
    if (cells_[index].seen & kHasNode) continue;  // hit: the change detection has it
    if (unknown_is_obstacle && cells_[index].obstacle) {
      cells_[index].obstacle = 0;
      changes_.push_back({index, false});
    }
  }
  // Cells with a node whose occupancy changed, or that got their node in this scan.
  for (auto it = t.changedKeysBegin(); it != t.changedKeysEnd(); ++it) {
    const octomap::point3d c = t.keyToCoord(it->first);
    const Eigen::Vector3i cell = grid_.cellOf(Eigen::Vector3d(c.x(), c.y(), c.z()));
    if (!grid_.contains(cell)) continue;
    const std::int64_t index = grid_.index(cell);
    const octomap::OcTreeNode* node = t.search(it->first);
    const bool obstacle = node ? t.isNodeOccupied(node) : unknown_is_obstacle && in_reach_[index] && !cells_[index].seen;
    if (obstacle != (cells_[index].obstacle != 0)) {
      cells_[index].obstacle = obstacle ? 1 : 0;
      changes_.push_back({index, obstacle});
    }
  }
  t.resetChangeDetection();
  return changes_;
}

CellState OccupancyMap::state(const Eigen::Vector3d& p) const {
  const octomap::OcTreeNode* node = tree_->octree.search(p.x(), p.y(), p.z());
  if (!node) {
    const Eigen::Vector3i cell = grid_.cellOf(p);
    return grid_.contains(cell) && cells_[grid_.index(cell)].seen ? CellState::kFree : CellState::kUnknown;
  }
  return tree_->octree.isNodeOccupied(node) ? CellState::kOccupied : CellState::kFree;
}

std::size_t OccupancyMap::obstacleCount() const {
  std::size_t n = 0;
  for (const CellRecord& c : cells_) n += c.obstacle;
  return n;
}

std::size_t OccupancyMap::leafCount() const { return tree_->octree.getNumLeafNodes(); }

double OccupancyMap::memoryMegabytes() const {
  return (static_cast<double>(tree_->octree.memoryUsage()) + static_cast<double>(cells_.size() * sizeof(CellRecord))) /
         (1 << 20);
}

}  // namespace craneassist::perception
