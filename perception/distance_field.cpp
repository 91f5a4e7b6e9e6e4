#include "perception/distance_field.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace craneassist::perception {
namespace {

// The neighbourhood is the 26 voxels of the 3x3x3 block (6 faces, 12 edges, 8 corners).
// Why not FIESTA's default 24 (faces, edges and the 6 two-step face moves, no corners):
// a voxel only ever learns obstacles its neighbours know, and without corner moves a
// voxel whose nearest obstacle sits diagonally at (1,1,1) can be cut off from it when its
// face and edge neighbours are equidistant to other obstacles (ties are not taken over).
// It then keeps sqrt(5) instead of sqrt(3) cells, an error of 0.504 voxel, which broke
// the 0.5-voxel bound in the random-scene tests (about 1 voxel in 60,000 in dense
// clutter). With the corners the same tests matched the exact transform everywhere, for
// 5-25 % more time per update than 24 on the 200 x 200 x 80 benchmark.
constexpr int32_t kNone = -1;
constexpr int kFar = std::numeric_limits<int>::max();
constexpr double kMaxReachCells = 1024;
// How many queue entries ahead the neighbourhood of a voxel is prefetched.
constexpr int64_t kPrefetchAhead = 16;

}  // namespace

DistanceField::Divisor::Divisor(uint32_t divisor) {
  int l = 0;
  while ((uint64_t{1} << l) < divisor) ++l;
  shift = 31 + l;
  m = ((uint64_t{1} << shift) / divisor) + 1;
}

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
  div_x_ = Divisor(sx_);
  div_y_ = Divisor(sy_);

  // Squared distances in cells are integers, so "within reach" is exact. The slack keeps
  // 0.3 m / 0.1 m at 9 despite 2.9999999999999996.
  max_d2_ = static_cast<int>(std::floor(reach_cells * reach_cells + 1e-9));
  distance_of_d2_.resize(static_cast<size_t>(max_d2_) + 1);
  for (int d2 = 0; d2 <= max_d2_; ++d2)
    distance_of_d2_[d2] = std::min(
        static_cast<float>(std::sqrt(static_cast<double>(d2)) * grid.resolution), max_distance_f_);
  // Candidates are compared on these floats; that equals comparing squared distances
  // because the table is strictly increasing below the reach limit (checked here).
  for (int d2 = 0; d2 + 1 < max_d2_; ++d2)
    if (!(distance_of_d2_[d2] < distance_of_d2_[d2 + 1]))
      throw std::invalid_argument("DistanceField: distance table not strictly increasing");

  plane_ = static_cast<int32_t>(sx_ * sy_);

  const size_t n = static_cast<size_t>(grid.cellCount());
  node_.assign(n, Node{kNone, kNoD2});
  distance_.assign(n, max_distance_f_);
  list_head_.assign(n, kNone);
  links_.assign(n, Links{kNone, kNone});
  queue_.resize(n);  // kQueued keeps every voxel in the ring at most once
  changes_.reserve(4096);
  insert_queue_.reserve(4096);
  delete_queue_.reserve(4096);
}

void DistanceField::setOccupied(const Eigen::Vector3i& cell, bool occupied) {
  if (!grid_.contains(cell)) return;
  setOccupiedIndex(grid_.index(cell), occupied);
}

void DistanceField::setOccupiedIndex(int64_t index, bool occupied) {
  if (occupied)
    set(index, kWanted);
  else
    clear(index, kWanted);
  if (!has(index, kPending)) {
    set(index, kPending);
    changes_.push_back(static_cast<int32_t>(index));
  }
}

// List invariant kept by link/unlink: v is on list_head_[o]'s list iff closest of v is o,
// and then distance_[v] is the distance from v's cell centre to o's and d2Of(v) its
// squared distance in cells.
void DistanceField::link(int32_t v, int32_t obstacle, int d2) {
  Node& node = node_[v];
  node.closest = obstacle;
  node.meta = (node.meta & ~kD2Mask) | static_cast<uint32_t>(d2);
  distance_[v] = distance_of_d2_[d2];
  const int32_t first = list_head_[obstacle];
  links_[v] = Links{kNone, first};
  if (first != kNone) links_[first].prev = v;
  list_head_[obstacle] = v;
}

void DistanceField::unlink(int32_t v) {
  Node& node = node_[v];
  const int32_t obstacle = node.closest;
  if (obstacle == kNone) return;
  const Links l = links_[v];
  if (l.prev != kNone)
    links_[l.prev].next = l.next;
  else
    list_head_[obstacle] = l.next;
  if (l.next != kNone) links_[l.next].prev = l.prev;
  links_[v] = Links{kNone, kNone};
  node.closest = kNone;
  node.meta |= kNoD2;
  distance_[v] = max_distance_f_;
}

