// The service's configuration: the shipped file loads, and every kind of mistake is
// refused with the field's path, before anything starts.
#include <filesystem>
#include <fstream>
#include <set>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "control/crane/parameters.hpp"
#include "server/configuration.hpp"
#include "server/server_config.hpp"

namespace craneassist::server {
namespace {

const std::string kConfigDir = std::string(CRANEASSIST_SOURCE_DIR) + "/deploy/config";

nlohmann::json shipped() {
  std::ifstream in(kConfigDir + "/server.json");
  return nlohmann::json::parse(in);
}

// The error message of parsing j, or "" when it parses.
std::string errorOf(const nlohmann::json& j) {
  try {
    parseServerConfig(j, kConfigDir);
  } catch (const crane::ConfigError& e) {
    return e.what();
  }
  return "";
}

TEST(ServerConfig, ShippedFileLoadsWithItsDocumentedDefaults) {
  const ServerConfig c = loadServerConfig(kConfigDir + "/server.json");
  EXPECT_EQ(c.bind_address, "127.0.0.1");
  EXPECT_EQ(c.port, 8080);
  EXPECT_EQ(c.backend, "sim");
  EXPECT_DOUBLE_EQ(c.control_hz, 10);
  EXPECT_DOUBLE_EQ(c.operator_heartbeat_s, 0.5);
  EXPECT_DOUBLE_EQ(c.joint_feedback_s, 0.2);
  EXPECT_DOUBLE_EQ(c.hello_timeout_s, 2.0);
  EXPECT_EQ(c.message_bytes, 16u * 1024u);
  EXPECT_EQ(c.viewer_message_bytes, 4096u);
  EXPECT_EQ(c.hello_message_bytes, 2048u);
  EXPECT_EQ(c.max_pending_hello, 128u);
  EXPECT_EQ(c.max_http_connections, 128u);
  EXPECT_EQ(c.operator_reserved_sessions, 2u);
  EXPECT_TRUE(c.allowed_origins.empty()) << "the service's own origins are derived from bind_address and the port";
  EXPECT_TRUE(std::filesystem::path(c.crane_file).is_absolute());
  EXPECT_TRUE(std::filesystem::is_regular_file(c.crane_file));
  ASSERT_FALSE(c.operator_tokens.empty());
  // the CAN frame map sits beside server.json, resolved like the other files
  EXPECT_EQ(c.can_config_file, (std::filesystem::path(kConfigDir) / "can.json").lexically_normal().string());
  EXPECT_DOUBLE_EQ(c.velocity_filter_s, 0.05);
}

TEST(ServerConfig, TheJointCheckAndTheSimulatedFaultsAreReadAndABadEntryIsNamed) {
  const ServerConfig c = loadServerConfig(kConfigDir + "/server.json");
  EXPECT_DOUBLE_EQ(c.joint_check.frozen_s, 0.5);
  EXPECT_DOUBLE_EQ(c.joint_check.jump_margin, 0.05);
  EXPECT_TRUE(c.sim_faults.empty()) << "the shipped simulation injects nothing";
  nlohmann::json j = shipped();
  j["backend"]["sim"]["faults"] = nlohmann::json::parse(R"([{"kind": "joint_jump", "t": 5, "joint": "arm", "offset": 0.2}])");
  const ServerConfig f = parseServerConfig(j, kConfigDir);
  ASSERT_EQ(f.sim_faults.size(), 1u);
  EXPECT_EQ(f.sim_faults[0].joint, crane::kArm);
  j["backend"]["sim"]["faults"][0]["joint"] = "wrist";
  EXPECT_NE(errorOf(j).find("server.backend.sim.faults[0].joint: unknown joint 'wrist'"), std::string::npos) << errorOf(j);
  j = shipped();
  j["watchdogs"]["joint_check"]["jump_rate_factor"] = 0.5;
  EXPECT_NE(errorOf(j).find("server.watchdogs.joint_check.jump_rate_factor: must be at least 1"), std::string::npos)
      << errorOf(j);
  j = shipped();
  j["watchdogs"]["joint_check"]["frozen_after"] = 1;
  EXPECT_NE(errorOf(j).find("frozen_after: unknown field"), std::string::npos) << errorOf(j);
}

TEST(ServerConfig, AWebRootThatHoldsTheConfigurationIsRefused) {
  // The web root is served over HTTP: a root above the configuration would serve the
  // tokens (the hole an absolute request path once opened).
  const std::string dir = ::testing::TempDir() + "/craneassist_cfg_in_webroot";
  std::filesystem::create_directories(dir);
  for (const char* f : {"crane.json", "mpc.json", "navigator.json", "perception.json", "can.json"}) {
    std::filesystem::copy_file(kConfigDir + "/" + f, dir + "/" + f, std::filesystem::copy_options::overwrite_existing);
  }
  nlohmann::json j = shipped();
  j["web_root"] = ".";
  j["backend"]["sim"].erase("scene");
  std::ofstream(dir + "/server.json") << j.dump();
  try {
    loadServerConfig(dir + "/server.json");
    ADD_FAILURE() << "a web root holding server.json was accepted";
  } catch (const crane::ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("server.web_root: must not hold configuration files"), std::string::npos)
        << e.what();
  }
  std::filesystem::remove_all(dir);
}

TEST(ServerConfig, LimitsThatNeedMoreDescriptorsThanOpenFilesAreRefused) {
  nlohmann::json j = shipped();
  j["limits"]["open_files"] = 256;
  EXPECT_NE(errorOf(j).find("server.limits.open_files: must be at least"), std::string::npos) << errorOf(j);
  j = shipped();
  j["limits"]["operator_reserved_sessions"] = j["limits"]["max_sessions"];
  EXPECT_NE(errorOf(j).find("server.limits.operator_reserved_sessions"), std::string::npos) << errorOf(j);
  j = shipped();
  j["watchdogs"]["holder_ping_s"] = 1.5;
  EXPECT_NE(errorOf(j).find("server.watchdogs.holder_ping_s: must be at most half of authority_lease_s"),
            std::string::npos)
      << errorOf(j);
}

TEST(ServerConfig, APortThatIsNotANumberIsNamed) {
  nlohmann::json j = shipped();
  j["port"] = "x";
  EXPECT_NE(errorOf(j).find("server.port: must be a number"), std::string::npos) << errorOf(j);
  j["port"] = 70000;
  EXPECT_NE(errorOf(j).find("server.port"), std::string::npos);
}

TEST(ServerConfig, AnUnknownFieldIsRefusedNotIgnored) {
  nlohmann::json j = shipped();
  j["watchdogs"]["heartbeat_timeout"] = 1.0;  // a typo of operator_heartbeat_s
  EXPECT_NE(errorOf(j).find("server.watchdogs.heartbeat_timeout: unknown field"), std::string::npos) << errorOf(j);
}

TEST(ServerConfig, ShortOrSharedTokensAreRefused) {
  nlohmann::json j = shipped();
  j["tokens"]["operator"] = {"short"};
  EXPECT_NE(errorOf(j).find("server.tokens.operator[0]: a token must have at least 16 characters"), std::string::npos) << errorOf(j);
  j = shipped();
  j["tokens"]["viewer"] = j["tokens"]["operator"];
  EXPECT_NE(errorOf(j).find("must not open both roles"), std::string::npos);
  j = shipped();
  j["tokens"]["operator"] = nlohmann::json::array();
  EXPECT_NE(errorOf(j).find("server.tokens.operator: must not be empty"), std::string::npos);
}

TEST(ServerConfig, HashedTokensAreReadBesidePlainOnesAndABadHashIsNamed) {
  const std::string token = newToken();
  nlohmann::json j = shipped();
  j["tokens"]["viewer"].push_back(storedTokenJson(hashedToken(token, "office")));
  const ServerConfig c = parseServerConfig(j, kConfigDir);
  ASSERT_EQ(c.viewer_tokens.size(), 2u);
  EXPECT_EQ(plainTokenCount(c.viewer_tokens), 1u);
  EXPECT_EQ(c.viewer_tokens[1].label, "office");
  EXPECT_TRUE(tokenOpens(c.viewer_tokens, token));
  EXPECT_FALSE(tokenOpens(c.operator_tokens, token));
  // A plain token of one role that the other role's hash opens: refused.
  j = shipped();
  j["tokens"]["viewer"].push_back(storedTokenJson(hashedToken(j["tokens"]["operator"][0].get<std::string>(), "")));
  EXPECT_NE(errorOf(j).find("must not open both roles"), std::string::npos) << errorOf(j);
  const auto bad = [&](const char* field, const nlohmann::json& value) {
    nlohmann::json k = shipped();
    nlohmann::json entry = storedTokenJson(hashedToken(token, "x"));
    entry[field] = value;
    k["tokens"]["operator"].push_back(entry);
    return errorOf(k);
  };
  EXPECT_NE(bad("salt", "abc").find("server.tokens.operator[1].salt: must be 32 hexadecimal digits"), std::string::npos);
  EXPECT_NE(bad("sha256", std::string(64, 'g')).find("server.tokens.operator[1].sha256: must be 64 hexadecimal digits"),
            std::string::npos);
  EXPECT_NE(bad("hash", "x").find("server.tokens.operator[1].hash: unknown field"), std::string::npos) << bad("hash", "x");
  nlohmann::json k = shipped();
  k["tokens"]["operator"].push_back(42);
  EXPECT_NE(errorOf(k).find("server.tokens.operator[1]: must be a token"), std::string::npos) << errorOf(k);
}

TEST(Tokens, NewTokensAreDistinct43CharacterBase64UrlAndOnlyTheExactTokenOpensItsHash) {
  std::set<std::string> seen;
  for (int i = 0; i < 200; ++i) {
    const std::string t = newToken();
    ASSERT_EQ(t.size(), 43u);
    EXPECT_EQ(t.find_first_not_of("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_"), std::string::npos) << t;
    EXPECT_TRUE(seen.insert(t).second) << "a token came twice";
  }
  const std::string t = newToken();
  const StoredToken a = hashedToken(t, ""), b = hashedToken(t, "");
  EXPECT_NE(a.salt, b.salt) << "one salt per token";
  EXPECT_NE(a.sha256, b.sha256) << "the same token hashed twice looks different";
  const std::vector<StoredToken> stored{plainToken("cab-operator-token-change-me"), a};
  EXPECT_TRUE(tokenOpens(stored, t));
  EXPECT_TRUE(tokenOpens(stored, "cab-operator-token-change-me"));
  EXPECT_FALSE(tokenOpens(stored, t.substr(0, 42)));
  EXPECT_FALSE(tokenOpens(stored, t + "x"));
  EXPECT_FALSE(tokenOpens(stored, "cab-operator-token-change-mE"));
  EXPECT_FALSE(tokenOpens(stored, ""));
  EXPECT_FALSE(tokenOpens({}, t));
  // Round trip through JSON: the same salt and hash, and no clear text.
  const nlohmann::json j = storedTokenJson(a);
  EXPECT_EQ(j.dump().find(t), std::string::npos);
  const StoredToken back = parseStoredToken(j, "t");
  EXPECT_EQ(back.salt, a.salt);
  EXPECT_EQ(back.sha256, a.sha256);
  EXPECT_TRUE(tokenOpens({back}, t));
  EXPECT_THROW(firstPlainToken({a}), std::runtime_error);
  EXPECT_EQ(firstPlainToken(stored), "cab-operator-token-change-me");
}

TEST(ServerConfig, PlainHttpOnlyOnLoopbackAndTlsNeedsBothFiles) {
  nlohmann::json j = shipped();
  ASSERT_FALSE(j.contains("tls")) << "the shipped file serves plain HTTP on loopback";
  EXPECT_FALSE(parseServerConfig(j, kConfigDir).tls());
  for (const char* open : {"0.0.0.0", "192.168.4.1", "::"}) {
    j["bind_address"] = open;
    EXPECT_NE(errorOf(j).find("server.tls: missing: plain HTTP is allowed only on a loopback bind_address"), std::string::npos)
        << open << ": " << errorOf(j);
  }
  j["bind_address"] = "::1";
  EXPECT_EQ(errorOf(j), "");
  // Any files will do for the parser (the listener loads and checks them at start).
  j["bind_address"] = "0.0.0.0";
  j["tls"] = {{"certificate", "crane.json"}, {"private_key", "mpc.json"}};
  const ServerConfig c = parseServerConfig(j, kConfigDir);
  EXPECT_TRUE(c.tls());
  EXPECT_EQ(c.tls_certificate, kConfigDir + "/crane.json");
  j["tls"]["private_key"] = "no-such.key";
  EXPECT_NE(errorOf(j).find("server.tls.private_key: no such file"), std::string::npos) << errorOf(j);
  j["tls"] = {{"certificate", "crane.json"}};
  EXPECT_NE(errorOf(j).find("server.tls.private_key: missing"), std::string::npos) << errorOf(j);
}

TEST(ServerConfig, TheBlackBoxIsShippedOnAndItsFieldsAreChecked) {
  nlohmann::json j = shipped();
  const ServerConfig c = parseServerConfig(j, kConfigDir);
  ASSERT_TRUE(c.blackbox.has_value());
  EXPECT_EQ(c.blackbox->path, "/var/lib/craneassist/blackbox.db");
  EXPECT_DOUBLE_EQ(c.blackbox->max_mib, 256);
  EXPECT_EQ(c.blackbox->files, 4);
  EXPECT_DOUBLE_EQ(c.blackbox->ack_wait_s, 0.2);
  j["blackbox"]["path"] = "box.db";
  EXPECT_EQ(parseServerConfig(j, kConfigDir).blackbox->path, kConfigDir + "/box.db") << "relative to the file's folder";
  j["blackbox"]["files"] = 0;
  EXPECT_NE(errorOf(j).find("server.blackbox.files"), std::string::npos) << errorOf(j);
  j = shipped();
  j["blackbox"]["ack_wait_s"] = 30;
  EXPECT_NE(errorOf(j).find("server.blackbox.ack_wait_s: must be at most 5 s"), std::string::npos) << errorOf(j);
  j = shipped();
  j["blackbox"].erase("max_mib");
  EXPECT_NE(errorOf(j).find("server.blackbox.max_mib: missing"), std::string::npos) << errorOf(j);
  j = shipped();
  j.erase("blackbox");
  EXPECT_FALSE(parseServerConfig(j, kConfigDir).blackbox.has_value());
}

TEST(ServerConfig, TheRecordingsRatesAreShippedAndChecked) {
  nlohmann::json j = shipped();
  const RecordingConfig r = parseServerConfig(j, kConfigDir).recording;
  EXPECT_DOUBLE_EQ(r.max_file_mib, 256);
  EXPECT_EQ(r.max_files, 16);
  EXPECT_DOUBLE_EQ(r.cloud_hz, 1);
  EXPECT_EQ(r.cloud_max_points, 5000);
  EXPECT_DOUBLE_EQ(r.edf_hz, 0.5);
  EXPECT_DOUBLE_EQ(r.edf_z, 1.0);
  EXPECT_TRUE(parseServerConfig(j, kConfigDir).record_dir.empty()) << "recording is the command line's choice (--record)";
  j["recording"]["max_file_mib"] = 0.5;
  EXPECT_NE(errorOf(j).find("server.recording.max_file_mib: must be at least 1 MiB"), std::string::npos) << errorOf(j);
  j = shipped();
  j["recording"]["cloud_hz"] = 11;
  EXPECT_NE(errorOf(j).find("server.recording.cloud_hz: must be at most 10 Hz"), std::string::npos) << errorOf(j);
  j = shipped();
  j["recording"]["edf_z"] = 40;
  EXPECT_NE(errorOf(j).find("server.recording.edf_z"), std::string::npos) << errorOf(j);
  j = shipped();
  j["recording"]["speed"] = 1;
  EXPECT_NE(errorOf(j).find("server.recording.speed: unknown field"), std::string::npos) << errorOf(j);
  j = shipped();
  j.erase("recording");
  EXPECT_EQ(parseServerConfig(j, kConfigDir).recording.max_files, RecordingConfig{}.max_files) << "absent: the defaults";
}

TEST(ServerConfig, TheFoxgloveViewIsShippedOnWithItsBoundsChecked) {
  nlohmann::json j = shipped();
  const FoxgloveConfig f = parseServerConfig(j, kConfigDir).foxglove;
  EXPECT_TRUE(f.enabled);
  EXPECT_EQ(f.max_sessions, 8);
  EXPECT_DOUBLE_EQ(f.cloud_hz, 1);
  EXPECT_EQ(f.cloud_max_points, 5000);
  EXPECT_DOUBLE_EQ(f.edf_hz, 0.5);
  EXPECT_DOUBLE_EQ(f.edf_z, 1.0);
  j["foxglove"]["max_sessions"] = 0;
  EXPECT_NE(errorOf(j).find("server.foxglove.max_sessions: must be a whole number in [1, 64]"), std::string::npos) << errorOf(j);
  j = shipped();
  j["foxglove"]["edf_hz"] = 20;
  EXPECT_NE(errorOf(j).find("server.foxglove.edf_hz: must be at most 10 Hz"), std::string::npos) << errorOf(j);
  j = shipped();
  j["foxglove"]["publish"] = true;
  EXPECT_NE(errorOf(j).find("server.foxglove.publish: unknown field"), std::string::npos) << errorOf(j);
}

TEST(ServerConfig, TheFleetIsShippedOffAndItsErrorsNameTheirField) {
  nlohmann::json j = shipped();
  const fleet::FleetConfig f = parseServerConfig(j, kConfigDir).fleet;
  EXPECT_FALSE(f.enabled);
  EXPECT_EQ(f.crane_id, "crane-01");
  EXPECT_EQ(f.port, 1883);
  EXPECT_DOUBLE_EQ(f.status_hz, 1.0);
  EXPECT_EQ(f.event_hold, 1000u);
  j["fleet"]["crane_id"] = "crane/01";  // a topic separator
  EXPECT_NE(errorOf(j).find("server.fleet.crane_id: must be 1 to 64 of A-Z a-z 0-9 _ -"), std::string::npos) << errorOf(j);
  j = shipped();
  j["fleet"]["password_file"] = "no-such-password-file";
  EXPECT_NE(errorOf(j).find("server.fleet.password_file: no such file"), std::string::npos) << errorOf(j);
  j = shipped();
  j["fleet"]["retain_events"] = true;
  EXPECT_NE(errorOf(j).find("server.fleet.retain_events: unknown field"), std::string::npos) << errorOf(j);
}

TEST(ServerConfig, MissingFilesAndBadBackendAreNamed) {
  nlohmann::json j = shipped();
  j["backend"]["crane"] = "no_such_crane.json";
  EXPECT_NE(errorOf(j).find("server.backend.crane: no such file"), std::string::npos) << errorOf(j);
  j = shipped();
  j["backend"]["kind"] = "simulated";
  EXPECT_NE(errorOf(j).find("server.backend.kind"), std::string::npos);
}

TEST(ServerConfig, TheCraneBackendsCanConfigIsRequiredAndMustBeAFile) {
  nlohmann::json j = shipped();
  j["backend"]["crane_io"].erase("can_config");
  EXPECT_NE(errorOf(j).find("server.backend.crane_io.can_config: missing"), std::string::npos) << errorOf(j);
  j = shipped();
  j["backend"]["crane_io"]["can_config"] = 5;
  EXPECT_NE(errorOf(j).find("server.backend.crane_io.can_config: must be a string"), std::string::npos) << errorOf(j);
  j = shipped();
  j["backend"]["crane_io"]["can_config"] = "no_such_can.json";
  EXPECT_NE(errorOf(j).find("server.backend.crane_io.can_config: no such file"), std::string::npos) << errorOf(j);
  j = shipped();
  j["backend"]["crane_io"]["can_map"] = "can.json";  // a misspelt second key
  EXPECT_NE(errorOf(j).find("server.backend.crane_io.can_map: unknown field"), std::string::npos) << errorOf(j);
}

TEST(ServerConfig, LiveLidarsReplaceTheReplayDirectoryAndEachEntryIsChecked) {
  const nlohmann::json avia = {{"mount", "column_avia_left"}, {"model", "avia"}, {"broadcast_code", "0TFDG3U99101431"},
                               {"host_ip", "192.168.1.50"}, {"cmd_port", 55501}, {"data_port", 56001}};
  nlohmann::json j = shipped();
  auto& io = j["backend"]["crane_io"];
  io["lidars"] = nlohmann::json::array({avia});
  EXPECT_NE(errorOf(j).find("give exactly one of replay_dir (recorded .pcd files) and lidars"), std::string::npos) << errorOf(j);
  io.erase("replay_dir");
  io.erase("replay_hz");
  ASSERT_EQ(errorOf(j), "");
  const ServerConfig c = parseServerConfig(j, kConfigDir);
  ASSERT_EQ(c.lidars.size(), 1u);
  EXPECT_EQ(c.lidars[0].mount, "column_avia_left");
  EXPECT_EQ(c.lidars[0].discovery_port, 55000);
  EXPECT_TRUE(c.replay_dir.empty());

  io["lidars"][0]["broadcast_code"] = "short";
  EXPECT_NE(errorOf(j).find("lidars[0].broadcast_code: must be 15 characters"), std::string::npos) << errorOf(j);
  io["lidars"][0]["device_ip"] = "192.168.1.3";
  EXPECT_NE(errorOf(j).find("give exactly one of broadcast_code and device_ip"), std::string::npos) << errorOf(j);
  io["lidars"][0].erase("broadcast_code");
  EXPECT_EQ(errorOf(j), "");
  io["lidars"][0]["model"] = "ouster";
  EXPECT_NE(errorOf(j).find("lidars[0].model: must be \"avia\" (the Livox SDK 1 protocol) or \"mid360\" (SDK 2)"),
            std::string::npos) << errorOf(j);
  io["lidars"][0]["model"] = "avia";
  io["lidars"][0]["host_ip"] = "192.168.1.500";
  EXPECT_NE(errorOf(j).find("lidars[0].host_ip: '192.168.1.500' is not an IPv4 address"), std::string::npos) << errorOf(j);
  io["lidars"] = nlohmann::json::array({avia, avia});
  EXPECT_NE(errorOf(j).find("lidars[1].mount: 'column_avia_left' is named twice"), std::string::npos) << errorOf(j);
  nlohmann::json second = avia;
  second["mount"] = "column_avia_top";
  second["cmd_port"] = 56001;
  io["lidars"] = nlohmann::json::array({avia, second});
  EXPECT_NE(errorOf(j).find("port 56001 is another LiDAR's"), std::string::npos) << errorOf(j);
  io["lidars"][1]["cmd_port"] = 55502;
  io["lidars"][1]["data_port"] = 56002;
  EXPECT_EQ(errorOf(j), "");
  io["lidars"][1]["spare"] = 1;
  EXPECT_NE(errorOf(j).find("lidars[1].spare: unknown field"), std::string::npos) << errorOf(j);
}

TEST(ServerConfig, AMid360EntryIsNamedByItsSerialAndKeepsItsPortsApart) {
  const nlohmann::json avia = {{"mount", "column_avia_left"}, {"model", "avia"}, {"broadcast_code", "0TFDG3U99101431"},
                               {"host_ip", "192.168.1.50"}, {"cmd_port", 55501}, {"data_port", 56001}};
  const nlohmann::json mid = {{"mount", "boom_mid360"}, {"model", "mid360"}, {"serial", "47MDL9T0020193"},
                              {"host_ip", "192.168.1.50"}, {"cmd_port", 56101}, {"data_port", 56301}};
  nlohmann::json j = shipped();
  auto& io = j["backend"]["crane_io"];
  io.erase("replay_dir");
  io.erase("replay_hz");
  io["lidars"] = nlohmann::json::array({avia, mid});
  ASSERT_EQ(errorOf(j), "");
  const ServerConfig c = parseServerConfig(j, kConfigDir);
  ASSERT_EQ(c.lidars.size(), 2u);
  EXPECT_EQ(c.lidars[1].model, "mid360");
  EXPECT_EQ(c.lidars[1].serial, "47MDL9T0020193");
  EXPECT_EQ(c.lidars[1].discovery_port, 56000);
  EXPECT_EQ(c.lidars[1].push_port, 56201);
  EXPECT_EQ(c.lidars[1].imu_port, 56401);
  EXPECT_EQ(c.lidars[1].discovery_target, "255.255.255.255");
  io["lidars"][1]["broadcast_code"] = "0TFDG3U99101431";
  EXPECT_NE(errorOf(j).find("lidars[1].broadcast_code: a Mid-360 is named by its serial"), std::string::npos) << errorOf(j);
  io["lidars"][1].erase("broadcast_code");
  io["lidars"][1]["serial"] = "47MDL9T0020193-TOO-LONG";
  EXPECT_NE(errorOf(j).find("lidars[1].serial: must be at most 16 characters"), std::string::npos) << errorOf(j);
  io["lidars"][1]["serial"] = "47MDL9T0020193";
  io["lidars"][1]["push_port"] = 56001;  // the Avia's data port
  EXPECT_NE(errorOf(j).find("port 56001 is another LiDAR's"), std::string::npos) << errorOf(j);
  io["lidars"][1]["push_port"] = 56201;
  io["lidars"][1]["discovery_target"] = "broadcast";
  EXPECT_NE(errorOf(j).find("lidars[1].discovery_target: 'broadcast' is not an IPv4 address"), std::string::npos) << errorOf(j);
  // The mount must carry the model the entry drives (configuration.cpp, across files).
  io["lidars"][1]["discovery_target"] = "192.168.1.255";
  io["lidars"][1]["mount"] = "column_avia_top";
  ServerConfig wrong = parseServerConfig(j, kConfigDir);
  wrong.backend = "crane";
  try {
    (void)loadConfiguration(wrong);
    ADD_FAILURE() << "a Mid-360 entry on an Avia mount was accepted";
  } catch (const crane::ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("'column_avia_top' carries model \"avia\" in "), std::string::npos) << e.what();
  }
}

