#include "perception/distance_field.hpp"

#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace craneassist::perception {
namespace {

struct Offset {
  int dx, dy, dz;
};

#if CA_NB == 24
// The 24-neighbourhood of FIESTA: 6 faces, 12 edges and the 6 two-step face moves; the
// 8 corners are left out. Why: the propagation hands a voxel only the obstacles its
// neighbours know, and its error comes from Voronoi boundaries that a wave cannot cross
// in one step. The two-step moves let a wave jump over a one-voxel-wide region owned by
// another obstacle (the typical trap near thin walls and between two close obstacles);
// a corner move is two steps (face + edge) of the same wave anyway. Measured on the test
// scenes, 24 is more accurate than 26 at a similar cost (see the accuracy test).
constexpr std::array<Offset, 24> kNeighbours = {{
    {1, 0, 0},  {-1, 0, 0},  {0, 1, 0},  {0, -1, 0},  {0, 0, 1},  {0, 0, -1},
    {1, 1, 0},  {1, -1, 0},  {-1, 1, 0}, {-1, -1, 0}, {1, 0, 1},  {1, 0, -1},
    {-1, 0, 1}, {-1, 0, -1}, {0, 1, 1},  {0, 1, -1},  {0, -1, 1}, {0, -1, -1},
    {2, 0, 0},  {-2, 0, 0},  {0, 2, 0},  {0, -2, 0},  {0, 0, 2},  {0, 0, -2},
}};
constexpr int kReach = 2;  // largest |offset| on one axis
#elif CA_NB == 32
constexpr std::array<Offset, 32> kNeighbours = {{
    {2, 0, 0},  {-2, 0, 0},  {0, 2, 0},  {0, -2, 0},  {0, 0, 2},  {0, 0, -2},
    {1, 0, 0},  {-1, 0, 0},  {0, 1, 0},  {0, -1, 0},  {0, 0, 1},  {0, 0, -1},
    {1, 1, 0},  {1, -1, 0},  {-1, 1, 0}, {-1, -1, 0}, {1, 0, 1},  {1, 0, -1},
    {-1, 0, 1}, {-1, 0, -1}, {0, 1, 1},  {0, 1, -1},  {0, -1, 1}, {0, -1, -1},
    {1, 1, 1},  {1, 1, -1},  {1, -1, 1}, {1, -1, -1}, {-1, 1, 1}, {-1, 1, -1},
    {-1, -1, 1}, {-1, -1, -1},
}};
constexpr int kReach = 2;
#else
constexpr std::array<Offset, 26> kNeighbours = {{
    {1, 0, 0},  {-1, 0, 0},  {0, 1, 0},  {0, -1, 0},  {0, 0, 1},  {0, 0, -1},
    {1, 1, 0},  {1, -1, 0},  {-1, 1, 0}, {-1, -1, 0}, {1, 0, 1},  {1, 0, -1},
    {-1, 0, 1}, {-1, 0, -1}, {0, 1, 1},  {0, 1, -1},  {0, -1, 1}, {0, -1, -1},
    {1, 1, 1},  {1, 1, -1},  {1, -1, 1}, {1, -1, -1}, {-1, 1, 1}, {-1, 1, -1},
    {-1, -1, 1}, {-1, -1, -1},
}};
constexpr int kReach = 1;
#endif
static_assert(kNeighbours.size() == DistanceField::kNeighbourCount);

constexpr int32_t kNone = -1;
constexpr int kFar = std::numeric_limits<int>::max();
constexpr double kMaxReachCells = 1024;

}  // namespace

