#include "server/server_config.hpp"

#include <filesystem>

#include <boost/asio/ip/address.hpp>
#include <boost/asio/ip/address_v4.hpp>
#include <nlohmann/json.hpp>

#include "control/crane/json_reader.hpp"
#include "control/sim/faults.hpp"
#include "server/net/static_files.hpp"

namespace craneassist::server {

namespace fs = std::filesystem;
using config::fail;
using config::Reader;

namespace {

std::string resolve(const std::string& base_dir, const std::string& path) {
  if (path.empty()) return path;
  const fs::path p(path);
  return p.is_absolute() ? p.string() : (fs::path(base_dir) / p).lexically_normal().string();
}

std::string existingFile(Reader& r, const std::string& key, const std::string& base_dir) {
  const std::string path = resolve(base_dir, r.string(key));
  if (!fs::is_regular_file(path)) fail(r.pathOf(key), "no such file '" + path + "'");
  return path;
}

std::vector<std::string> stringList(Reader& r, const std::string& key, bool allow_empty) {
  const nlohmann::json& v = r.at(key);
  if (!v.is_array()) fail(r.pathOf(key), "must be an array of strings");
  std::vector<std::string> out;
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (!v[i].is_string() || v[i].get<std::string>().empty()) {
      fail(r.pathOf(key) + "[" + std::to_string(i) + "]", "must be a non-empty string");
    }
    out.push_back(v[i].get<std::string>());
  }
  if (out.empty() && !allow_empty) fail(r.pathOf(key), "must not be empty");
  return out;
}

double rate(Reader& r, const std::string& key, double max) {
  const double v = r.positive(key);
  if (v > max) fail(r.pathOf(key), "must be <= " + Reader::fmt(max) + " (got " + Reader::fmt(v) + ")");
  return v;
}

std::size_t count(Reader& r, const std::string& key, double min, double max) {
  const double v = r.number(key);
  if (v != std::floor(v) || v < min || v > max) {
    fail(r.pathOf(key), "must be a whole number in [" + Reader::fmt(min) + ", " + Reader::fmt(max) + "]");
  }
  return static_cast<std::size_t>(v);
}

// The point clouds' and distance-field slices' rates and sizes, which a recording
// (RecordingConfig) and the Foxglove view (FoxgloveConfig) both have.
template <class Settings>
void readCloudAndSliceRates(Reader& r, Settings& s, double max_points) {
  s.cloud_hz = r.nonNegative("cloud_hz");
  if (s.cloud_hz > 10) fail(r.pathOf("cloud_hz"), "must be at most 10 Hz (the sensors' frame rate)");
  s.cloud_max_points = static_cast<int>(count(r, "cloud_max_points", 1, max_points));
  s.edf_hz = r.nonNegative("edf_hz");
  if (s.edf_hz > 10) fail(r.pathOf("edf_hz"), "must be at most 10 Hz (the field's update rate)");
  s.edf_z = r.number("edf_z");
  if (s.edf_z < -10 || s.edf_z > 30) fail(r.pathOf("edf_z"), "must be in [-10, 30] m");
}

}  // namespace