void DistanceField::push(int32_t v) {
  if (has(v, kQueued)) return;
  set(v, kQueued);
  int64_t tail = queue_head_ + queue_size_;
  if (tail >= static_cast<int64_t>(queue_.size())) tail -= static_cast<int64_t>(queue_.size());
  queue_[tail] = v;
  ++queue_size_;
}

// Hints the cache lines of the hot records of v's 3x3x3 block (9 rows of 3 records).
// Addresses are computed as integers: near the border some rows lie outside the array,
// which a prefetch may name but a pointer may not.
void DistanceField::prefetchBlock(int32_t v) const {
  const uintptr_t base = reinterpret_cast<uintptr_t>(node_.data());
  const intptr_t sx = static_cast<intptr_t>(sx_), plane = plane_;
  for (intptr_t dz = -1; dz <= 1; ++dz)
    for (intptr_t dy = -1; dy <= 1; ++dy) {
      const uintptr_t row =
          base + static_cast<uintptr_t>((v + dz * plane + dy * sx) * intptr_t{sizeof(Node)});
      __builtin_prefetch(reinterpret_cast<const void*>(row - sizeof(Node)));
      __builtin_prefetch(reinterpret_cast<const void*>(row + sizeof(Node)));
    }
}

// The neighbours of v are the 3x3x3 block around it without v, clipped to the grid:
// offsets d in [lo, hi] per axis.
DistanceField::Block DistanceField::blockAround(const Cell& c) const {
  return {c.x > 0 ? -1 : 0, c.x + 1 < static_cast<int>(sx_) ? 1 : 0,
          c.y > 0 ? -1 : 0, c.y + 1 < static_cast<int>(sy_) ? 1 : 0,
          c.z > 0 ? -1 : 0, c.z + 1 < static_cast<int>(sz_) ? 1 : 0};
}

// The nearest obstacle, within reach, among `current` (kNone for none) and the closest
// obstacles of v's neighbours; with kOnlyQueued, of the queued neighbours only. When a
// neighbour's obstacle wins, best_d2 receives its squared distance in cells.
// kInterior: v is not on the grid's border, so the whole 3x3x3 block exists.
template <bool kInterior, bool kOnlyQueued>
int32_t DistanceField::bestNeighbourObstacle(int32_t v, const Cell& c, int32_t current,
                                             int& best_d2) const {
  int32_t best = current;
  best_d2 = kFar;
  // Beating `current` is tested on squared distances (the stored one, to spare decoding
  // it); the distance table is strictly increasing, so this orders as distances do.
  const int current_d2 = current == kNone ? kFar : static_cast<int>(d2Of(v));
  const int limit_d2 = std::min(current_d2 - 1, max_d2_);  // a winner needs d2 <= limit
  int32_t last_seen = kNone;  // runs of neighbours sharing one obstacle: test it once
  const Block b = kInterior ? Block{-1, 1, -1, 1, -1, 1} : blockAround(c);
  const Node* nodes = node_.data();
  const int32_t sx = static_cast<int32_t>(sx_);
  for (int dz = b.z_lo; dz <= b.z_hi; ++dz)
    for (int dy = b.y_lo; dy <= b.y_hi; ++dy) {
      const int32_t row = v + dz * plane_ + dy * sx;
      for (int dx = b.x_lo; dx <= b.x_hi; ++dx) {
        const Node& nn = nodes[row + dx];
        if (kOnlyQueued && !(nn.meta & kQueued)) continue;
        const int32_t candidate = nn.closest;
        if (candidate == kNone || candidate == best || candidate == last_seen) continue;
        last_seen = candidate;  // (n == v is harmless: its obstacle is `current`)
        if (!(nodes[candidate].meta & kOccupied)) continue;  // deleted, list not yet worked through
        const int d2 = squaredDistance(c, decode(candidate));
        if (d2 < best_d2 && d2 <= limit_d2) {
          best = candidate;
          best_d2 = d2;
        }
      }
    }
  return best;
}

template <bool kOnlyQueued>
int32_t DistanceField::bestNeighbour(int32_t v, const Cell& c, int32_t current,
                                     int& best_d2) const {
  return interior(c) ? bestNeighbourObstacle<true, kOnlyQueued>(v, c, current, best_d2)
                     : bestNeighbourObstacle<false, kOnlyQueued>(v, c, current, best_d2);
}

