// The service clock: monotonic seconds since the process first asked. Every stamp that
// crosses threads (joint feedback, scans, the field, heartbeats, status) is on it.
#pragma once

#include <chrono>

namespace craneassist::server {

using SteadyClock = std::chrono::steady_clock;

inline SteadyClock::time_point serviceEpoch() {
  static const SteadyClock::time_point epoch = SteadyClock::now();
  return epoch;
}
inline double serviceTime() {
  return std::chrono::duration<double>(SteadyClock::now() - serviceEpoch()).count();
}
inline SteadyClock::time_point toSteady(double service_s) {
  return serviceEpoch() + std::chrono::duration_cast<SteadyClock::duration>(std::chrono::duration<double>(service_s));
}

}  // namespace craneassist::server
