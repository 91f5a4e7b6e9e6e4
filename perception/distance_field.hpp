// Incremental Euclidean distance field over a dense, bounded voxel grid, after FIESTA
// (Han et al., IROS 2019): every voxel remembers its closest obstacle voxel, every
// obstacle keeps an intrusive list of the voxels it is closest to, and occupancy changes
// are absorbed by breadth-first waves from FIFO queues instead of a full transform.
//
// What a voxel holds after update():
//   - occupied voxels: distance 0, closest obstacle = itself;
//   - voxels with an obstacle within max distance: closest = some occupied voxel o, and
//     distance = |centre(v) - centre(o)| (true Euclidean between cell centres, metres).
//     The propagation is FIESTA's approximation: o is the nearest obstacle among those
//     the neighbours offer, which is nearly always the exact nearest one (the tests
//     bound the error by 0.5 voxel, RMS 0.05 voxel; on their scenes it was exact);
//   - every other voxel: no closest obstacle (-1) and distance exactly maxDistance().
//     There is no "unknown" sentinel: distances are always in [0, maxDistance()], so
//     interpolating next to empty or far space stays meaningful.
// Voxels outside the grid do not exist: obstacles there are not seen, and waves stop at
// the border.
//
// Usage (perception thread):
//   DistanceField field(grid, 3.0);
//   for (const auto& change : octomap_changes) field.setOccupied(change.cell, change.occupied);
//   field.update();
//   auto snapshot = std::make_shared<const DistanceFieldSnapshot>(field, ++version, stamp);
//   // publish `snapshot`; the control loop keeps its std::shared_ptr<const ...> while
//   // perception keeps updating `field` and builds the next one.
//
// Not thread-safe: one thread owns a DistanceField; others read snapshots.
// After construction nothing allocates, except that the change buffers (requests, insert
// and delete queues) grow when more cells change between two updates than ever before;
// they keep their capacity. The wave queue is a preallocated ring of cellCount() entries.
#pragma once

#include "perception/voxel_grid.hpp"

#include <Eigen/Core>

#include <cstdint>
#include <string>
#include <vector>

namespace craneassist::perception {

struct DistanceFieldUpdate {
  int inserted = 0;        // cells that became occupied
  int deleted = 0;         // cells that became free
  int voxels_touched = 0;  // voxels relinked from deleted obstacles plus queue pops
  double update_ms = 0;    // wall time of update()
};

class DistanceField {
 public:
  // Neighbourhood of the propagation: the 3x3x3 block around a voxel (6 faces, 12 edges,
  // 8 corners); distance_field.cpp says why.
  static constexpr int kNeighbourCount = 26;

  // Throws std::invalid_argument if !grid.valid(), max_distance <= 0, or max_distance is
  // more than 1024 cells (beyond that float distances of neighbouring squared distances
  // start to coincide, and the squared-distance table grows large).
  DistanceField(const GridSpec& grid, double max_distance);

  // Requests a change; it takes effect at the next update(). Repeated and cancelling
  // requests for one cell between two updates are fine (the last one wins, a request that
  // matches the current state is a no-op). Cells outside the grid are ignored.
  void setOccupied(const Eigen::Vector3i& cell, bool occupied);
  void setOccupiedIndex(int64_t index, bool occupied);  // index must be in the grid

  // Applies every pending request: (1) inserts, (2) deletes, (3) breadth-first waves.
  DistanceFieldUpdate update();

  // State as of the last update() (pending requests are not visible here).
  bool occupied(int64_t index) const { return has(index, kOccupied); }
  float distance(int64_t index) const { return distance_[index]; }
  int32_t closestObstacle(int64_t index) const { return node_[index].closest; }  // -1 if none
  const float* distances() const { return distance_.data(); }  // grid index order
  int64_t pendingChanges() const { return static_cast<int64_t>(changes_.size()); }

  const GridSpec& grid() const { return grid_; }
  // The saturation value: the requested max distance rounded to float, so that a
  // saturated voxel holds exactly maxDistance().
  double maxDistance() const { return max_distance_; }
  // Memory of the mutable field per voxel: per-voxel arrays, the wave queue, the
  // change buffers' current capacity and the distance table, divided by cellCount().
  double bytesPerVoxel() const;

  // Full O(cells) consistency check, for tests: every list's voxels name its obstacle
  // and the prev/next links agree, every voxel with a closest obstacle is on exactly
  // that obstacle's list, closest obstacles are occupied and within max distance,
  // occupied voxels are their own closest obstacle, distances match closest obstacles,
  // voxels without one hold maxDistance(), and no voxel is left queued.
  // On failure writes the first problem found to `problem` (if given).
  bool checkInvariants(std::string* problem = nullptr) const;

 private:
  struct Cell {
    int x, y, z;
  };

