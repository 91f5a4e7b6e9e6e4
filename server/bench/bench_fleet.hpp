#pragma once

#include "server/bench/harness.hpp"

namespace craneassist::bench {

// `bench fleet` (issue 19): `cranes` cranes' fleet telemetry (server::FleetTelemetry, each
// with its publisher thread, as in `serve --fleet`) in this process against a local
// mosquitto on loopback, for `seconds`. One feeding thread plays every crane's control
// loop: a snapshot per crane at 10 Hz and an event per crane every 2 s. Half-way the broker
// is stopped for 2 s and started again. A persistent subscriber (what the fleet page sees)
// takes every topic. Figures: each publisher thread's CPU (encoding and sending), the
// hand-over's cost on the feeding thread, the status's delay from the crane to the
// subscriber, the events fed, missing, repeated and dropped, the time until every crane is
// connected again after the restart, and mosquitto's CPU. Throws when mosquitto is missing.
Report benchFleet(int cranes, double seconds);

}  // namespace craneassist::bench
