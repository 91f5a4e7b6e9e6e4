// Milliseconds elapsed since a steady-clock time point (stage timings in perception and
// its benchmark).
#pragma once

#include <chrono>

namespace craneassist::perception {

inline double msSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace craneassist::perception