// Offers v's closest obstacle to each neighbour; one that gets strictly nearer (or gets
// its first obstacle) is relinked and queued. Squared distances are summed per axis:
// d2(n) = ex(dx) + ey(dy) + ez(dz) with e the offset of n from the obstacle. A voxel
// without obstacle holds kNoD2, above every reachable d2, and one that already holds this
// obstacle holds exactly the offered d2, so one comparison decides.
template <bool kInterior>
void DistanceField::relaxNeighbours(int32_t v, const Cell& c) {
  const int32_t obstacle = node_[v].closest;
  const Cell oc = decode(obstacle);
  const Block b = kInterior ? Block{-1, 1, -1, 1, -1, 1} : blockAround(c);
  const int ex0 = c.x - oc.x, ey0 = c.y - oc.y, ez0 = c.z - oc.z;
  const int32_t sx = static_cast<int32_t>(sx_);
  for (int dz = b.z_lo; dz <= b.z_hi; ++dz) {
    const int ez = (ez0 + dz) * (ez0 + dz);
    for (int dy = b.y_lo; dy <= b.y_hi; ++dy) {
      const int eyz = ez + (ey0 + dy) * (ey0 + dy);
      const int32_t row = v + dz * plane_ + dy * sx;
      for (int dx = b.x_lo; dx <= b.x_hi; ++dx) {
        const int d2 = eyz + (ex0 + dx) * (ex0 + dx);
        if (d2 > max_d2_) continue;
        const int32_t n = row + dx;
        if (!(static_cast<uint32_t>(d2) < d2Of(n))) continue;  // also skips v itself
        unlink(n);
        link(n, obstacle, d2);
        push(n);
      }
    }
  }
}

// Step (3). Offer invariant, which holds outside update() and for every voxel outside
// the queue during this loop: for every voxel v and every neighbour w of v that is not
// queued, closest(w) is none, beyond v's reach, or no nearer to v than closest(v).
// Why it holds: a voxel whose obstacle changes is queued, and when popped offers its
// obstacle to all neighbours; here a voxel's obstacle only ever gets nearer (so an offer
// once refused stays refused); step (2) resets voxels but compares all their neighbours.
// Consequence: the patch only needs to look at queued neighbours.
void DistanceField::propagate(DistanceFieldUpdate& result) {
  const int64_t capacity = static_cast<int64_t>(queue_.size());
  while (queue_size_ > 0) {
    if (queue_size_ > kPrefetchAhead) {
      int64_t ahead = queue_head_ + kPrefetchAhead;
      if (ahead >= capacity) ahead -= capacity;
      prefetchBlock(queue_[ahead]);
    }
    const int32_t v = queue_[queue_head_];
    if (++queue_head_ == capacity) queue_head_ = 0;
    --queue_size_;
    clear(v, kQueued);
    ++result.voxels_touched;

    const Cell c = decode(v);
    const int32_t current = node_[v].closest;
    if (current != v) {
      // Patch: a queued neighbour may already hold a nearer obstacle (after deletions,
      // or where the waves of two obstacles meet). Adopt it and spread it right away;
      // FIESTA queues v again instead, which on our scenes let the wave spread worse
      // obstacles meanwhile and cost 1.15-1.6x the pops for the same distances.
      int d2;
      const int32_t better = bestNeighbour<true>(v, c, current, d2);
      if (better != current) {
        unlink(v);
        link(v, better, d2);
      } else if (current == kNone) {
        continue;  // stale: no obstacle to spread (any later one queues v again)
      }
    }
    if (interior(c))
      relaxNeighbours<true>(v, c);
    else
      relaxNeighbours<false>(v, c);
  }
  queue_head_ = 0;
}

