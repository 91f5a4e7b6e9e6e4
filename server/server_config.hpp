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

namespace craneassist::server {

struct ServerConfig {
  // Network.
  std::string bind_address = "127.0.0.1";
  int port = 8080;                       // 0: any free port (tests)
  std::vector<std::string> allowed_origins;  // browser Origin headers accepted; a request without one is a non-browser client
  std::string web_root;                  // static files served over HTTP (resolved to an absolute path)
  // Roles: the tokens that open each role.
  std::vector<std::string> operator_tokens, viewer_tokens;

  // Rates.
  double control_hz = 10;                // the control loop
  double status_hz = 10;                 // default status rate of a new session
  double max_stream_hz = 20;             // no stream faster than this
  double map_preview_hz = 1;             // occupied voxels computed at most this often

  // Watchdogs and timeouts (s). map_stale is the navigator's (navigator.json), not repeated here.
  double operator_heartbeat_s = 0.5;     // crane moving on an operator's goal: operator_link_lost
  double joint_feedback_s = 0.2;         // joint readings older than this: joint_feedback_stale
  double joystick_s = 0.2;               // joystick readings older than this: none (joystick_lost while it drives)
  double hello_timeout_s = 2.0;          // a connection must say hello within this
  double authority_lease_s = 2.0;        // authority released after this long without heartbeats
  double shutdown_timeout_s = 15.0;      // SIGTERM: longest wait for the crane to come to rest

  // Limits.
  std::size_t message_bytes = 64 * 1024; // largest client frame
  double commands_per_s = 10;            // per connection, token bucket rate ...
  double command_burst = 20;             // ... and depth
  double frames_per_s = 50;              // every client frame (heartbeats included), rate ...
  double frame_burst = 100;              // ... and depth
  std::size_t queue_messages = 256;      // status/events/acks waiting for a slow client; past it, closed
  std::size_t max_sessions = 256;        // connections beyond this are refused
  std::size_t map_voxels_max = 50000;    // occupied voxels in one map message

  // Backend.
  std::string backend = "sim";           // sim | crane
  std::string crane_file, mpc_file, navigator_file, perception_file;  // absolute after loading
  std::string scene_file;                // sim: the yard (may be empty: open ground)
  std::optional<std::array<double, 7>> sim_start_q;  // sim: start joints (default: the crane's rest pose)
  std::optional<std::array<double, 4>> sim_start_ee; // sim: start as a gripper pose (IK)
  std::uint64_t sim_seed = 1;
  std::string replay_dir;                // crane: .pcd files played in name order until a LiDAR driver exists
  double replay_hz = 10;
  std::string can_config_file;           // crane: the CAN frame map (can.json; absolute after loading)
  double velocity_filter_s = 0.05;       // crane: time constant of the joint-rate low-pass, 0 = raw difference

  // Process.
  std::string log_level = "info";
  int realtime_priority = 0;             // SCHED_FIFO priority of the control thread, 0 = normal scheduling
  int perception_realtime_priority = 0;  // SCHED_FIFO priority of the perception thread (below the control loop's), 0 = normal
  int network_realtime_priority = 0;     // SCHED_FIFO priority of the network thread (below the control loop's), 0 = normal
  double planner_time_budget = 1.0;      // s per global plan
  int planner_nice = 10;                 // the planner thread's nice value: it yields to perception and the network
};

// `base_dir` resolves the relative file names in the config (the config file's folder).
ServerConfig parseServerConfig(const nlohmann::json& j, const std::string& base_dir);
ServerConfig loadServerConfig(const std::string& path);

}  // namespace craneassist::server
