// Removes the crane's own points from a scan (every point inside the inflated collision
// sphere of any link or of the gripper at the measured joint positions), then voxel-grid
// downsamples what is left at the map resolution (PCL). PCL stays in the .cpp.
//
// A ray that ended on the crane still crossed free space before it: it becomes a free end
// where it entered the first inflated sphere along it (nothing nearer returned), so the
// sensor side of the crane's own links is observed free up to the inflated band; the
// band itself is never observed (the perception pipeline counts it as the crane's own
// swept volume while the crane stands there).
// Free ends are thinned by the same voxel grid.
//
// Points farther from the sensor than the map's maximum range only clear free space: they
// are pulled onto a sphere just beyond that range before the voxel grid, which thins them
// out too and keeps PCL's voxel indices small.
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

class SelfFilter {
 public:
  SelfFilter(const crane::CraneModel& model, double inflation, double voxel_size, double max_range);

  // kept[i] = 1 where point i lies outside the inflated crane at q.
  void craneMask(const PointCloud& cloud, const crane::JointVectorD& q, std::vector<std::uint8_t>& kept) const;

  PointCloud apply(const PointCloud& cloud, const crane::JointVectorD& q, SelfFilterStats* stats = nullptr) const;

  double inflation() const { return inflation_; }

 private:
  const crane::CraneModel& model_;
  double inflation_, voxel_size_, max_range_;
};

}  // namespace craneassist::perception
