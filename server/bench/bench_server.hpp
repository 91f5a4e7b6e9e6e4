#pragma once

#include <string>

#include "server/bench/harness.hpp"

namespace craneassist::bench {

// The service on the simulated backend (in this process, real sockets on loopback):
// first without clients, then with `viewers` viewer connections subscribed to every
// stream and one operator sending a goal every 4 s with heartbeats at 10 Hz. Measures
// goal-to-ack latency, each viewer's status rate, the control loop's start jitter and
// overruns in both phases, and memory.
Report benchServer(const std::string& config_file, const std::string& scene_file, int viewers, double seconds,
                   int realtime_priority);

}  // namespace craneassist::bench
