#include "perception/distance_field_snapshot.hpp"

#include <chrono>
#include <cstring>

namespace craneassist::perception {

DistanceFieldSnapshot::DistanceFieldSnapshot(const DistanceField& field, std::uint64_t version,
                                             double stamp)
    : grid_(field.grid()),
      max_distance_(field.maxDistance()),
      version_(version),
      stamp_(stamp),
      inv_resolution_(1.0 / field.grid().resolution),
      first_centre_(field.grid().centerOf(Eigen::Vector3i::Zero())),
      stride_y_(field.grid().size.x()),
      stride_z_(int64_t{field.grid().size.x()} * field.grid().size.y()) {
  const auto start = std::chrono::steady_clock::now();
  const size_t count = static_cast<size_t>(grid_.cellCount());
  distances_ = std::make_unique_for_overwrite<float[]>(count);
  std::memcpy(distances_.get(), field.distances(), count * sizeof(float));
  copy_ms_ =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
}

// Per axis a the query sits at u = (p - first centre) / resolution in cell-centre units:
// centre i is at u = i. u is clamped to [0, size - 1] (the clamped axes get a zero
// gradient), the interpolation cell is [i, i + 1] with i = min(floor(u), size - 2) and
// t = u - i in [0, 1]. A single-cell axis has no second corner: its step is 0.
template <bool kWithGradient>
double DistanceFieldSnapshot::interpolate(const Eigen::Vector3d& p,
                                          Eigen::Vector3d* gradient) const {
  const int64_t strides[3] = {1, stride_y_, stride_z_};
  double t[3];
  int64_t step[3];
  bool free_axis[3];
  int64_t base = 0;
  for (int a = 0; a < 3; ++a) {
    const int cells = grid_.size[a];
    const double last = cells - 1;
    double u = (p[a] - first_centre_[a]) * inv_resolution_;
    free_axis[a] = true;
    if (!(u >= 0)) {  // also catches NaN
      u = 0;
      free_axis[a] = false;
    } else if (u > last) {
      u = last;
      free_axis[a] = false;
    }
    if (cells == 1) free_axis[a] = false;
    int i = static_cast<int>(u);
    if (i > cells - 2) i = cells > 1 ? cells - 2 : 0;
    t[a] = u - i;
    step[a] = cells > 1 ? strides[a] : 0;
    base += i * strides[a];
  }
  const float* d = distances_.get() + base;
  const int64_t sx = step[0], sy = step[1], sz = step[2];
  const double c000 = d[0], c100 = d[sx], c010 = d[sy], c110 = d[sx + sy];
  const double c001 = d[sz], c101 = d[sx + sz], c011 = d[sy + sz], c111 = d[sx + sy + sz];
  const double tx = t[0], ty = t[1], tz = t[2];

  // Along x, then y, then z.
  const double c00 = c000 + tx * (c100 - c000), c10 = c010 + tx * (c110 - c010);
  const double c01 = c001 + tx * (c101 - c001), c11 = c011 + tx * (c111 - c011);
  const double c0 = c00 + ty * (c10 - c00), c1 = c01 + ty * (c11 - c01);
  const double value = c0 + tz * (c1 - c0);

  if constexpr (kWithGradient) {
    const double dx0 = (1 - ty) * (c100 - c000) + ty * (c110 - c010);
    const double dx1 = (1 - ty) * (c101 - c001) + ty * (c111 - c011);
    const double dx = (1 - tz) * dx0 + tz * dx1;
    const double dy = (1 - tz) * (c10 - c00) + tz * (c11 - c01);
    const double dz = c1 - c0;
    *gradient = Eigen::Vector3d(free_axis[0] ? dx * inv_resolution_ : 0.0,
                                free_axis[1] ? dy * inv_resolution_ : 0.0,
                                free_axis[2] ? dz * inv_resolution_ : 0.0);
  }
  return value;
}

double DistanceFieldSnapshot::distance(const Eigen::Vector3d& p) const {
  return interpolate<false>(p, nullptr);
}

double DistanceFieldSnapshot::distance(const Eigen::Vector3d& p,
                                       Eigen::Vector3d& gradient) const {
  return interpolate<true>(p, &gradient);
}

void DistanceFieldSnapshot::distances(const Eigen::Vector3d* points, int n, double* out,
                                      Eigen::Vector3d* gradients) const {
  if (gradients == nullptr) {
    for (int i = 0; i < n; ++i) out[i] = interpolate<false>(points[i], nullptr);
  } else {
    for (int i = 0; i < n; ++i) out[i] = interpolate<true>(points[i], &gradients[i]);
  }
}

}  // namespace craneassist::perception
