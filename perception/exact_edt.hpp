// An exact Euclidean distance transform of a dense occupancy grid (Felzenszwalb and
// Huttenlocher's separable lower-envelope method, O(cells)): the reference against which
// the incremental field and dynamicEDT3D are measured (benchmarks, tests).
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

namespace craneassist::perception {

// For each cell (x fastest), the distance in cells from its centre to the centre of the
// nearest occupied cell; `empty_value` where the grid holds no occupied cell.
std::vector<float> exactDistanceTransform(const Eigen::Vector3i& size, const std::vector<std::uint8_t>& occupied,
                                          float empty_value = 1e9f);

}  // namespace craneassist::perception
