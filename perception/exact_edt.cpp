#include "perception/exact_edt.hpp"

#include <cmath>
#include <limits>

namespace craneassist::perception {

namespace {

// 1-D squared distance transform of f (lower envelope of parabolas), in place via d.
void transform1d(const double* f, int n, double* d, int* v, double* z) {
  const double inf = std::numeric_limits<double>::infinity();
  int k = 0;
  int first = -1;
  for (int q = 0; q < n; ++q) {
    if (f[q] < inf) {
      first = q;
      break;
    }
  }
  if (first < 0) {
    for (int q = 0; q < n; ++q) d[q] = inf;
    return;
  }
  v[0] = first;
  z[0] = -inf;
  z[1] = inf;
  for (int q = first + 1; q < n; ++q) {
    if (f[q] == inf) continue;  // no parabola for cells without a finite value
    // Pop envelope parabolas that the new one hides (z[0] = -inf stops the loop).
    double s;
    while (true) {
      const int p = v[k];
      s = ((f[q] + double(q) * q) - (f[p] + double(p) * p)) / (2.0 * (q - p));
      if (s > z[k]) break;
      --k;
    }
    ++k;
    v[k] = q;
    z[k] = s;
    z[k + 1] = inf;
  }
  k = 0;
  for (int q = 0; q < n; ++q) {
    while (z[k + 1] < q) ++k;
    const double dq = q - v[k];
    d[q] = dq * dq + f[v[k]];
  }
}

}  // namespace

std::vector<float> exactDistanceTransform(const Eigen::Vector3i& size, const std::vector<std::uint8_t>& occupied,
                                          float empty_value) {
  const int sx = size.x(), sy = size.y(), sz = size.z();
  const std::int64_t count = std::int64_t(sx) * sy * sz;
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<double> g(count);
  for (std::int64_t i = 0; i < count; ++i) g[i] = occupied[i] ? 0.0 : inf;
  const int n = std::max({sx, sy, sz});
  std::vector<double> f(n), d(n), z(n + 1);
  std::vector<int> v(n);
  const auto pass = [&](int len, std::int64_t stride, auto for_each_line) {
    for_each_line([&](std::int64_t base) {
      for (int i = 0; i < len; ++i) f[i] = g[base + i * stride];
      transform1d(f.data(), len, d.data(), v.data(), z.data());
      for (int i = 0; i < len; ++i) g[base + i * stride] = d[i];
    });
  };
  pass(sx, 1, [&](auto line) {
    for (int zz = 0; zz < sz; ++zz)
      for (int y = 0; y < sy; ++y) line(std::int64_t(sx) * (y + std::int64_t(sy) * zz));
  });
  pass(sy, sx, [&](auto line) {
    for (int zz = 0; zz < sz; ++zz)
      for (int x = 0; x < sx; ++x) line(x + std::int64_t(sx) * sy * zz);
  });
  pass(sz, std::int64_t(sx) * sy, [&](auto line) {
    for (int y = 0; y < sy; ++y)
      for (int x = 0; x < sx; ++x) line(x + std::int64_t(sx) * y);
  });
  std::vector<float> out(count);
  for (std::int64_t i = 0; i < count; ++i) out[i] = g[i] == inf ? empty_value : static_cast<float>(std::sqrt(g[i]));
  return out;
}

}  // namespace craneassist::perception
