#include "perception/distance_field_snapshot.hpp"

#include <algorithm>
#include <chrono>
#include <cstring>
#include <stdexcept>

namespace craneassist::perception {

std::shared_ptr<SnapshotBufferPool> SnapshotBufferPool::make(std::size_t floats) {
  return std::shared_ptr<SnapshotBufferPool>(new SnapshotBufferPool(floats));
}

SnapshotBufferPool::~SnapshotBufferPool() {
  for (float* p : free_) delete[] p;
}

SnapshotBufferPool::Buffer SnapshotBufferPool::acquire() {
  float* p = nullptr;
  {
    std::lock_guard lock(mutex_);
    if (!free_.empty()) {
      p = free_.back();
      free_.pop_back();
    } else {
      ++allocated_;
      free_.reserve(allocated_);  // so that a release never grows the list
    }
  }
  if (!p) p = new float[floats_];
  return Buffer(p, Release{shared_from_this()});
}

std::size_t SnapshotBufferPool::arrays() const {
  std::lock_guard lock(mutex_);
  return allocated_;
}

void SnapshotBufferPool::Release::operator()(float* p) const {
  if (!pool) {
    delete[] p;
    return;
  }
  std::lock_guard lock(pool->mutex_);
  pool->free_.push_back(p);  // within the reserved capacity: no allocation here
}

DistanceFieldSnapshot::DistanceFieldSnapshot(const DistanceField& field, std::uint64_t version,
                                             double stamp)
    : DistanceFieldSnapshot(field, nullptr, 0.0, version, stamp) {}

DistanceFieldSnapshot::DistanceFieldSnapshot(const DistanceField& field, const DistanceField* unobserved_field,
                                             double relief, std::uint64_t version, double stamp,
                                             const std::shared_ptr<SnapshotBufferPool>& pool)
    : grid_(field.grid()),
      max_distance_(field.maxDistance()),
      version_(version),
      stamp_(stamp),
      inv_resolution_(1.0 / field.grid().resolution),
      first_centre_(field.grid().centerOf(Eigen::Vector3i::Zero())),
      stride_y_(field.grid().size.x()),
      stride_z_(int64_t{field.grid().size.x()} * field.grid().size.y()),
      relief_(relief) {
  const auto start = std::chrono::steady_clock::now();
  const size_t count = static_cast<size_t>(grid_.cellCount());
  if (pool && pool->floats() != count)
    throw std::invalid_argument("DistanceFieldSnapshot: the pool's arrays have another length");
  const auto array = [&] {
    return pool ? pool->acquire() : SnapshotBufferPool::Buffer(new float[count], SnapshotBufferPool::Release{});
  };
  distances_ = array();
  if (!unobserved_field) {
    std::memcpy(distances_.get(), field.distances(), count * sizeof(float));
  } else {
    if (unobserved_field->grid().cellCount() != grid_.cellCount()) {
      throw std::invalid_argument("DistanceFieldSnapshot: the two fields must share one grid");
    }
    unobserved_ = array();
    effective_ = array();
    // One pass over both sources: the copies and their per-cell minimum.
    const float relief_f = static_cast<float>(relief);
    const float* __restrict occupied_in = field.distances();
    const float* __restrict unobserved_in = unobserved_field->distances();
    float* __restrict occupied = distances_.get();
    float* __restrict unobserved = unobserved_.get();
    float* __restrict effective = effective_.get();
    for (size_t i = 0; i < count; ++i) {
      const float o = occupied_in[i], u = unobserved_in[i];
      occupied[i] = o;
      unobserved[i] = u;
      effective[i] = std::min(o, u + relief_f);
    }
    unobserved_max_ = unobserved_field->maxDistance();
  }
  copy_ms_ =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
}

// Per axis a the query sits at u = (p - first centre) / resolution in cell-centre units:
// centre i is at u = i. u is clamped to [0, size - 1] (the clamped axes get a zero
// gradient), the interpolation cell is [i, i + 1] with i = min(floor(u), size - 2) and
// t = u - i in [0, 1]. A single-cell axis has no second corner: its step is 0.
DistanceFieldSnapshot::Stencil DistanceFieldSnapshot::stencil(const Eigen::Vector3d& p) const {
  const int64_t strides[3] = {1, stride_y_, stride_z_};
  Stencil s;
  int64_t step[3];
  for (int a = 0; a < 3; ++a) {
    const int cells = grid_.size[a];
    const double last = cells - 1;
    double u = (p[a] - first_centre_[a]) * inv_resolution_;
    s.free_axis[a] = true;
    if (!(u >= 0)) {  // also catches NaN
      u = 0;
      s.free_axis[a] = false;
    } else if (u > last) {
      u = last;
      s.free_axis[a] = false;
    }
    if (cells == 1) s.free_axis[a] = false;
    int i = static_cast<int>(u);
    if (i > cells - 2) i = cells > 1 ? cells - 2 : 0;
    s.t[a] = u - i;
    step[a] = cells > 1 ? strides[a] : 0;
    s.base += i * strides[a];
  }
  s.sx = step[0];
  s.sy = step[1];
  s.sz = step[2];
  return s;
}

template <bool kWithGradient>
double DistanceFieldSnapshot::sample(const float* field, const Stencil& s, Eigen::Vector3d* gradient) const {
  const float* d = field + s.base;
  const int64_t sx = s.sx, sy = s.sy, sz = s.sz;
  const double c000 = d[0], c100 = d[sx], c010 = d[sy], c110 = d[sx + sy];
  const double c001 = d[sz], c101 = d[sx + sz], c011 = d[sy + sz], c111 = d[sx + sy + sz];
  const double tx = s.t[0], ty = s.t[1], tz = s.t[2];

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
    *gradient = Eigen::Vector3d(s.free_axis[0] ? dx * inv_resolution_ : 0.0,
                                s.free_axis[1] ? dy * inv_resolution_ : 0.0,
                                s.free_axis[2] ? dz * inv_resolution_ : 0.0);
  }
  return value;
}