ServerConfig parseServerConfig(const nlohmann::json& j, const std::string& base_dir) {
  Reader r(j, "server");
  ServerConfig c;
  c.bind_address = r.string("bind_address");
  c.port = static_cast<int>(count(r, "port", 0, 65535));
  c.allowed_origins = stringList(r, "allowed_origins", true);
  c.web_root = resolve(base_dir, r.string("web_root"));
  if (r.has("tls")) {
    Reader tr(r.at("tls"), r.pathOf("tls"));
    c.tls_certificate = existingFile(tr, "certificate", base_dir);
    c.tls_private_key = existingFile(tr, "private_key", base_dir);
  } else {
    // Plain HTTP carries the tokens and every command in clear: only where no other
    // machine can listen.
    boost::system::error_code ec;
    const boost::asio::ip::address a = boost::asio::ip::make_address(c.bind_address, ec);
    if (ec) fail(r.pathOf("bind_address"), "must be an IP address (got '" + c.bind_address + "')");
    if (!a.is_loopback()) {
      fail(r.pathOf("tls"), "missing: plain HTTP is allowed only on a loopback bind_address (127.0.0.1, ::1), not on '" +
                                c.bind_address + "'; give a certificate and its key (deploy/make-cert.sh makes one)");
    }
  }
  {
    const nlohmann::json& t = r.at("tokens");
    Reader tr(t, r.pathOf("tokens"));
    auto tokens = [&](const std::string& role, bool allow_empty) {
      const nlohmann::json& v = tr.at(role);
      if (!v.is_array()) fail(tr.pathOf(role), "must be an array of tokens");
      std::vector<StoredToken> out;
      for (std::size_t i = 0; i < v.size(); ++i) {
        out.push_back(parseStoredToken(v[i], tr.pathOf(role) + "[" + std::to_string(i) + "]"));
      }
      if (out.empty() && !allow_empty) fail(tr.pathOf(role), "must not be empty");
      return out;
    };
    c.operator_tokens = tokens("operator", false);
    c.viewer_tokens = tokens("viewer", true);
    // A plain token must not open the other role too (two hashed ones cannot be compared;
    // token add makes them from random bytes).
    for (const auto& [mine, other] : {std::pair{&c.operator_tokens, &c.viewer_tokens}, std::pair{&c.viewer_tokens, &c.operator_tokens}}) {
      for (const StoredToken& t : *mine) {
        if (t.plain && tokenOpens(*other, *t.plain)) fail(r.pathOf("tokens"), "a token must not open both roles");
      }
    }
  }
  if (r.has("blackbox")) {
    Reader br(r.at("blackbox"), r.pathOf("blackbox"));
    BlackBoxConfig b;
    b.path = resolve(base_dir, br.string("path"));
    if (b.path.empty()) fail(br.pathOf("path"), "must name a file");
    b.max_mib = br.positive("max_mib");
    b.files = static_cast<int>(count(br, "files", 1, 100));
    b.ack_wait_s = br.positive("ack_wait_s");
    if (b.ack_wait_s > 5) fail(br.pathOf("ack_wait_s"), "must be at most 5 s (an ack that waits longer looks lost)");
    c.blackbox = b;
  }
  if (r.has("recording")) {
    Reader rr(r.at("recording"), r.pathOf("recording"));
    RecordingConfig& rc = c.recording;
    rc.max_file_mib = rr.positive("max_file_mib");
    if (rc.max_file_mib < 1) fail(rr.pathOf("max_file_mib"), "must be at least 1 MiB (a file holds whole chunks of 1 MiB)");
    rc.max_files = static_cast<int>(count(rr, "max_files", 0, 100000));
    readCloudAndSliceRates(rr, rc, 1000000);
  }
  if (r.has("foxglove")) {
    Reader fr(r.at("foxglove"), r.pathOf("foxglove"));
    FoxgloveConfig& fc = c.foxglove;
    fc.enabled = fr.boolean("enabled");
    fc.max_sessions = static_cast<int>(count(fr, "max_sessions", 1, 64));
    readCloudAndSliceRates(fr, fc, 100000);
  }
  if (r.has("fleet")) {
    // Parsed by the fleet module, which refuses its own unknown keys and names the field.
    const nlohmann::json& f = r.at("fleet");
    try {
      c.fleet = fleet::parseFleetConfig(f, r.pathOf("fleet"), base_dir);
    } catch (const fleet::ConfigError& e) {
      throw crane::ConfigError(e.what());
    }
  }
  {
    Reader rr(r.at("rates"), r.pathOf("rates"));
    c.control_hz = rate(rr, "control_hz", 100);
    c.status_hz = rate(rr, "status_hz", 50);
    c.max_stream_hz = rate(rr, "max_stream_hz", 50);
    c.map_preview_hz = rate(rr, "map_preview_hz", 10);
    if (c.status_hz > c.max_stream_hz) fail(rr.pathOf("status_hz"), "must not exceed max_stream_hz");
  }
  {
    Reader w(r.at("watchdogs"), r.pathOf("watchdogs"));
    c.operator_heartbeat_s = w.positive("operator_heartbeat_s");
    c.joint_feedback_s = w.positive("joint_feedback_s");
    c.joystick_s = w.positive("joystick_s");
    c.lidar_s = w.positive("lidar_s");
    c.hello_timeout_s = w.positive("hello_timeout_s");
    c.authority_lease_s = w.positive("authority_lease_s");
    c.shutdown_timeout_s = w.positive("shutdown_timeout_s");
    if (c.authority_lease_s < c.operator_heartbeat_s) {
      fail(w.pathOf("authority_lease_s"), "must be at least operator_heartbeat_s");
    }
    c.joint_check = assist::parseJointCheckConfig(w.at("joint_check"), w.pathOf("joint_check"));
    c.holder_ping_s = w.positive("holder_ping_s");
    if (c.holder_ping_s * 2 > c.authority_lease_s) {
      fail(w.pathOf("holder_ping_s"), "must be at most half of authority_lease_s (two pings per lease)");
    }
  }
  {
    Reader l(r.at("limits"), r.pathOf("limits"));
    c.message_bytes = count(l, "message_bytes", 1024, 16 * 1024 * 1024);
    c.viewer_message_bytes = count(l, "viewer_message_bytes", 512, 16 * 1024 * 1024);
    c.hello_message_bytes = count(l, "hello_message_bytes", 256, 64 * 1024);
    c.commands_per_s = l.positive("commands_per_s");
    c.command_burst = l.positive("command_burst");
    c.frames_per_s = l.positive("frames_per_s");
    c.frame_burst = l.positive("frame_burst");
    c.viewer_frames_per_s = l.positive("viewer_frames_per_s");
    c.viewer_frame_burst = l.positive("viewer_frame_burst");
    c.queue_messages = count(l, "queue_messages", 8, 100000);
    c.write_stall_s = l.positive("write_stall_s");
    c.max_sessions = count(l, "max_sessions", 1, 10000);
    c.operator_reserved_sessions = count(l, "operator_reserved_sessions", 1, 100);
    if (c.operator_reserved_sessions >= c.max_sessions) {
      fail(l.pathOf("operator_reserved_sessions"), "must be below max_sessions (viewers need a slot too)");
    }
    c.max_pending_hello = count(l, "max_pending_hello", 1, 10000);
    c.max_pending_per_address = count(l, "max_pending_per_address", 1, 10000);
    c.max_http_connections = count(l, "max_http_connections", 1, 100000);
    c.max_http_per_address = count(l, "max_http_per_address", 1, 100000);
    c.max_connections_per_address = count(l, "max_connections_per_address", 2, 100000);
    c.http_request_timeout_s = l.positive("http_request_timeout_s");
    c.hello_backoff_s = l.positive("hello_backoff_s");
    c.hello_backoff_max_s = l.positive("hello_backoff_max_s");
    if (c.hello_backoff_max_s < c.hello_backoff_s) fail(l.pathOf("hello_backoff_max_s"), "must be at least hello_backoff_s");
    c.hello_failures_forget_s = l.positive("hello_failures_forget_s");
    c.client_events_per_s = l.positive("client_events_per_s");
    c.client_event_burst = l.positive("client_event_burst");
    c.open_files = count(l, "open_files", 64, 1048576);
    // Every connection is a descriptor; the service needs some of its own (files, CAN, logs).
    const std::size_t needed = c.max_sessions + c.max_pending_hello + c.max_http_connections + 64;
    if (c.open_files < needed) {
      fail(l.pathOf("open_files"), "must be at least max_sessions + max_pending_hello + max_http_connections + 64 = " +
                                       std::to_string(needed));
    }
    c.map_voxels_max = count(l, "map_voxels_max", 100, 10000000);
  }
  {
    Reader b(r.at("backend"), r.pathOf("backend"));
    c.backend = b.string("kind");
    if (c.backend != "sim" && c.backend != "crane") fail(b.pathOf("kind"), "must be \"sim\" or \"crane\"");
    c.crane_file = existingFile(b, "crane", base_dir);
    c.mpc_file = existingFile(b, "mpc", base_dir);
    c.navigator_file = existingFile(b, "navigator", base_dir);
    c.perception_file = existingFile(b, "perception", base_dir);
    c.planner_time_budget = b.positive("planner_time_budget_s");
    c.planner_nice = static_cast<int>(count(b, "planner_nice", 0, 19));
    {
      Reader s(b.at("sim"), b.pathOf("sim"));
      if (s.has("scene")) c.scene_file = existingFile(s, "scene", base_dir);
      if (s.has("start_q") && s.has("start_ee")) fail(s.pathOf("start_q"), "give start_q or start_ee, not both");
      if (s.has("start_q")) {
        const auto q = s.vector<7>("start_q");
        c.sim_start_q = std::array<double, 7>{q[0], q[1], q[2], q[3], q[4], q[5], q[6]};
      }
      if (s.has("start_ee")) {
        const auto e = s.vector<4>("start_ee");
        c.sim_start_ee = std::array<double, 4>{e[0], e[1], e[2], e[3]};
      }
      c.sim_seed = count(s, "seed", 0, 1e15);
      if (s.has("faults")) {
        // Sensor indices are checked against the crane's mounts when the backend is made.
        try {
          c.sim_faults = sim::parseFaults(s.at("faults"), s.pathOf("faults"), -1);
        } catch (const sim::FaultError& e) {
          throw crane::ConfigError(e.what());
        }
      }
    }
    {
      Reader cr(b.at("crane_io"), b.pathOf("crane_io"));
      if (cr.has("replay_dir") == cr.has("lidars")) {
        fail(cr.pathOf("replay_dir"), "give exactly one of replay_dir (recorded .pcd files) and lidars (live sensors)");
      }
      if (cr.has("replay_dir")) {
        c.replay_dir = resolve(base_dir, cr.string("replay_dir"));
        c.replay_hz = rate(cr, "replay_hz", 50);
      } else {
        const nlohmann::json& list = cr.at("lidars");
        if (!list.is_array() || list.empty()) fail(cr.pathOf("lidars"), "must be a non-empty array");
        for (std::size_t i = 0; i < list.size(); ++i) {
          Reader l(list[i], cr.pathOf("lidars") + "[" + std::to_string(i) + "]");
          ServerConfig::LidarEntry e;
          e.mount = l.string("mount");
          e.model = l.string("model");
          if (e.model != "avia" && e.model != "mid360") {
            fail(l.pathOf("model"), "must be \"avia\" (the Livox SDK 1 protocol) or \"mid360\" (SDK 2)");
          }
          const bool mid360 = e.model == "mid360";
          const char* code_key = mid360 ? "serial" : "broadcast_code";
          if (l.has(mid360 ? "broadcast_code" : "serial")) {
            fail(l.pathOf(mid360 ? "broadcast_code" : "serial"), mid360 ? "a Mid-360 is named by its serial" : "an Avia is named by its broadcast_code");
          }
          std::string& code = mid360 ? e.serial : e.broadcast_code;
          if (l.has(code_key)) code = l.string(code_key);
          if (l.has("device_ip")) e.device_ip = l.string("device_ip");
          if (code.empty() == e.device_ip.empty()) fail(l.pathOf(code_key), std::string("give exactly one of ") + code_key + " and device_ip");
          if (!mid360 && !code.empty() && code.size() != 15) {
            fail(l.pathOf(code_key), "must be 15 characters (the serial number and one digit)");
          }
          if (mid360 && !code.empty() && code.size() > 16) fail(l.pathOf(code_key), "must be at most 16 characters");
          e.host_ip = l.string("host_ip");
          e.cmd_port = static_cast<int>(count(l, "cmd_port", 0, 65535));
          e.data_port = static_cast<int>(count(l, "data_port", 0, 65535));
          e.discovery_port = static_cast<int>(l.has("discovery_port") ? count(l, "discovery_port", 0, 65535) : mid360 ? 56000 : 55000);
          if (mid360) {
            e.push_port = static_cast<int>(l.has("push_port") ? count(l, "push_port", 0, 65535) : 56201);
            e.imu_port = static_cast<int>(l.has("imu_port") ? count(l, "imu_port", 0, 65535) : 56401);
            if (l.has("discovery_target")) e.discovery_target = l.string("discovery_target");
          }
          for (const std::string* ip : {&e.host_ip, &e.device_ip, &e.discovery_target}) {
            boost::system::error_code bad;
            if (!ip->empty()) (void)boost::asio::ip::make_address_v4(*ip, bad);
            if (bad) fail(l.pathOf(ip == &e.host_ip ? "host_ip" : ip == &e.device_ip ? "device_ip" : "discovery_target"), "'" + *ip + "' is not an IPv4 address");
          }
          for (const ServerConfig::LidarEntry& other : c.lidars) {
            if (other.mount == e.mount) fail(l.pathOf("mount"), "'" + e.mount + "' is named twice");
            for (int port : {e.cmd_port, e.data_port, mid360 ? e.push_port : 0, mid360 ? e.imu_port : 0}) {
              const bool other_mid360 = other.model == "mid360";
              if (port != 0 && (port == other.cmd_port || port == other.data_port ||
                                (other_mid360 && (port == other.push_port || port == other.imu_port)))) {
                fail(l.pathOf("cmd_port"), "port " + std::to_string(port) + " is another LiDAR's");
              }
            }
          }
          l.finish();
          c.lidars.push_back(e);
        }
      }
      c.can_config_file = existingFile(cr, "can_config", base_dir);
      c.velocity_filter_s = cr.nonNegative("velocity_filter_s");
      if (c.velocity_filter_s > 1.0) {
        fail(cr.pathOf("velocity_filter_s"), "must be <= 1 (a longer lag makes the rates useless to the controller)");
      }
    }
  }
  c.log_level = r.string("log_level");
  if (c.log_level != "debug" && c.log_level != "info" && c.log_level != "warning" && c.log_level != "error") {
    fail(r.pathOf("log_level"), "must be debug, info, warning or error");
  }
  c.realtime_priority = static_cast<int>(count(r, "realtime_priority", 0, 98));
  c.perception_realtime_priority = static_cast<int>(count(r, "perception_realtime_priority", 0, 98));
  c.network_realtime_priority = static_cast<int>(count(r, "network_realtime_priority", 0, 98));
  c.can_realtime_priority = static_cast<int>(count(r, "can_realtime_priority", 0, 98));
  if (c.perception_realtime_priority > 0 && c.perception_realtime_priority >= c.realtime_priority) {
    fail(r.pathOf("perception_realtime_priority"), "must be below realtime_priority (the control loop comes first)");
  }
  if (c.network_realtime_priority > 0 && c.network_realtime_priority >= c.realtime_priority) {
    fail(r.pathOf("network_realtime_priority"), "must be below realtime_priority (the control loop comes first)");
  }
  r.finish();
  return c;
}

