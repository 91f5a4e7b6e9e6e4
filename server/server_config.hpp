// The service's settings (deploy/config/server.json): network, tokens, rates, watchdogs,
// limits, the backend and its files. Validated where it is read: a bad file throws
// crane::ConfigError naming the field ("server.watchdogs.joint_feedback_s: must be > 0"), and
// the process does not start.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "control/assist/joint_check.hpp"
#include "control/sim/faults.hpp"
#include "fleet/fleet_config.hpp"
#include "server/blackbox.hpp"
#include "server/recording_config.hpp"
#include "server/tokens.hpp"

namespace craneassist::server {

struct ServerConfig {
  // Network.
  std::string config_file;               // the file this was read from (absolute; empty when parsed from JSON)
  std::string bind_address = "127.0.0.1";
  int port = 8080;                       // 0: any free port (tests)
  // Browser Origin headers accepted besides the service's own (http://<bind_address>:<port>,
  // and http://localhost:<port> / http://127.0.0.1:<port> on a loopback or wildcard bind, with
  // the port actually bound); a request without Origin is a non-browser client.
  std::vector<std::string> allowed_origins;
  std::string web_root;                  // static files served over HTTP (resolved to an absolute path)
  // TLS (HTTPS and WSS on the one port): PEM files, absolute after loading. Both empty:
  // plain HTTP, which only a loopback bind_address may serve.
  std::string tls_certificate, tls_private_key;
  bool tls() const { return !tls_certificate.empty(); }
  // The black box (blackbox.hpp); none: nothing is recorded (warned about at start).
  std::optional<BlackBoxConfig> blackbox;
  // serve --record DIR: MCAP recordings into that folder (empty: none), at these rates.
  std::string record_dir;
  RecordingConfig recording;
  // The live Foxglove WebSocket on /foxglove (read-only, a viewer's or operator's token).
  FoxgloveConfig foxglove;
  // Fleet telemetry over MQTT (fleet/README.md); enabled false: none.
  fleet::FleetConfig fleet;
  // Roles: the tokens that open each role (hashed, or plain demo tokens; tokens.hpp).
  std::vector<StoredToken> operator_tokens, viewer_tokens;

  // Rates.
  double control_hz = 10;                // the control loop
  double status_hz = 10;                 // default status rate of a new session
  double max_stream_hz = 20;             // no stream faster than this
  double map_preview_hz = 1;             // occupied voxels computed at most this often

  // Watchdogs and timeouts (s). map_stale is the navigator's (navigator.json), not repeated here.
  double operator_heartbeat_s = 0.5;     // crane moving on an operator's goal: operator_link_lost
  double joint_feedback_s = 0.2;         // joint readings older than this: joint_feedback_stale
  double joystick_s = 0.2;               // joystick readings older than this: none (joystick_lost while it drives)
  double lidar_s = 0.3;                  // a live LiDAR's last frame older than this: lidar_stale while the crane moves
  assist::JointCheckConfig joint_check;  // watchdogs.joint_check: the joint readings' plausibility
  double hello_timeout_s = 2.0;          // a connection must say hello within this
  double authority_lease_s = 2.0;        // authority released after this long without heartbeats, or without a pong
  double holder_ping_s = 0.5;            // the authority holder is pinged this often: a holder that stops reading loses authority
  double shutdown_timeout_s = 15.0;      // SIGTERM: longest wait for the crane to come to rest

