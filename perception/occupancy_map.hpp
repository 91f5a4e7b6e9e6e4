// Occupancy of the mapped volume with OctoMap: scans inserted with their sensor origin, so
// that rays clear free space (an obstacle that is removed disappears from the map), cut
// at a maximum range; the cells whose obstacle state changed found through OctoMap's change
// detection, as grid indices for the distance field. OctoMap's headers stay in the .cpp.
//
// Insertion (OctoMap's discretised insert, made cheap for a bounded map):
//  - every ray is clipped to the mapped box and walked on the grid from its endpoint back
//    towards the sensor, each crossed cell collected once per scan (a stamp per cell
//    instead of OctoMap's hash sets). FIESTA's early stop (end the walk at a cell another
//    ray already crossed) was tried and dropped: diverging rays then leave cells behind
//    a removed obstacle uncleared for many scans;
//  - endpoints within the range and the box are hits; a cell both hit and crossed in one
//    scan counts as hit (as in OcTree::insertPointCloud);
//  - OcTree::updateNode is skipped where it cannot change anything: a miss on a cell whose
//    log-odds sits at the lower clamp, a hit on one at the upper clamp. The tree ends up
//    exactly as if every update had been applied.
//
// The obstacle state of a grid cell, as the distance field sees it:
//   occupied in OctoMap, or never observed and inside the reach region when the unknown
//   policy is kOccupiedWithinReach. Observed-free and (under kFree) unknown cells are not
//   obstacles. `obstacle_` mirrors that state per cell, so only true changes are emitted.
#pragma once

#include <cstdint>
#include <memory>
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
  // The returned reference stays valid until the next call.
  const std::vector<OccupancyChange>& insert(const PointCloud& cloud);

  const std::vector<OccupancyChange>& lastChanges() const { return changes_; }
  CellState state(const Eigen::Vector3d& point) const;
  bool isObstacle(std::int64_t index) const { return obstacle_[index] != 0; }
  std::size_t obstacleCount() const;
  std::size_t leafCount() const;
  double memoryMegabytes() const;
  const GridSpec& grid() const { return grid_; }

 private:
  bool inReach(std::int64_t index) const;
  void traceFree(const Eigen::Vector3d& from, const Eigen::Vector3d& to, bool skip_first);
  void update(std::int64_t index, bool hit);

  struct Tree;
  std::unique_ptr<Tree> tree_;
  PerceptionConfig config_;
  GridSpec grid_;
  ReachRegion reach_;
  std::vector<std::uint8_t> obstacle_;
  std::vector<std::uint8_t> clamped_;        // 1: log-odds at the lower clamp, 2: at the upper
  std::vector<std::uint32_t> free_stamp_;    // scan number in which the cell was last crossed
  std::vector<std::uint32_t> hit_stamp_;     // scan number in which the cell was last hit
  std::uint32_t scan_ = 0;
  std::vector<std::int64_t> free_cells_, hit_cells_;
  std::vector<OccupancyChange> changes_;
};

}  // namespace craneassist::perception