void checkWebRootHoldsNoConfiguration(const ServerConfig& c, const std::string& config_file) {
  if (c.web_root.empty()) return;
  const std::vector<std::pair<const char*, std::string>> files = {
      {"this configuration", config_file},     {"backend.crane", c.crane_file},
      {"backend.mpc", c.mpc_file},             {"backend.navigator", c.navigator_file},
      {"backend.perception", c.perception_file}, {"backend.crane_io.can_config", c.can_config_file},
      {"backend.sim.scene", c.scene_file},     {"tls.private_key", c.tls_private_key},
      {"fleet.password_file", c.fleet.password_file}, {"fleet.tls.key_file", c.fleet.tls.key_file}};
  for (const auto& [what, file] : files) {
    if (!file.empty() && net::isInside(file, c.web_root)) {
      fail("server.web_root", "must not hold configuration files, but " + std::string(what) + " ('" + file +
                                  "') lies under '" + c.web_root + "' and would be served over HTTP");
    }
  }
}

ServerConfig loadServerConfig(const std::string& path) {
  const nlohmann::json j = config::readJsonFile(path, "server configuration");
  try {
    ServerConfig c = parseServerConfig(j, fs::absolute(path).parent_path().string());
    c.config_file = fs::absolute(path).string();
    checkWebRootHoldsNoConfiguration(c, c.config_file);
    return c;
  } catch (const crane::ConfigError& e) {
    throw crane::ConfigError(path + ": " + e.what());
  }
}

}  // namespace craneassist::server
