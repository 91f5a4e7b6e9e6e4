// Milliseconds elapsed since a steady-clock time point, and percentiles of such samples
// (stage timings in perception, the MPC, the scenario runner and the benchmarks).
#pragma once

#include <algorithm>
#include <chrono>
#include <cstddef>
#include <vector>

namespace craneassist::perception {

inline double msSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
}

// The p-quantile (0 <= p <= 1) of the samples, linearly interpolated; 0 for none.
inline double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const double pos = p * static_cast<double>(v.size() - 1);
  const std::size_t i = static_cast<std::size_t>(pos);
  const double f = pos - static_cast<double>(i);
  return i + 1 < v.size() ? v[i] * (1 - f) + v[i + 1] * f : v[i];
}

}  // namespace craneassist::perception
