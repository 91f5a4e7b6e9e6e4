#pragma once

#include <string>

#include "server/bench/harness.hpp"

namespace craneassist::bench {

// The service on the simulated backend (in this process, real sockets on loopback):
// first without clients, then with `viewers` viewer connections subscribed to every
// stream and one operator sending a goal every 4 s with heartbeats at 10 Hz. Measures
// goal-to-ack latency, each viewer's status rate, the control loop's start jitter and
// overruns in both phases, and memory.
// backend "crane": the same on the real crane's backend, its CAN bus a socketpair whose far
// end (ValvePeer) plays the valve controller, the sensors and the joysticks, its scans
// replayed from files written from the yard; adds the valve frames' period and jitter.
// tls: every client over TLS (a certificate made for the run): what TLS costs the handshake
// and the acks.
Report benchServer(const std::string& config_file, const std::string& scene_file, int viewers, double seconds,
                   int realtime_priority, const std::string& backend = "sim", bool tls = false, bool record = false);

}  // namespace craneassist::bench
