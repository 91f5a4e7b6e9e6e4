// What the tests that run the service share: the shipped configuration as the tests
// run it (open yard, any free port, a short shutdown), the loopback host, and the clock.
#pragma once

#include <chrono>
#include <string>

#include "server/server_config.hpp"
#include "server/service.hpp"
#include "tests/ws_test_client.hpp"

namespace craneassist::tests {

inline const std::string kRoot = CRANEASSIST_SOURCE_DIR;
inline const std::string kHost = "127.0.0.1";

inline double secondsSince(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// deploy/config/server.json on the simulated crane in the open yard, port 0, 5 s shutdown.
inline server::ServerConfig shippedTestConfig() {
  server::ServerConfig c = server::resolveServeConfig(
      {.config_file = kRoot + "/deploy/config/server.json", .sim = true, .scene_file = "", .port = 0, .log_level = {}});
  c.scene_file = kRoot + "/deploy/scenes/yard_open.json";
  c.shutdown_timeout_s = 5;
  return c;
}

}  // namespace craneassist::tests
