#include "perception/voxel_grid.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace craneassist::perception {

Eigen::Vector3i GridSpec::cellAt(int64_t i) const {
  const int64_t plane = int64_t{size.x()} * size.y();
  const int64_t z = i / plane;
  const int64_t rest = i - z * plane;
  const int64_t y = rest / size.x();
  return Eigen::Vector3i(static_cast<int>(rest - y * size.x()), static_cast<int>(y),
                         static_cast<int>(z));
}

Eigen::Vector3i GridSpec::cellOf(const Eigen::Vector3d& p) const {
  const Eigen::Vector3d u = (p - min_corner) / resolution;
  Eigen::Vector3i c;
  for (int a = 0; a < 3; ++a) {
    // Points far outside (or not finite) map to a cell far outside rather than to an
    // undefined float-to-int conversion.
    const double f = std::floor(u[a]);
    constexpr double kLimit = 1e9;
    c[a] = std::isfinite(f) ? static_cast<int>(std::clamp(f, -kLimit, kLimit))
                            : std::numeric_limits<int>::min() / 2;
  }
  return c;
}

Eigen::Vector3d GridSpec::centerOf(const Eigen::Vector3i& c) const {
  return min_corner + resolution * (c.cast<double>() + Eigen::Vector3d::Constant(0.5));
}

bool GridSpec::valid() const {
  if (!(resolution > 0) || !std::isfinite(resolution) || !min_corner.allFinite()) return false;
  if (size.x() <= 0 || size.y() <= 0 || size.z() <= 0) return false;
  // The product in floating point first: three sizes up to 2^31 would overflow int64.
  const double cells = double(size.x()) * double(size.y()) * double(size.z());
  return cells < double(std::numeric_limits<int32_t>::max());
}

GridSpec GridSpec::around(const Eigen::Vector3d& min, const Eigen::Vector3d& max,
                          double resolution) {
  if (!(resolution > 0) || !std::isfinite(resolution))
    throw std::invalid_argument("GridSpec::around: resolution must be > 0");
  if (!min.allFinite() || !max.allFinite() || (max - min).minCoeff() < 0)
    throw std::invalid_argument("GridSpec::around: max must be >= min on every axis");
  GridSpec grid;
  grid.min_corner = min;
  grid.resolution = resolution;
  for (int a = 0; a < 3; ++a) {
    // The small slack keeps 20 m / 0.1 m at 200 cells despite 20 / 0.1 = 200.00000000000003.
    const double cells = std::ceil((max[a] - min[a]) / resolution - 1e-9);
    if (cells > 1e9) throw std::invalid_argument("GridSpec::around: box too large");
    grid.size[a] = std::max(1, static_cast<int>(cells));
  }
  if (!grid.valid()) throw std::invalid_argument("GridSpec::around: more cells than a 32-bit index holds");
  return grid;
}

}  // namespace craneassist::perception
