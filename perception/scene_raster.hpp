// The occupancy a perfect sensor would report for a scene: every grid cell that the solid
// geometry may touch. Used to plan on a known scene (`craneassist plan`, benchmarks) and
// in tests; in operation the map comes from the LiDAR.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "perception/distance_field_snapshot.hpp"
#include "perception/scene.hpp"
#include "perception/voxel_grid.hpp"

namespace craneassist::perception {

// Cells whose centre lies within half a cell diagonal of the geometry existing at time t
// (conservative: a solid that touches a cell marks it).
std::vector<std::int64_t> rasterizeScene(const Scene& scene, const GridSpec& grid, double t);

// The distance field of a rasterised scene, as an immutable snapshot (version 1).
std::shared_ptr<const DistanceFieldSnapshot> sceneSnapshot(const Scene& scene, const GridSpec& grid,
                                                           double max_distance, double t);

}  // namespace craneassist::perception