TEST(ServerConfig, TheJointRateFilterMustBeANonNegativeTimeOfAtMostOneSecond) {
  nlohmann::json j = shipped();
  j["backend"]["crane_io"].erase("velocity_filter_s");
  EXPECT_NE(errorOf(j).find("server.backend.crane_io.velocity_filter_s: missing"), std::string::npos) << errorOf(j);
  j["backend"]["crane_io"]["velocity_filter_s"] = -0.01;
  EXPECT_NE(errorOf(j).find("server.backend.crane_io.velocity_filter_s: must be >= 0"), std::string::npos) << errorOf(j);
  j["backend"]["crane_io"]["velocity_filter_s"] = 2.0;
  EXPECT_NE(errorOf(j).find("server.backend.crane_io.velocity_filter_s: must be <= 1"), std::string::npos) << errorOf(j);
  j["backend"]["crane_io"]["velocity_filter_s"] = 0;
  EXPECT_EQ(errorOf(j), "");
}

TEST(ServerConfig, AuthorityLeaseShorterThanTheHeartbeatWatchdogIsRefused) {
  nlohmann::json j = shipped();
  j["watchdogs"]["authority_lease_s"] = 0.2;
  EXPECT_NE(errorOf(j).find("server.watchdogs.authority_lease_s: must be at least operator_heartbeat_s"),
            std::string::npos);
}

TEST(ServerConfig, ABadFileNamesTheFileAndTheLine) {
  const std::string path = testing::TempDir() + "/broken_server.json";
  std::ofstream(path) << "{\n  \"port\": 8080,\n  oops\n}\n";
  try {
    loadServerConfig(path);
    FAIL() << "a broken file loaded";
  } catch (const crane::ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("line 3"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace craneassist::server