DistanceField::DistanceField(const GridSpec& grid, double max_distance) : grid_(grid) {
  if (!grid.valid())
    throw std::invalid_argument(
        "DistanceField: grid needs resolution > 0, size > 0 and fewer than 2^31 cells");
  if (!(max_distance > 0) || !std::isfinite(max_distance))
    throw std::invalid_argument("DistanceField: max_distance must be > 0");
  const double reach_cells = max_distance / grid.resolution;
  if (reach_cells > kMaxReachCells)
    throw std::invalid_argument("DistanceField: max_distance is more than 1024 cells");
  max_distance_f_ = static_cast<float>(max_distance);
  max_distance_ = max_distance_f_;
  sx_ = static_cast<uint32_t>(grid.size.x());
  sy_ = static_cast<uint32_t>(grid.size.y());
  sz_ = static_cast<uint32_t>(grid.size.z());

  // Squared distances in cells are integers, so "within reach" and every comparison of
  // candidates are exact. The slack keeps 0.3 m / 0.1 m at 9 despite rounding.
  max_d2_ = static_cast<int>(std::floor(reach_cells * reach_cells + 1e-9));
  distance_of_d2_.resize(static_cast<size_t>(max_d2_) + 1);
  for (int d2 = 0; d2 <= max_d2_; ++d2)
    distance_of_d2_[d2] = std::min(
        static_cast<float>(std::sqrt(static_cast<double>(d2)) * grid.resolution), max_distance_f_);
  // relaxNeighbours compares these floats instead of squared distances; that is exact
  // because the table is strictly increasing up to the reach limit (checked here).
  for (int d2 = 0; d2 + 1 < max_d2_; ++d2)
    if (!(distance_of_d2_[d2] < distance_of_d2_[d2 + 1]))
      throw std::invalid_argument("DistanceField: distance table not strictly increasing");

  for (size_t k = 0; k < kNeighbours.size(); ++k) {
    const Offset& o = kNeighbours[k];
    neighbour_delta_[k] = static_cast<int32_t>(o.dx + grid.size.x() * (o.dy + grid.size.y() * o.dz));
  }

  const size_t n = static_cast<size_t>(grid.cellCount());
  closest_.assign(n, kNone);
  distance_.assign(n, max_distance_f_);
  list_head_.assign(n, kNone);
  list_prev_.assign(n, kNone);
  list_next_.assign(n, kNone);
  flags_.assign(n, 0);
  queue_.resize(n);  // kQueued bounds the ring's content by the cell count
  changes_.reserve(4096);
  insert_queue_.reserve(4096);
  delete_queue_.reserve(4096);
}

bool DistanceField::interior(const Cell& c) const {
  return c.x >= kReach && c.y >= kReach && c.z >= kReach &&
         c.x < static_cast<int>(sx_) - kReach && c.y < static_cast<int>(sy_) - kReach &&
         c.z < static_cast<int>(sz_) - kReach;
}

void DistanceField::setOccupied(const Eigen::Vector3i& cell, bool occupied) {
  if (!grid_.contains(cell)) return;
  setOccupiedIndex(grid_.index(cell), occupied);
}

void DistanceField::setOccupiedIndex(int64_t index, bool occupied) {
  uint8_t& f = flags_[index];
  f = occupied ? (f | kWanted) : (f & ~kWanted);
  if (!(f & kPending)) {
    f |= kPending;
    changes_.push_back(static_cast<int32_t>(index));
  }
}

// Invariant kept by link/unlink: v is on list_head_[o]'s list iff closest_[v] == o, and
// then distance_[v] is the distance of its cell centre to o's.
void DistanceField::link(int32_t v, int32_t obstacle, int d2) {
  closest_[v] = obstacle;
  distance_[v] = distance_of_d2_[d2];
  const int32_t first = list_head_[obstacle];
  list_prev_[v] = kNone;
  list_next_[v] = first;
  if (first != kNone) list_prev_[first] = v;
  list_head_[obstacle] = v;
}

void DistanceField::unlink(int32_t v) {
  const int32_t obstacle = closest_[v];
  if (obstacle == kNone) return;
  const int32_t prev = list_prev_[v], next = list_next_[v];
  if (prev != kNone) list_next_[prev] = next; else list_head_[obstacle] = next;
  if (next != kNone) list_prev_[next] = prev;
  list_prev_[v] = list_next_[v] = kNone;
  closest_[v] = kNone;
  distance_[v] = max_distance_f_;
}

void DistanceField::push(int32_t v) {
  if (flags_[v] & kQueued) return;
  flags_[v] |= kQueued;
  int64_t tail = queue_head_ + queue_size_;
  if (tail >= static_cast<int64_t>(queue_.size())) tail -= static_cast<int64_t>(queue_.size());
  queue_[tail] = v;
  ++queue_size_;
}

