#include "perception/scene_raster.hpp"

#include <cmath>

#include "perception/distance_field.hpp"

namespace craneassist::perception {

std::vector<std::int64_t> rasterizeScene(const Scene& scene, const GridSpec& grid, double t) {
  std::vector<std::int64_t> cells;
  const double half_diagonal = 0.5 * std::sqrt(3.0) * grid.resolution;
  for (int z = 0; z < grid.size.z(); ++z)
    for (int y = 0; y < grid.size.y(); ++y)
      for (int x = 0; x < grid.size.x(); ++x) {
        const Eigen::Vector3i c(x, y, z);
        if (distanceToScene(scene, grid.centerOf(c), t).distance <= half_diagonal) cells.push_back(grid.index(c));
      }
  return cells;
}

std::shared_ptr<const DistanceFieldSnapshot> sceneSnapshot(const Scene& scene, const GridSpec& grid,
                                                           double max_distance, double t) {
  DistanceField field(grid, max_distance);
  for (std::int64_t index : rasterizeScene(scene, grid, t)) field.setOccupiedIndex(index, true);
  field.update();
  return std::make_shared<const DistanceFieldSnapshot>(field, 1, t);
}

}  // namespace craneassist::perception
