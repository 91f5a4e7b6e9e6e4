// What the tests that run the service share: the shipped configuration as the tests
// run it (open yard, any free port, a short shutdown), the loopback host, and the clock.
#pragma once

#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <stdexcept>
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
      {.config_file = kRoot + "/deploy/config/server.json", .sim = true, .scene_file = "", .port = 0, .log_level = {}, .blackbox_path = {}, .record_dir = {},
       .fleet_broker = {}, .crane_id = {}, .dashboard_url = {}});
  c.scene_file = kRoot + "/deploy/scenes/yard_open.json";
  c.shutdown_timeout_s = 5;
  // The black box of this test process, never the shipped /var/lib path.
  static const std::string blackbox_dir = [] {
    const std::string d = (std::filesystem::temp_directory_path() / ("craneassist-test-blackbox-" + std::to_string(::getpid()))).string();
    std::atexit([] {
      std::error_code ec;
      std::filesystem::remove_all((std::filesystem::temp_directory_path() /
                                   ("craneassist-test-blackbox-" + std::to_string(::getpid()))).string(), ec);
    });
    return d;
  }();
  if (c.blackbox) c.blackbox->path = blackbox_dir + "/blackbox.db";
  return c;
}

// A certificate and key for 127.0.0.1 and localhost, made once per test process by the
// shipped deploy/make-cert.sh (so the script is what the TLS tests trust).
struct TestCertificate {
  std::string certificate, private_key;
};
inline const TestCertificate& testCertificate() {
  static const TestCertificate files = [] {
    const std::string dir = (std::filesystem::temp_directory_path() /
                             ("craneassist-test-tls-" + std::to_string(::getpid()))).string();
    const std::string command = "bash '" + kRoot + "/deploy/make-cert.sh' --out '" + dir +
                                "' --name 127.0.0.1 --name localhost --days 2 > /dev/null";
    if (std::system(command.c_str()) != 0) throw std::runtime_error("deploy/make-cert.sh failed: " + command);
    static const std::string made = dir;
    std::atexit([] {
      std::error_code ec;
      std::filesystem::remove_all(made, ec);
    });
    return TestCertificate{dir + "/craneassist.crt", dir + "/craneassist.key"};
  }();
  return files;
}

// The shipped test configuration serving HTTPS and WSS with the test certificate.
inline void useTls(server::ServerConfig& c) {
  c.tls_certificate = testCertificate().certificate;
  c.tls_private_key = testCertificate().private_key;
}

}  // namespace craneassist::tests
