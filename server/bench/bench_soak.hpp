#pragma once

#include <string>

#include "server/bench/harness.hpp"

namespace craneassist::bench {

// `craneassist bench soak --minutes N`: the service as its own process (`craneassist serve
// --sim` from `binary`, the shipped configuration) for N minutes under what a yard's network
// brings: 100 viewers subscribed to every stream, an operator sending goals, modes, stops,
// resumes and heartbeats, reconnect storms (30 viewers dropped and back at once, every 30 s),
// readers that stop reading, flooders of malformed and forbidden frames, and the HTTP
// probes of a network scanner (one a second). Reports the service's memory over time (its
// slope), its control loop's overruns and jitter as its status tells them, what the
// operator missed (status periods, acks of its stops and commands, the control loop's
// events against the service's own count), and how the service ended (SIGTERM, exit 0).
struct SoakOptions {
  std::string binary;       // the craneassist executable to run as the service
  std::string config_file;  // server.json
  double minutes = 30;
  int viewers = 100;
};
Report benchSoak(const SoakOptions& options);

}  // namespace craneassist::bench
