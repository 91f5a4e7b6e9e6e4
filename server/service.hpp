// The service: one backend (simulated or real crane), the perception thread, the planner
// thread, the control loop and the network (Boost.Beast HTTP + WebSocket on one Asio
// thread), wired together. They exchange immutable snapshots: the distance field from
// perception, plans from the planner, one ControlSnapshot per control cycle. The control
// loop never waits for the network.
//
// Lifecycle: construct (loads and validates every file: throws crane::ConfigError naming
// the field), start() (listening when it returns), shutdown() (the crane decelerates to
// rest with service_shutdown, at most shutdown_timeout_s, then the valves go neutral,
// clients are closed with "going away" and every thread ends).
#pragma once

#include <memory>
#include <optional>
#include <string>

#include "fleet/mqtt_publisher.hpp"
#include "record/recorder.hpp"
#include "server/server_config.hpp"

namespace craneassist::server {

class ControlLoop;
class PerceptionWorker;
class PlannerWorker;
class SimBackend;
class NetworkServer;

struct ServeOptions {
  std::string config_file;   // default: the shipped deploy/config/server.json
  bool sim = false;          // force the simulated backend
  std::string scene_file;    // sim: the yard (overrides the config's)
  std::optional<int> port;   // overrides the config's
  std::optional<std::string> log_level;
  std::optional<std::string> blackbox_path;  // overrides the config's blackbox.path (one is made with its defaults)
  std::string record_dir;                    // MCAP recordings into this folder (server.json recording's rates)
  std::string fleet_broker;                  // --fleet HOST:PORT: fleet telemetry on, to this broker
  std::string crane_id;                      // --crane-id: overrides fleet.crane_id
  std::string dashboard_url;                 // --dashboard-url: overrides fleet.dashboard_url
  // For tests of the service as a process: an inherited descriptor carrying can_frame
  // datagrams (one end of a socketpair) instead of the frame map's CAN interface; -1: none.
  int can_fd = -1;
};

// The config file with the command line's overrides applied.
ServerConfig resolveServeConfig(const ServeOptions& options);

struct NetworkStats {
  std::size_t sessions = 0;              // open WebSocket sessions (authenticated or not)
  std::size_t http_connections = 0, pending_hello = 0, viewers = 0, operators = 0;  // now
  std::uint64_t accepted = 0, refused = 0, closed_slow = 0, closed_flooding = 0;
  std::uint64_t evicted = 0;             // connections closed to make room (oldest HTTP / pending at the cap)
  std::uint64_t hello_failures = 0;      // hellos with a token that opened nothing
  std::uint64_t tls_failures = 0;        // TLS handshakes that failed or timed out (plain HTTP to the HTTPS port among them)
  std::uint64_t accept_backoffs = 0;     // episodes of accept() failing for want of descriptors
  std::uint64_t frames_in = 0, frames_out = 0, bytes_out = 0;
  std::uint64_t client_events_coalesced = 0;  // client-caused events summed up instead of broadcast
  std::uint64_t control_events = 0;      // the control loop's events (state, stop, mode, plan), each to every session
  // The Foxglove WebSocket (/foxglove): connections now, refused upgrades (token, subprotocol,
  // full), messages written, and latest-only messages a newer one replaced before it went out.
  std::size_t foxglove_sessions = 0;
  std::uint64_t foxglove_refused = 0, foxglove_messages = 0, foxglove_replaced = 0;
  double foxglove_cycle_us_mean = 0, foxglove_cycle_us_max = 0;  // the network thread's cost per cycle for them (wall)
  double foxglove_cycle_cpu_us_mean = 0, foxglove_cycle_cpu_us_max = 0;  // ... its CPU time
};

// What tests replace. The default is what the service runs with.
struct ServiceSeams {
  // Crane backend: an already open descriptor carrying can_frame datagrams (one end of a
  // socketpair(AF_UNIX, SOCK_SEQPACKET)) instead of the frame map's CAN interface. The
  // Service owns it from the call on (closed at once on the simulated backend).
  int can_fd = -1;
};

class Service {
 public:
  // Throws crane::ConfigError for a bad file or field, std::runtime_error when the crane
  // backend's CAN interface cannot be opened (naming the interface and the errno).
  explicit Service(const ServerConfig& config, ServiceSeams seams = {});
  ~Service();
  Service(const Service&) = delete;
  Service& operator=(const Service&) = delete;

  void start();
  int port() const;  // the bound port (useful with port 0)
  // Idempotent; call from any thread but the network's.
  void shutdown();

  const ServerConfig& config() const { return config_; }
  SimBackend* sim();               // nullptr on the real crane
  ControlLoop& control();
  PerceptionWorker& perception();
  PlannerWorker& planner();
  NetworkStats network() const;
  // The black box's counters (none without one).
  std::optional<BlackBoxStats> blackbox() const;
  // serve --record: what the recording holds so far (none without one).
  std::optional<record::RecorderStats> recording() const;
  std::optional<RecordingCosts> recordingCosts() const;
  // Fleet telemetry's counters (none when fleet.enabled is false).
  std::optional<fleet::PublisherStats> fleet() const;

 private:
  struct Parts;
  ServerConfig config_;
  std::unique_ptr<Parts> parts_;
};

// `craneassist serve`: runs until SIGINT or SIGTERM, then shuts down as above. Returns
// the process exit code.
int runServeCommand(const ServeOptions& options);

}  // namespace craneassist::server
