// Occupancy of the mapped volume with OctoMap: scans inserted with their sensor origin, so
// that rays clear free space (an obstacle that is removed disappears from the map), cut
// at a maximum range; the cells whose obstacle state changed found through OctoMap's change
// detection, as grid indices for the distance field. OctoMap's headers stay in the .cpp.
//
// Insertion (OctoMap's discretised insert, made cheap for a bounded map; a cloud's
// free_ends are rays that only clear, up to their end):
//  - every ray is clipped to the mapped box and walked on the grid from its endpoint back
//    towards the sensor, each crossed cell collected once per scan (a stamp per cell
//    instead of OctoMap's hash sets). FIESTA's early stop (end the walk at a cell another
//    ray already crossed) was tried and dropped: diverging rays then leave cells behind
//    a removed obstacle uncleared for many scans;
//  - endpoints within the range and the box are hits; a cell both hit and crossed in one
//    scan counts as hit (as in OcTree::insertPointCloud);
//  - OcTree::updateNode is skipped where it cannot change anything: a miss on a cell whose
//    log-odds sits at the lower clamp, a hit on one at the upper clamp;
//  - only cells ever hit get a node: a cell only crossed keeps its miss count (its
//    log-odds) in a byte of its own, and its first hit creates the node from those misses
//    plus the hit. Every cell's occupancy is what applying every update would give.
//
// The obstacle state of a grid cell, as the distance field sees it:
//   occupied in OctoMap, or never observed and inside the reach region when the unknown
//   policy is kOccupiedWithinReach. Observed-free and (under kFree and kNotKnownFree)
//   unknown cells are not obstacles. `obstacle_` mirrors that state per cell, so only true
//   changes are emitted.
//
// Under kNotKnownFree a second state per cell, "unobserved", feeds a second field:
//   inside the reach region (less the crane's own column) and neither observed (no ray
//   ever crossed or ended in it, which keeps the shadow behind every surface) nor swept by
//   the crane. Swept: the cell's centre lay inside one of the crane's collision spheres at
//   measured joints (the self-filter blinds the sensors there, and the crane itself proves
//   the space empty); it stays known free for swept_free_s after the last sweep. Not known
//   free = occupied or unobserved; the two fields' per-cell minimum is the distance to it
//   (exact: the transform of a union is the minimum of the transforms), so occupancy
//   changes never touch the second field, and a cell a sensor sees occupied is not known
//   free at once whether swept or not. `unobserved_` mirrors the state, so only true
//   changes are emitted.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "perception/perception_config.hpp"
#include "perception/point_cloud.hpp"
#include "perception/voxel_grid.hpp"

namespace craneassist::perception {

struct OccupancyChange {
  std::int64_t index;  // grid cell
  bool obstacle;       // its new state for the distance field
};

enum class CellState : std::uint8_t { kUnknown, kFree, kOccupied };

// The region in which unknown cells count as obstacles under kOccupiedWithinReach: a
// vertical cylinder about the slewing axis.
struct ReachRegion {
  double radius = 0;   // m, horizontal distance from the slewing axis
  double z_max = 0;    // m
  // The crane's own column (crane::CollisionModel): never an unknown obstacle.
  double column_radius = 0, column_top_z = -1e9;  // m
};

// A ball of the crane's collision model (world frame), as the sweep uses it: a cell whose
// centre lies within `radius` keeps the known-free state it has (its expiry is renewed);
// a cell that is not yet known free becomes so only within `grant_radius`. A sphere that
// keeps `radius - grant_radius` off unobserved space thus vouches for nothing new: the
// crane cannot creep into space no sensor has seen by standing against it
// (perception/README.md, "Unknown space").
struct SweptSphere {
  Eigen::Vector3d center;
  double radius = 0;
  double grant_radius = 0;
};

class OccupancyMap {
 public:
  OccupancyMap(const PerceptionConfig& config, const GridSpec& grid, const ReachRegion& reach);
  ~OccupancyMap();
  OccupancyMap(const OccupancyMap&) = delete;
  OccupancyMap& operator=(const OccupancyMap&) = delete;

  // The obstacles before any scan (the unknown cells in reach under kOccupiedWithinReach).
  std::vector<std::int64_t> initialObstacles() const;