// The effective distance: the interpolant of the per-cell minimum (continuous, one field's
// cost).
template <bool kWithGradient>
double DistanceFieldSnapshot::interpolate(const Eigen::Vector3d& p, Eigen::Vector3d* gradient) const {
  return sample<kWithGradient>(effective_ ? effective_.get() : distances_.get(), stencil(p), gradient);
}

double DistanceFieldSnapshot::occupiedDistance(const Eigen::Vector3d& p) const {
  return sample<false>(distances_.get(), stencil(p), nullptr);
}

double DistanceFieldSnapshot::notKnownFreeDistance(const Eigen::Vector3d& p) const {
  const Stencil s = stencil(p);
  const double occupied = sample<false>(distances_.get(), s, nullptr);
  return unobserved_ ? std::min(occupied, sample<false>(unobserved_.get(), s, nullptr)) : occupied;
}

bool DistanceFieldSnapshot::unobservedBinds(const Eigen::Vector3d& p) const {
  if (!unobserved_) return false;
  const Stencil s = stencil(p);
  // Unobserved space farther than the field's cap measures nothing: it binds only nearer.
  const double unobserved = sample<false>(unobserved_.get(), s, nullptr);
  return unobserved < unobserved_max_ - 1e-6 && unobserved + relief_ < sample<false>(distances_.get(), s, nullptr);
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

void DistanceFieldSnapshot::distances(Field which, const Eigen::Vector3d* points, int n, double* out,
                                      Eigen::Vector3d* gradients) const {
  if (which == Field::kEffective) return distances(points, n, out, gradients);
  if (which == Field::kUnobserved && !unobserved_) {
    for (int i = 0; i < n; ++i) {
      out[i] = max_distance_;
      if (gradients) gradients[i].setZero();
    }
    return;
  }
  const float* field = which == Field::kOccupied ? distances_.get() : unobserved_.get();
  for (int i = 0; i < n; ++i) {
    out[i] = gradients ? sample<true>(field, stencil(points[i]), &gradients[i])
                       : sample<false>(field, stencil(points[i]), nullptr);
  }
}

}  // namespace craneassist::perception