  // Per-voxel flag bits, kept in the top byte of Node::meta.
  enum Flag : uint32_t {
    kOccupied = 1u << 24,  // occupied as far as the field is concerned
    kWanted = 2u << 24,    // last requested occupancy
    kPending = 4u << 24,   // index is in changes_
    kQueued = 8u << 24,    // index is in the wave queue
  };
  // The hot per-voxel record, read for every neighbour visit: the closest obstacle and,
  // in one word, the squared cell distance to it (low 24 bits, kNoD2 if none) and the
  // flags. Squared distances are at most 1024^2 < 2^24.
  struct Node {
    int32_t closest;
    uint32_t meta;
  };
  static constexpr uint32_t kD2Mask = (1u << 24) - 1;
  static constexpr uint32_t kNoD2 = kD2Mask;
  // Intrusive list links of a voxel on the list of its closest obstacle.
  struct Links {
    int32_t prev, next;
  };
  bool has(int64_t v, Flag f) const { return (node_[v].meta & f) != 0; }
  void set(int64_t v, Flag f) { node_[v].meta |= f; }
  void clear(int64_t v, Flag f) { node_[v].meta &= ~static_cast<uint32_t>(f); }
  uint32_t d2Of(int64_t v) const { return node_[v].meta & kD2Mask; }

  // Division by a run-time constant as a multiply and a shift (Granlund & Montgomery):
  // with l = ceil(log2 d) and m = floor(2^(31+l) / d) + 1, (n * m) >> (31 + l) equals
  // n / d for every 0 <= n < 2^31, and n * m < 2^64. Indices are below 2^31.
  struct Divisor {
    uint64_t m = uint64_t{1} << 31;
    int shift = 31;
    explicit Divisor(uint32_t divisor = 1);
    uint32_t divide(uint32_t n) const { return static_cast<uint32_t>((n * m) >> shift); }
  };

  Cell decode(int32_t i) const {
    const uint32_t u = static_cast<uint32_t>(i);
    const uint32_t row = div_x_.divide(u);  // y + sy * z
    const uint32_t z = div_y_.divide(row);
    return {static_cast<int>(u - row * sx_), static_cast<int>(row - z * sy_),
            static_cast<int>(z)};
  }
  static int squaredDistance(const Cell& a, const Cell& b) {
    const int dx = a.x - b.x, dy = a.y - b.y, dz = a.z - b.z;
    return dx * dx + dy * dy + dz * dz;
  }
  struct Block {  // neighbour offsets per axis, clipped to the grid
    int x_lo, x_hi, y_lo, y_hi, z_lo, z_hi;
  };
  Block blockAround(const Cell& c) const;

  void link(int32_t v, int32_t obstacle, int d2);  // v must be on no list
  void unlink(int32_t v);                           // no-op when v has no closest obstacle
  void push(int32_t v);                             // no-op when v is already queued
  template <bool kInterior, bool kOnlyQueued>
  int32_t bestNeighbourObstacle(int32_t v, const Cell& c, int32_t current, int& best_d2) const;
  template <bool kOnlyQueued>
  int32_t bestNeighbour(int32_t v, const Cell& c, int32_t current, int& best_d2) const;
  template <bool kInterior>
  void relaxNeighbours(int32_t v, const Cell& c);
  bool interior(const Cell& c) const {
    return static_cast<uint32_t>(c.x - 1) < sx_ - 2 && static_cast<uint32_t>(c.y - 1) < sy_ - 2 &&
           static_cast<uint32_t>(c.z - 1) < sz_ - 2;
  }
  void prefetchBlock(int32_t v) const;
  void propagate(DistanceFieldUpdate& result);

  GridSpec grid_;
  double max_distance_;
  float max_distance_f_;
  uint32_t sx_, sy_, sz_;
  Divisor div_x_, div_y_;
  int max_d2_;                              // largest squared cell distance within reach
  std::vector<float> distance_of_d2_;       // d2 -> metres, for 0 <= d2 <= max_d2_
  int32_t plane_;                           // index offset of one z step

  // Per voxel (cellCount() each).
  std::vector<Node> node_;          // closest obstacle, squared distance, flags
  std::vector<float> distance_;     // metres; 0 on obstacles, max_distance_f_ if none
  std::vector<int32_t> list_head_;  // first voxel closest to this obstacle, -1 if none
  std::vector<Links> links_;        // neighbours on the list of closest of v, -1 at the ends
  std::vector<int32_t> queue_;      // FIFO ring; kQueued keeps each voxel in it at most once
  int64_t queue_head_ = 0, queue_size_ = 0;

  // Requests since the last update, and their split into real changes.
  std::vector<int32_t> changes_;
  std::vector<int32_t> insert_queue_;
  std::vector<int32_t> delete_queue_;
};

}  // namespace craneassist::perception