  // Inserts one (self-filtered) scan and returns the cells whose obstacle state changed.
  // The returned reference stays valid until the next call. Under kNotKnownFree, first
  // the sweeps older than swept_free_s at `now` (seconds, the scan's clock) expire, then
  // `crane` (the collision spheres at the measured joints) is swept; the cells whose
  // unobserved state changed are in lastUnobservedChanges().
  // Several sensors' clouds of one instant go in one call: every cloud's hits first, then
  // each cloud's rays from its own origin, so that a cell one sensor sees occupied is not
  // cleared by another's ray through it in the same step.
  const std::vector<OccupancyChange>& insert(std::span<const PointCloud> clouds,
                                             const std::vector<SweptSphere>& crane = {}, double now = 0);
  const std::vector<OccupancyChange>& insert(const PointCloud& cloud, const std::vector<SweptSphere>& crane = {},
                                             double now = 0);

  // Under kNotKnownFree: the unobserved cells before any scan (the reach region).
  std::vector<std::int64_t> initialUnobserved() const;
  const std::vector<OccupancyChange>& lastUnobservedChanges() const { return unobserved_changes_; }
  bool isUnobserved(std::int64_t index) const { return cells_[index].unobserved != 0; }
  // Occupied or unobserved (false for every cell unless kNotKnownFree).
  bool isNotKnownFree(std::int64_t index) const { return isUnobserved(index) || (tracks_known_free_ && cells_[index].obstacle); }
  bool tracksKnownFree() const { return tracks_known_free_; }
  // A ray has crossed or ended in the cell (any policy).
  bool isObserved(std::int64_t index) const { return cells_[index].seen != 0; }
  // Cells swept by the crane and still known free at the last insert.
  std::size_t sweptCount() const;
  // Cells a sweep turned known free while no sensor had observed them and no earlier
  // sweep held them, since construction, and of them those granted by the first sweep
  // (the crane standing where it is at start). Any beyond the first sweep's is a link
  // that went into unobserved space deeper than radius - grant_radius.
  std::size_t unvouchedGrants() const { return unvouched_grants_; }
  std::size_t firstSweepGrants() const { return first_sweep_grants_; }

  const std::vector<OccupancyChange>& lastChanges() const { return changes_; }
  CellState state(const Eigen::Vector3d& point) const;
  bool isObstacle(std::int64_t index) const { return cells_[index].obstacle != 0; }
  std::size_t obstacleCount() const;
  std::size_t leafCount() const;
  double memoryMegabytes() const;
  const GridSpec& grid() const { return grid_; }

 private:
  bool inReachGeometric(std::int64_t index) const;
  void reevaluate(std::int64_t index);
  void sweep(const std::vector<SweptSphere>& crane);
  void expireSweeps();
  void traceFree(const Eigen::Vector3d& from, const Eigen::Vector3d& to, bool skip_first);
  void update(std::int64_t index, bool hit);

  struct Tree;
  std::unique_ptr<Tree> tree_;
  PerceptionConfig config_;
  GridSpec grid_;
  ReachRegion reach_;
  // Everything a ray's visit to a cell reads or writes, in one 8-byte record (one cache
  // line per visit instead of one per array).
  struct CellRecord {
    std::uint16_t free_stamp = 0;  // scan number in which the cell was last crossed
    std::uint16_t hit_stamp = 0;   // scan number in which the cell was last hit
    // 0 never observed; 1..misses_to_clamp_ crossed that many times (log-odds held here,
    // no OctoMap node); kHasNode once hit (OctoMap holds its log-odds from then).
    std::uint8_t seen = 0;
    std::uint8_t clamped = 0;     // 1: log-odds at the lower clamp, 2: at the upper
    std::uint8_t obstacle = 0;    // the obstacle state the distance field was given
    std::uint8_t unobserved = 0;  // kNotKnownFree: the state the unobserved field was given
  };
  std::vector<CellRecord> cells_;
  std::uint16_t scan_ = 0;
  static constexpr std::uint8_t kHasNode = 0x80;  // CellRecord::seen
  std::uint8_t misses_to_clamp_ = 0;
  float miss_log_odds_ = 0;
  std::vector<std::int64_t> newly_seen_;  // cells first observed in this scan
  std::vector<std::uint8_t> in_reach_;    // the reach region (policies other than kFree)
  std::vector<std::int64_t> hit_cells_;
  std::vector<std::int64_t> ray_cells_;  // the cells of the ray being walked
  std::vector<OccupancyChange> changes_;
  // kNotKnownFree only (false, empty otherwise).
  bool tracks_known_free_ = false;
  std::vector<float> swept_until_;             // known free by sweeping until this time
  std::size_t unvouched_grants_ = 0, first_sweep_grants_ = 0;
  bool swept_before_ = false;
  std::vector<std::pair<float, std::int64_t>> expiry_heap_;  // (time, cell), a min-heap: one entry per swept cell
  std::vector<OccupancyChange> unobserved_changes_;
  double now_ = 0;
};

}  // namespace craneassist::perception