// The nearest obstacle among `current` (at squared distance best_d2, kFar if none) and
// the still occupied closest obstacles of v's neighbours, within reach. On return
// best_d2 holds the winner's squared distance in cells.
int32_t DistanceField::bestNeighbourObstacle(int32_t v, const Cell& c, int32_t current,
                                             int& best_d2) const {
  int32_t best = current;
  int32_t last_seen = kNone;  // neighbours mostly share one obstacle: test it once
  const bool inside = interior(c);
  for (size_t k = 0; k < kNeighbours.size(); ++k) {
    const Offset& o = kNeighbours[k];
    if (!inside && !inGrid(c.x + o.dx, c.y + o.dy, c.z + o.dz)) continue;
    const int32_t candidate = closest_[v + neighbour_delta_[k]];
    if (candidate == kNone || candidate == best || candidate == last_seen) continue;
    last_seen = candidate;
    if (!(flags_[candidate] & kOccupied)) continue;  // deleted, its list not yet cleared
    const int d2 = squaredDistance(c, decode(candidate));
    if (d2 < best_d2 && d2 <= max_d2_) {
      best = candidate;
      best_d2 = d2;
    }
  }
  return best;
}

// Offers v's closest obstacle to each neighbour; a neighbour that gets nearer (or gets
// its first obstacle) is relinked and queued.
void DistanceField::relaxNeighbours(int32_t v, const Cell& c) {
  const int32_t obstacle = closest_[v];
  const Cell oc = decode(obstacle);
  const bool inside = interior(c);
  for (size_t k = 0; k < kNeighbours.size(); ++k) {
    const Offset& o = kNeighbours[k];
    const Cell nc{c.x + o.dx, c.y + o.dy, c.z + o.dz};
    if (!inside && !inGrid(nc.x, nc.y, nc.z)) continue;
    const int d2 = squaredDistance(nc, oc);
    if (d2 > max_d2_) continue;
    const int32_t n = v + neighbour_delta_[k];
    const int32_t held = closest_[n];
    if (held == obstacle) continue;
    // Strictly nearer only: the table is strictly increasing, so this is d2 < d2(held).
    if (held != kNone && !(distance_of_d2_[d2] < distance_[n])) continue;
    unlink(n);
    link(n, obstacle, d2);
    push(n);
  }
}

DistanceFieldUpdate DistanceField::update() {
  const auto start = std::chrono::steady_clock::now();
  DistanceFieldUpdate result;

  // Resolve the requests: only cells whose last request differs from the field's state
  // are real changes.
  insert_queue_.clear();
  delete_queue_.clear();
  for (const int32_t v : changes_) {
    uint8_t& f = flags_[v];
    f &= ~kPending;
    const bool wanted = f & kWanted, occupied = f & kOccupied;
    if (wanted && !occupied) insert_queue_.push_back(v);
    if (!wanted && occupied) delete_queue_.push_back(v);
  }
  changes_.clear();
  result.inserted = static_cast<int>(insert_queue_.size());
  result.deleted = static_cast<int>(delete_queue_.size());

  // (1) A new obstacle is its own closest obstacle, at distance 0.
  for (const int32_t v : insert_queue_) {
    flags_[v] |= kOccupied;
    unlink(v);
    link(v, v, 0);
    push(v);
  }

  // (2) Every voxel closest to a deleted obstacle starts over from the best obstacle its
  // neighbours still know. All deleted cells are marked free first so that none of them
  // is offered as a candidate while the lists are worked through.
  for (const int32_t o : delete_queue_) flags_[o] &= ~kOccupied;
  for (const int32_t o : delete_queue_) {
    int32_t v = list_head_[o];
    list_head_[o] = kNone;  // the whole list is detached at once
    while (v != kNone) {
      const int32_t next = list_next_[v];
      list_prev_[v] = list_next_[v] = kNone;
      closest_[v] = kNone;
      distance_[v] = max_distance_f_;
      int d2 = kFar;
      const int32_t best = bestNeighbourObstacle(v, decode(v), kNone, d2);
      if (best != kNone) link(v, best, d2);
      push(v);  // queued even without an obstacle: it may patch from a neighbour later
      ++result.voxels_touched;
      v = next;
    }
  }

  // (3) Breadth-first waves. From here on every closest obstacle is occupied.
  const int64_t capacity = static_cast<int64_t>(queue_.size());
  while (queue_size_ > 0) {
    const int32_t v = queue_[queue_head_];
    if (++queue_head_ == capacity) queue_head_ = 0;
    --queue_size_;
    flags_[v] &= ~kQueued;
    ++result.voxels_touched;

    const Cell c = decode(v);
    const int32_t current = closest_[v];
    if (current != v) {
      // Patch: a neighbour may know a nearer obstacle than v (after deletions, or where
      // waves of two obstacles met). Adopt it and queue v again to spread it.
      int d2 = current == kNone ? kFar : squaredDistance(c, decode(current));
      const int32_t better = bestNeighbourObstacle(v, c, current, d2);
      if (better != current) {
        unlink(v);
        link(v, better, d2);
        push(v);
        continue;
      }
      if (current == kNone) continue;  // stale: nothing to spread (yet)
    }
    relaxNeighbours(v, c);
  }
  queue_head_ = 0;

  result.update_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return result;
}

