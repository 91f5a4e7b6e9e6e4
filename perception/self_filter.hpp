// Removes the crane's own points from a scan (every point inside the inflated collision
// sphere of any link or of the gripper at the measured joint positions), then voxel-grid
// downsamples what is left at the map resolution (PCL). PCL stays in the .cpp.
//
// A ray that ended on the crane still crossed free space before it: it becomes a free end
// where it entered the first inflated sphere along it (nothing nearer returned), so the
// sensor side of the crane's own links is observed free up to the inflated band; the
// band itself is never observed (the perception pipeline counts it as the crane's own
// swept volume while the crane stands there).
// Free ends are thinned by the same voxel grid. The cloud's own free ends (no-returns,
// ends far out, typically at lidar.no_return_free_m) pass through on a grid
// kNoReturnLeafVoxels voxels wide: an Avia frame puts one ray per 0.11 m at 15 m, so the
// coarser grid keeps about one in seven there while its rays still lie a voxel apart 5 m
// out, and the rosette's next frames fill what one frame leaves.
//
// Points farther from the sensor than the map's maximum range only clear free space: they
// become free ends at that range, thinned as the no-returns are.
#pragma once

#include <cstdint>
#include <vector>

#include "control/crane/parameters.hpp"
#include "control/crane/types.hpp"
#include "perception/point_cloud.hpp"

namespace craneassist::perception {

struct SelfFilterStats {
  int input = 0;          // points in
  int removed_crane = 0;  // inside the inflated crane
  int free_ends = 0;      // free-space rays (crane rays and no-returns), after the voxel grid
  int output = 0;         // points out, after the voxel grid
  double crane_ms = 0, voxel_ms = 0;
};

inline constexpr float kNoReturnLeafVoxels = 3.0f;

class SelfFilter {
 public:
  // keep_no_returns false: the cloud's own free ends (no-returns) are dropped; under the
  // `free` unknown policy they could only clear what already counts as free.
  SelfFilter(const crane::CraneModel& model, double inflation, double voxel_size, double max_range,
             bool keep_no_returns = true);

  // kept[i] = 1 where point i lies outside the inflated crane at q.
  void craneMask(const PointCloud& cloud, const crane::JointVectorD& q, std::vector<std::uint8_t>& kept) const;

  PointCloud apply(const PointCloud& cloud, const crane::JointVectorD& q, SelfFilterStats* stats = nullptr) const;

  double inflation() const { return inflation_; }

 private:
  const crane::CraneModel& model_;
  double inflation_, voxel_size_, max_range_;
  bool keep_no_returns_;
};

}  // namespace craneassist::perception
