#include "server/field_slice.hpp"

#include <algorithm>
#include <cmath>

namespace craneassist::server {

int sliceCell(const perception::GridSpec& g, double z) {
  return std::clamp(static_cast<int>(std::floor((z - g.min_corner.z()) / g.resolution)), 0, g.size.z() - 1);
}

protocol::EdfSlice edfSliceOf(const perception::DistanceFieldSnapshot& field, double z) {
  const perception::GridSpec& g = field.grid();
  const int iz = sliceCell(g, z);
  protocol::EdfSlice s;
  s.version = field.version();
  s.stamp = field.stamp();
  s.z = static_cast<float>(g.min_corner.z() + (iz + 0.5) * g.resolution);
  s.x0 = static_cast<float>(g.min_corner.x() + 0.5 * g.resolution);
  s.y0 = static_cast<float>(g.min_corner.y() + 0.5 * g.resolution);
  s.resolution = static_cast<float>(g.resolution);
  s.max_distance = static_cast<float>(field.maxDistance());
  s.nx = static_cast<std::uint32_t>(g.size.x());
  s.ny = static_cast<std::uint32_t>(g.size.y());
  s.cells.resize(static_cast<std::size_t>(s.nx) * s.ny);
  if (field.tracksObservedSpace()) s.unobserved.resize(s.cells.size());
  const double scale = 255.0 / field.maxDistance();
  for (int y = 0; y < g.size.y(); ++y) {
    for (int x = 0; x < g.size.x(); ++x) {
      const std::int64_t index = g.index(x, y, iz);
      const std::size_t k = static_cast<std::size_t>(y) * s.nx + x;
      s.cells[k] = static_cast<std::uint8_t>(std::clamp(std::lround(field.cellDistance(index) * scale), 0L, 255L));
      if (!s.unobserved.empty()) s.unobserved[k] = field.cellUnobserved(index) ? 1 : 0;
    }
  }
  return s;
}

}  // namespace craneassist::server