  // Limits (README.md, "Security model"). Frame sizes by the state of the connection.
  std::size_t message_bytes = 16 * 1024; // largest frame from an operator
  std::size_t viewer_message_bytes = 4096;  // ... from a viewer (it only subscribes)
  std::size_t hello_message_bytes = 2048;   // ... before the hello
  double commands_per_s = 10;            // per connection, token bucket rate ...
  double command_burst = 20;             // ... and depth (stop from an operator is exempt)
  double frames_per_s = 50;              // every frame and ping of an operator, rate ...
  double frame_burst = 100;              // ... and depth; past it the connection is read more slowly
  double viewer_frames_per_s = 10;       // the same for a viewer
  double viewer_frame_burst = 20;
  std::size_t queue_messages = 256;      // events/acks waiting for a slow client; past it, closed (not the authority holder)
  double write_stall_s = 5;              // a write the client has not taken for this long: closed (not the authority holder)
  std::size_t max_sessions = 256;        // authenticated connections
  std::size_t operator_reserved_sessions = 2;  // of max_sessions, never given to viewers
  std::size_t max_pending_hello = 128;   // connections that have not said hello (the oldest is closed at the cap)
  std::size_t max_pending_per_address = 8;
  std::size_t max_http_connections = 128;  // HTTP connections not upgraded (the oldest is closed at the cap)
  std::size_t max_http_per_address = 16;
  std::size_t max_connections_per_address = 128;  // every kind from one IP address
  double http_request_timeout_s = 10;    // a request (or the next one on a kept-alive connection) must arrive within this
  double hello_backoff_s = 0.25;         // a failed hello's answer waits this, doubling per failure from that address ...
  double hello_backoff_max_s = 8;        // ... up to this ...
  double hello_failures_forget_s = 60;   // ... and the address is forgiven after this long without a failure
  double client_events_per_s = 20;       // events caused by clients (commands, authority) broadcast at most this often ...
  double client_event_burst = 40;        // ... beyond which they are summed up into one summary event a second
  std::size_t open_files = 4096;         // RLIMIT_NOFILE asked for at start (never above the hard limit)
  std::size_t map_voxels_max = 50000;    // occupied voxels in one map message

  // Backend.
  std::string backend = "sim";           // sim | crane
  std::string crane_file, mpc_file, navigator_file, perception_file;  // absolute after loading
  std::string scene_file;                // sim: the yard (may be empty: open ground)
  std::optional<std::array<double, 7>> sim_start_q;  // sim: start joints (default: the crane's rest pose)
  std::optional<std::array<double, 4>> sim_start_ee; // sim: start as a gripper pose (IK)
  std::uint64_t sim_seed = 1;
  // Faults the simulated backend injects (control/sim/faults.hpp), times in seconds since
  // it started: backend.sim.faults, for API tests and demonstrations.
  std::vector<sim::Fault> sim_faults;
  std::string replay_dir;                // crane: .pcd files played in name order (empty: the live LiDARs)
  double replay_hz = 10;
  // crane: the live LiDARs (Livox SDK 1, server/lidar), one per crane.json mount; exactly one
  // of replay_dir and lidars is given.
  struct LidarEntry {
    std::string mount;                   // a crane.json lidar mount
    std::string broadcast_code;          // avia: the device to take, or
    std::string device_ip;               // ... its address (either model)
    std::string host_ip;                 // our address on the LiDARs' network
    int cmd_port = 55501, data_port = 56001, discovery_port = 55000;
    std::string model = "avia";          // "avia" (Livox SDK 1) or "mid360" (SDK 2)
    std::string serial;                  // mid360: the device to take (or device_ip)
    int push_port = 56201, imu_port = 56401;      // mid360: ours, for its state pushes and IMU packets
    std::string discovery_target = "255.255.255.255";  // mid360: where detection goes without device_ip
  };
  std::vector<LidarEntry> lidars;
  std::string can_config_file;           // crane: the CAN frame map (can.json; absolute after loading)
  double velocity_filter_s = 0.05;       // crane: time constant of the joint-rate low-pass, 0 = raw difference

  // Process.
  std::string log_level = "info";
  int realtime_priority = 0;             // SCHED_FIFO priority of the control thread, 0 = normal scheduling
  int perception_realtime_priority = 0;  // SCHED_FIFO priority of the perception thread (below the control loop's), 0 = normal
  int can_realtime_priority = 0;         // SCHED_FIFO priority of the CAN I/O thread (crane backend), 0 = normal
  int network_realtime_priority = 0;     // SCHED_FIFO priority of the network thread (below the control loop's), 0 = normal
  double planner_time_budget = 1.0;      // s per global plan
  int planner_nice = 10;                 // the planner thread's nice value: it yields to perception and the network
};

// `base_dir` resolves the relative file names in the config (the config file's folder).
ServerConfig parseServerConfig(const nlohmann::json& j, const std::string& base_dir);
// Also refuses a web_root that holds the configuration or any file it names (they would be
// served over HTTP, tokens included).
ServerConfig loadServerConfig(const std::string& path);
// The check loadServerConfig makes (also for a scene given on the command line).
void checkWebRootHoldsNoConfiguration(const ServerConfig& c, const std::string& config_file);

}  // namespace craneassist::server