double DistanceField::bytesPerVoxel() const {
  const double bytes =
      closest_.capacity() * sizeof(int32_t) + distance_.capacity() * sizeof(float) +
      list_head_.capacity() * sizeof(int32_t) + list_prev_.capacity() * sizeof(int32_t) +
      list_next_.capacity() * sizeof(int32_t) + flags_.capacity() * sizeof(uint8_t) +
      queue_.capacity() * sizeof(int32_t) +
      (changes_.capacity() + insert_queue_.capacity() + delete_queue_.capacity()) *
          sizeof(int32_t) +
      distance_of_d2_.capacity() * sizeof(float) + sizeof(*this);
  return bytes / static_cast<double>(grid_.cellCount());
}

bool DistanceField::checkInvariants(std::string* problem) const {
  auto fail = [&](int64_t v, const std::string& what) {
    if (problem) *problem = "voxel " + std::to_string(v) + ": " + what;
    return false;
  };
  const int64_t n = grid_.cellCount();
  if (queue_size_ != 0) return fail(-1, "wave queue not empty");
  int64_t linked = 0;
  for (int64_t v = 0; v < n; ++v) {
    const int32_t o = closest_[v];
    if (flags_[v] & kQueued) return fail(v, "still marked queued");
    if (occupied(v) && o != v) return fail(v, "occupied but not its own closest obstacle");
    if (!occupied(v) && list_head_[v] != kNone) return fail(v, "free voxel heads a list");
    if (o == kNone) {
      if (distance_[v] != max_distance_f_) return fail(v, "no obstacle but distance below max");
      if (list_prev_[v] != kNone || list_next_[v] != kNone) return fail(v, "unlinked but has links");
      continue;
    }
    ++linked;
    if (o < 0 || o >= n) return fail(v, "closest obstacle out of the grid");
    if (!occupied(o)) return fail(v, "closest obstacle " + std::to_string(o) + " is free");
    const int d2 = squaredDistance(decode(static_cast<int32_t>(v)), decode(o));
    if (d2 > max_d2_) return fail(v, "closest obstacle beyond max distance");
    if (distance_[v] != distance_of_d2_[d2]) return fail(v, "distance does not match closest obstacle");
  }
  // Walk every list: each voxel on obstacle o's list has closest_ == o, links agree,
  // and together the lists hold exactly the voxels that have a closest obstacle.
  int64_t listed = 0;
  for (int64_t o = 0; o < n; ++o) {
    int32_t prev = kNone;
    for (int32_t v = list_head_[o]; v != kNone; prev = v, v = list_next_[v]) {
      if (v < 0 || v >= n) return fail(o, "list holds an index out of the grid");
      if (closest_[v] != o) return fail(v, "on the list of " + std::to_string(o) + " but closest is " + std::to_string(closest_[v]));
      if (list_prev_[v] != prev) return fail(v, "prev link disagrees with the list order");
      if (++listed > linked) return fail(o, "lists hold more voxels than have an obstacle (cycle?)");
    }
  }
  if (listed != linked) return fail(-1, "some voxels with a closest obstacle are on no list");
  if (problem) problem->clear();
  return true;
}

}  // namespace craneassist::perception
