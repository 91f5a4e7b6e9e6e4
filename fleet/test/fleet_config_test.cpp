// The fleet section's parser: the contract's defaults, and every bad field named by its path.
#include <gtest/gtest.h>

#include <fstream>

#include <nlohmann/json.hpp>

#include "fleet/fleet_config.hpp"
#include "fleet/local/broker.hpp"

using craneassist::fleet::ConfigError;
using craneassist::fleet::FleetConfig;
using craneassist::fleet::parseFleetConfig;
using craneassist::fleet::local::TempDir;

namespace {

std::string errorOf(const nlohmann::json& j, const std::string& base = "/tmp") {
  try {
    parseFleetConfig(j, "server.fleet", base);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(FleetConfig, AnEmptySectionTakesTheContractsDefaults) {
  const FleetConfig c = parseFleetConfig(nlohmann::json::object(), "fleet", "/tmp");
  EXPECT_FALSE(c.enabled);
  EXPECT_EQ(c.crane_id, "crane-01");
  EXPECT_EQ(c.clientId(), "craneassist-crane-01");
  EXPECT_EQ(c.user(), "crane-01");
  EXPECT_EQ(c.topic("status"), "craneassist/crane-01/status");
  EXPECT_EQ(c.port, 1883);
  EXPECT_EQ(c.keepalive_s, 5);
  EXPECT_DOUBLE_EQ(c.status_hz, 1.0);
  EXPECT_DOUBLE_EQ(c.health_period_s, 5.0);
  EXPECT_DOUBLE_EQ(c.reconnect_min_s, 0.25);
  EXPECT_DOUBLE_EQ(c.reconnect_max_s, 2.0);
  EXPECT_EQ(c.event_hold, 1000u);
}

TEST(FleetConfig, EveryBadFieldIsNamedByItsPath) {
  EXPECT_EQ(errorOf({{"port", 0}}), "server.fleet.port: must be a whole number in 1..65535");
  EXPECT_EQ(errorOf({{"port", 1883.5}}), "server.fleet.port: must be a whole number in 1..65535");
  EXPECT_EQ(errorOf({{"crane_id", "crane/01"}}), "server.fleet.crane_id: must be 1 to 64 of A-Z a-z 0-9 _ - (got 'crane/01')");
  EXPECT_EQ(errorOf({{"crane_id", std::string(65, 'a')}}).rfind("server.fleet.crane_id:", 0), 0u);
  EXPECT_EQ(errorOf({{"keepalive_s", 2}}), "server.fleet.keepalive_s: must be a whole number in 5..65535");
  EXPECT_EQ(errorOf({{"reconnect_min_s", 3}, {"reconnect_max_s", 1}}), "server.fleet.reconnect_max_s: must be >= reconnect_min_s (3)");
  EXPECT_EQ(errorOf({{"event_hold", 0}}), "server.fleet.event_hold: must be a whole number in 1..1000000");
  EXPECT_EQ(errorOf({{"status_hz", "fast"}}), "server.fleet.status_hz: must be a number");
  EXPECT_EQ(errorOf({{"enabled", 1}}), "server.fleet.enabled: must be true or false");
  EXPECT_EQ(errorOf({{"hots", "x"}}), "server.fleet.hots: unknown field");
  EXPECT_EQ(errorOf({{"tls", {{"enabled", true}}}}),
            "server.fleet.tls.ca_file: must name the CA that signed the broker's certificate when tls.enabled is true");
  EXPECT_EQ(errorOf({{"tls", {{"verify", true}}}}), "server.fleet.tls.verify: unknown field");
  EXPECT_EQ(errorOf({{"password_file", "no-such-file"}}), "server.fleet.password_file: no such file '/tmp/no-such-file'");
}

TEST(FleetConfig, FilesAreRelativeToTheConfigsFolderAndTheKeyGoesWithTheCertificate) {
  TempDir dir;
  for (const char* name : {"ca.pem", "crane.pem", "crane.key"}) std::ofstream(dir.file(name)) << "x\n";
  std::ofstream(dir.file("password")) << "\n";
  const FleetConfig c = parseFleetConfig(
      {{"tls", {{"enabled", true}, {"ca_file", "ca.pem"}, {"cert_file", "crane.pem"}, {"key_file", "crane.key"}}}}, "fleet",
      dir.path());
  EXPECT_EQ(c.tls.ca_file, dir.file("ca.pem"));
  EXPECT_EQ(c.tls.key_file, dir.file("crane.key"));
  EXPECT_EQ(errorOf({{"tls", {{"enabled", true}, {"ca_file", "ca.pem"}, {"cert_file", "crane.pem"}}}}, dir.path()),
            "server.fleet.tls.key_file: cert_file and key_file go together");
  EXPECT_EQ(errorOf({{"password_file", "password"}}, dir.path()),
            "server.fleet.password_file: '" + dir.file("password") + "' holds no password on its first line");
}