DistanceFieldUpdate DistanceField::update() {
  const auto start = std::chrono::steady_clock::now();
  DistanceFieldUpdate result;

  // Resolve the requests: only cells whose last request differs from the field's state
  // are changes.
  insert_queue_.clear();
  delete_queue_.clear();
  for (const int32_t v : changes_) {
    clear(v, kPending);
    const bool wanted = has(v, kWanted), occupied = has(v, kOccupied);
    if (wanted && !occupied) insert_queue_.push_back(v);
    if (!wanted && occupied) delete_queue_.push_back(v);
  }
  changes_.clear();
  result.inserted = static_cast<int>(insert_queue_.size());
  result.deleted = static_cast<int>(delete_queue_.size());

  // (1) A new obstacle is its own closest obstacle, at distance 0.
  for (const int32_t v : insert_queue_) {
    set(v, kOccupied);
    unlink(v);
    link(v, v, 0);
    push(v);
  }

  // (2) Every voxel closest to a deleted obstacle starts over from the best obstacle its
  // neighbours know. All deleted cells are marked free first so that none of them is
  // offered while the lists are worked through; afterwards every closest obstacle in the
  // grid is occupied again.
  for (const int32_t o : delete_queue_) clear(o, kOccupied);
  // First every list is detached and its voxels reset and queued (queued even without
  // an obstacle: they may patch from a neighbour), then they are relinked in that order.
  // Resetting them all first changes nothing: a voxel still on a deleted obstacle's list
  // is never offered (its obstacle is free), a reset one offers nothing either. Walking
  // the voxels from the queue lets their neighbourhoods be prefetched ahead.
  const int64_t reset_begin = queue_size_;  // the ring starts at 0 in every update()
  for (const int32_t o : delete_queue_) {
    int32_t v = list_head_[o];
    list_head_[o] = kNone;  // the whole list is detached at once
    while (v != kNone) {
      const int32_t next = links_[v].next;
      links_[v] = Links{kNone, kNone};
      node_[v].closest = kNone;
      node_[v].meta |= kNoD2;
      distance_[v] = max_distance_f_;
      push(v);
      v = next;
    }
  }
  const int64_t reset_end = queue_size_;
  for (int64_t i = reset_begin; i < reset_end; ++i) {
    if (i + kPrefetchAhead < reset_end) prefetchBlock(queue_[i + kPrefetchAhead]);
    const int32_t v = queue_[i];
    int d2;
    const int32_t best = bestNeighbour<false>(v, decode(v), kNone, d2);
    if (best != kNone) link(v, best, d2);
    ++result.voxels_touched;
  }

  // (3) Breadth-first waves from the queue.
  propagate(result);

  result.update_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return result;
}

double DistanceField::bytesPerVoxel() const {
  const double per_voxel_arrays =
      node_.capacity() * sizeof(Node) + distance_.capacity() * sizeof(float) +
      list_head_.capacity() * sizeof(int32_t) + links_.capacity() * sizeof(Links) +
      queue_.capacity() * sizeof(int32_t);
  const double buffers =
      (changes_.capacity() + insert_queue_.capacity() + delete_queue_.capacity()) *
          sizeof(int32_t) +
      distance_of_d2_.capacity() * sizeof(float) + sizeof(*this);
  return (per_voxel_arrays + buffers) / static_cast<double>(grid_.cellCount());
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
    const int32_t o = node_[v].closest;
    if (has(v, kQueued)) return fail(v, "still marked queued");
    if (occupied(v) && o != v) return fail(v, "occupied but not its own closest obstacle");
    if (!occupied(v) && list_head_[v] != kNone) return fail(v, "free voxel heads a list");
    if (o == kNone) {
      if (distance_[v] != max_distance_f_) return fail(v, "no obstacle, distance below max");
      if (d2Of(v) != kNoD2) return fail(v, "no obstacle but a squared distance");
      if (links_[v].prev != kNone || links_[v].next != kNone)
        return fail(v, "no obstacle but linked");
      continue;
    }
    ++linked;
    if (o < 0 || o >= n) return fail(v, "closest obstacle out of the grid");
    if (!occupied(o)) return fail(v, "closest obstacle " + std::to_string(o) + " is free");
    const int d2 = squaredDistance(decode(static_cast<int32_t>(v)), decode(o));
    if (d2 > max_d2_) return fail(v, "closest obstacle beyond max distance");
    if (distance_[v] != distance_of_d2_[d2]) return fail(v, "distance does not match obstacle");
    if (d2Of(v) != static_cast<uint32_t>(d2))
      return fail(v, "squared distance does not match obstacle");
  }
  // Every voxel on obstacle o's list has closest == o, the prev links mirror the next
  // links, and together the lists hold exactly the voxels that have a closest obstacle.
  int64_t listed = 0;
  for (int64_t o = 0; o < n; ++o) {
    int32_t prev = kNone;
    for (int32_t v = list_head_[o]; v != kNone; prev = v, v = links_[v].next) {
      if (v < 0 || v >= n) return fail(o, "list holds an index out of the grid");
      if (node_[v].closest != o)
        return fail(v, "on the list of " + std::to_string(o) + " but closest is " +
                           std::to_string(node_[v].closest));
      if (links_[v].prev != prev) return fail(v, "prev link disagrees with the list order");
      if (++listed > linked) return fail(o, "lists hold more voxels than are linked (cycle?)");
    }
  }
  if (listed != linked) return fail(-1, "some voxels with a closest obstacle are on no list");
  if (problem) problem->clear();
  return true;
}

}  // namespace craneassist::perception
