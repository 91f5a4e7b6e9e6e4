#include "server/service.hpp"

#include <atomic>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <thread>

#include <unistd.h>

#include <nlohmann/json.hpp>

#include "control/crane/inverse_kinematics.hpp"
#include "control/crane/json_reader.hpp"
#include "control/crane/parameters.hpp"
#include "control/mpc/mpc_config.hpp"
#include "perception/perception_config.hpp"
#include "perception/scene.hpp"
#include "server/blackbox.hpp"
#include "server/foxglove_live.hpp"
#include "server/recording.hpp"
#include "server/can/can_socket.hpp"
#include "server/can/frame_map.hpp"
#include "server/configuration.hpp"
#include "server/control_loop.hpp"
#include "server/crane_backend.hpp"
#include "server/fleet_telemetry.hpp"
#include "server/io_thread.hpp"
#include "server/log.hpp"
#include "server/paths.hpp"
#include "server/perception_worker.hpp"
#include "server/planner_worker.hpp"
#include "server/sim_backend.hpp"
#include "server/ws_server.hpp"

#ifndef CRANEASSIST_VERSION
#define CRANEASSIST_VERSION "0.0.0"
#endif

namespace craneassist::server {

using namespace craneassist::crane;

namespace {

// The network's own events and the authority holder, to the fleet telemetry once it is
// there: it is made after the network thread has started (the dashboard's address needs
// the bound port), so the pointer is atomic.
class FleetForward : public NetworkEventSink {
 public:
  void attach(FleetTelemetry* fleet) { fleet_.store(fleet); }
  void event(const protocol::Event& e) override {
    if (FleetTelemetry* f = fleet_.load()) f->event(e);
  }
  void authorityHolder(const std::string& label) override {
    if (FleetTelemetry* f = fleet_.load()) f->authorityHolder(label);
  }

 private:
  std::atomic<FleetTelemetry*> fleet_{nullptr};
};

protocol::CraneDescription describe(const CraneModel& m) {
  protocol::CraneDescription d;
  d.name = m.name;
  for (int i = 0; i < kJoints; ++i) {
    protocol::JointDescription j;
    j.name = kJointNames[i];
    j.unit = i == kTelescope ? "m" : "rad";
    j.actuated = i < kActuated;
    if (i < kActuated) {
      j.min = m.limits[i].min;
      j.max = m.limits[i].max;
      j.max_velocity = m.limits[i].max_velocity;
    } else {
      j.min = m.passive[i - kActuated].min;
      j.max = m.passive[i - kActuated].max;
    }
    d.joints.push_back(j);
  }
  d.links = {"boom", "arm", "gripper"};
  d.skeleton_points = {"boom_pivot", "arm_pivot", "telescope_tip", "grapple_centre"};
  d.boom_length = m.boom_length;
  d.arm_length = m.arm_length;
  d.rotator_offset = m.rotator_offset;
  d.boom_pivot = {m.boom_pivot.x(), m.boom_pivot.y(), m.boom_pivot.z()};
  d.boom_radius = m.collision.boom_radius;
  d.arm_radius = m.collision.arm_radius;
  d.telescope_radius = m.collision.telescope_radius;
  d.reach = m.boom_pivot.head<2>().norm() + m.boom_length + m.arm_length + m.limits[kTelescope].max;
  return d;
}

}  // namespace

// SHA-256 over every file the configuration is made of (each one's path and bytes) and the
// command line's overrides: the black box's start record names exactly what ran.
std::string configurationSha256(const ServerConfig& c) {
  std::string all;
  for (const std::string* f : {&c.config_file, &c.crane_file, &c.mpc_file, &c.navigator_file, &c.perception_file,
                               &c.can_config_file, &c.scene_file}) {
    if (f->empty()) continue;
    std::ifstream in(*f, std::ios::binary);
    all += *f + '\n' + std::string(std::istreambuf_iterator<char>(in), {}) + '\n';
  }
  all += "backend=" + c.backend + " port=" + std::to_string(c.port) + " log=" + c.log_level;
  return sha256Hex(all);
}

ServerConfig resolveServeConfig(const ServeOptions& o) {
  const std::string file = o.config_file.empty() ? findDataFile("config/server.json") : o.config_file;
  ServerConfig c = loadServerConfig(file);
  if (o.sim) c.backend = "sim";
  if (!o.scene_file.empty()) {
    if (!std::filesystem::is_regular_file(o.scene_file)) throw ConfigError("--scene: no such file '" + o.scene_file + "'");
    c.scene_file = std::filesystem::absolute(o.scene_file).string();
  }
  if (o.port) {
    if (*o.port < 0 || *o.port > 65535) throw ConfigError("--port: must be in [0, 65535]");
    c.port = *o.port;
  }
  if (o.log_level) c.log_level = *o.log_level;
  if (!o.record_dir.empty()) c.record_dir = std::filesystem::absolute(o.record_dir).string();
  if (o.blackbox_path) {
    if (o.blackbox_path->empty()) throw ConfigError("--blackbox: must name a file");
    if (!c.blackbox) c.blackbox = BlackBoxConfig{};
    c.blackbox->path = std::filesystem::absolute(*o.blackbox_path).string();
  }
  if (!o.fleet_broker.empty()) {
    const std::size_t colon = o.fleet_broker.rfind(':');
    const std::string port = colon == std::string::npos ? "" : o.fleet_broker.substr(colon + 1);
    char* end = nullptr;
    const long n = port.empty() ? 0 : std::strtol(port.c_str(), &end, 10);
    if (colon == 0 || colon == std::string::npos || *end != '\0' || n < 1 || n > 65535) {
      throw ConfigError("--fleet: must be HOST:PORT with a port in 1..65535 (got '" + o.fleet_broker + "')");
    }
    c.fleet.enabled = true;
    c.fleet.host = o.fleet_broker.substr(0, colon);
    c.fleet.port = static_cast<int>(n);
  }
  if (!o.crane_id.empty()) {
    if (!fleet::validCraneId(o.crane_id)) throw ConfigError("--crane-id: must be 1 to 64 of A-Z a-z 0-9 _ - (got '" + o.crane_id + "')");
    c.fleet.crane_id = o.crane_id;
  }
  if (!o.dashboard_url.empty()) c.fleet.dashboard_url = o.dashboard_url;
  checkWebRootHoldsNoConfiguration(c, std::filesystem::absolute(file).string());
  return c;
}

struct Service::Parts {
  CraneModel model;
  perception::PerceptionConfig perception_config;
  mpc::MpcConfig mpc_config;
  assist::NavigatorConfig nav_config;
  double ground_z = 0;
  std::unique_ptr<Backend> backend;
  SimBackend* sim = nullptr;
  CraneBackend* crane = nullptr;
  std::unique_ptr<PerceptionWorker> perception;
  std::unique_ptr<PlannerWorker> planner;
  std::unique_ptr<ControlLoop> control;
  std::unique_ptr<BlackBox> blackbox;  // before the network: it outlives the sessions' acks
  std::unique_ptr<Recording> recording;  // serve --record; closed at shutdown, once nothing feeds it
  std::unique_ptr<FoxgloveLive> foxglove;  // the /foxglove channels' encoder (server.json foxglove.enabled)
  std::optional<record::RecorderStats> recording_final;  // its figures once closed
  std::optional<RecordingCosts> recording_final_costs;
  std::string config_sha256;             // of the resolved configuration, recorded at start
  FleetForward fleet_forward;  // before the network: its thread calls it until stop()
  std::unique_ptr<NetworkServer> network;
  // Fleet telemetry (fleet.enabled): made once the port is bound (the dashboard's address);
  // fed by the control thread's publish, stopped after the control loop.
  std::unique_ptr<FleetTelemetry> fleet;
  std::unique_ptr<IoThread> can_io;    // the crane backend's CAN socket, on a thread of its own
  std::unique_ptr<IoThread> lidar_io;  // ... and its live LiDARs, on another
  bool started = false, stopped = false;
};

Service::Service(const ServerConfig& config, ServiceSeams seams) : config_(config), parts_(std::make_unique<Parts>()) {
  Parts& p = *parts_;
  // The seam's descriptor is ours from here on, whatever happens below.
  std::optional<can::CanSocket> seam_socket;
  if (seams.can_fd >= 0) {
    if (config_.backend == "crane") seam_socket.emplace(can::CanSocket::fromFd(seams.can_fd));
    else ::close(seams.can_fd);
  }
  log::setLevel(log::parseLevel(config_.log_level));
  Configuration all = loadConfiguration(config_);
  p.model = std::move(all.crane);
  p.perception_config = all.perception;
  p.mpc_config = all.mpc;
  p.nav_config = all.navigator;
  if (config_.backend == "sim") {
    const perception::Scene& scene = all.scene;
    p.ground_z = scene.ground_z;
    auto sim = std::make_unique<SimBackend>(p.model, p.perception_config, scene, all.sim_start, config_.sim_seed);
    if (!config_.sim_faults.empty()) {
      checkFaults(p.model, config_.sim_faults, "server.backend.sim.faults");
      sim->setFaults(sim::FaultInjector(config_.sim_faults));
      for (const sim::Fault& f : config_.sim_faults) {
        log::write(log::kWarning, "service", "fault injection: %s at %.2f s%s", sim::toString(f.kind), f.t,
                   f.duration > 0 ? (" for " + std::to_string(f.duration) + " s").c_str() : " to the end");
      }
    }
    // The physics thread plays the crane, which is never late: above the control loop.
    if (config_.realtime_priority > 0) sim->setRealtimePriority(config_.realtime_priority + 1);
    p.sim = sim.get();
    p.backend = std::move(sim);
  } else {
    const can::FrameMap& map = *all.can;
    CraneBackendSettings settings;
    settings.replay_dir = config_.replay_dir;
    settings.replay_hz = config_.replay_hz;
    settings.ground_z = p.ground_z;
    settings.velocity_filter_s = config_.velocity_filter_s;
    settings.no_return_range = p.perception_config.lidar_no_return_free_m;
    for (const ServerConfig::LidarEntry& e : config_.lidars) {
      LidarSource src;
      for (const crane::SensorMount& m : p.model.lidar_mounts) {
        if (m.name == e.mount) src.mount = m;
      }
      src.driver.name = e.mount;
      src.driver.broadcast_code = e.broadcast_code;
      src.driver.device_ip = e.device_ip;
      src.driver.host_ip = e.host_ip;
      src.driver.cmd_port = static_cast<std::uint16_t>(e.cmd_port);
      src.driver.data_port = static_cast<std::uint16_t>(e.data_port);
      src.driver.discovery_port = static_cast<std::uint16_t>(e.discovery_port);
      src.driver.frame_period_s = p.perception_config.lidar_frame_period;
      lidar::Livox2Settings& d2 = src.driver2;
      d2.name = e.mount;
      d2.serial = e.serial;
      d2.device_ip = e.device_ip;
      d2.host_ip = e.host_ip;
      d2.detection_target = e.discovery_target;
      d2.detection_port = static_cast<std::uint16_t>(e.discovery_port);
      d2.cmd_port = static_cast<std::uint16_t>(e.cmd_port);
      d2.point_port = static_cast<std::uint16_t>(e.data_port);
      d2.push_port = static_cast<std::uint16_t>(e.push_port);
      d2.imu_port = static_cast<std::uint16_t>(e.imu_port);
      d2.frame_period_s = p.perception_config.lidar_frame_period;
      settings.lidars.push_back(src);
    }
    auto crane = seam_socket ? std::make_unique<CraneBackend>(p.model, settings, map, std::move(*seam_socket))
                             : std::make_unique<CraneBackend>(p.model, settings, map);
    p.crane = crane.get();
    p.backend = std::move(crane);
  }
  p.perception = std::make_unique<PerceptionWorker>(*p.backend, p.perception_config, config_.map_preview_hz,
                                                    config_.map_voxels_max);
  // The map's freshness is a watchdog (map_stale): perception must not wait behind the
  // planner or the network.
  p.perception->setRealtimePriority(config_.perception_realtime_priority);
  planning::PlannerOptions planner_options;
  planner_options.ground_z = p.ground_z;
  planner_options.time_budget = config_.planner_time_budget;
  PerceptionWorker* perception = p.perception.get();
  FieldSource field = [perception] { return perception->field(); };
  p.planner = std::make_unique<PlannerWorker>(p.backend->model(), planner_options, field, config_.planner_nice);
  if (p.sim) p.planner->setFaultHook(p.sim->plannerFaultHook());

  LoopSettings loop;
  loop.rate_hz = config_.control_hz;
  loop.heartbeat_s = config_.operator_heartbeat_s;
  loop.joint_feedback_s = config_.joint_feedback_s;
  loop.joystick_s = config_.joystick_s;
  loop.lidar_s = config_.lidar_s;
  loop.joint_check = config_.joint_check;
  // The real crane's joystick has an enable (dead-man) button; the simulated backend's
  // tablet has none unless a joystick message brings one, so auto does not wait for it.
  loop.enable_required = p.backend->kind() == "crane";
  loop.realtime_priority = config_.realtime_priority;
  // The network is made after the loop (it needs the loop); the loop publishes only after
  // start(), by which time it exists.
  Parts* parts = &p;
  p.control = std::make_unique<ControlLoop>(*p.backend, p.mpc_config, p.nav_config, loop, field, *p.planner,
                                            [parts](std::shared_ptr<const ControlSnapshot> s) {
                                              if (parts->fleet) parts->fleet->snapshot(s);  // a queue push
                                              parts->network->publish(std::move(s));
                                            });
  // The perception step places the crane at the joint readings: only at plausible ones,
  // and none while the loop holds a joint sensor fault.
  ControlLoop* control = p.control.get();
  p.perception->guardJoints(config_.joint_check, [control] { return control->jointsTrusted(); });
  protocol::Welcome w;
  w.backend = p.backend->kind();
  w.server = std::string("craneassist ") + CRANEASSIST_VERSION;
  w.modes = {"manual", "assist", "tip", "auto"};
  w.streams = {"status", "reference", "horizon", "map", "edf_slice"};
  w.heartbeat_period = std::min(0.2, config_.operator_heartbeat_s / 2);
  w.status_rate_hz = config_.status_hz;
  w.crane = describe(p.backend->model());
  p.config_sha256 = configurationSha256(config_);
  if (config_.blackbox) {
    BlackBoxConfig b = *config_.blackbox;
    // Just above perception, below the control loop (blackbox.hpp); off where the service
    // runs without real-time priorities.
    if (config_.realtime_priority > 0 && config_.perception_realtime_priority > 0) {
      b.realtime_priority = std::min(config_.perception_realtime_priority + 1, config_.realtime_priority - 1);
    }
    p.blackbox = std::make_unique<BlackBox>(b);
  }
  if (!config_.record_dir.empty()) {
    record::RecorderConfig file;
    file.path = config_.record_dir;
    file.folder = true;
    file.max_file_mib = config_.recording.max_file_mib;
    file.max_files = config_.recording.max_files;
    std::vector<std::string> names;
    for (const protocol::JointDescription& j : w.crane.joints) names.push_back(j.name);
    p.recording = std::make_unique<Recording>(file, config_.recording, names);
    log::write(log::kInfo, "service", "recording into %s (MCAP, a new file every %.0f MiB, %d kept)", config_.record_dir.c_str(),
               config_.recording.max_file_mib, config_.recording.max_files);
  }
  if (config_.foxglove.enabled) p.foxglove = std::make_unique<FoxgloveLive>(config_.foxglove);
  // A step's clouds, for the recording and the Foxglove view (each at its own rate).
  if (p.recording || p.foxglove) {
    Recording* rec = p.recording.get();
    FoxgloveLive* fox = p.foxglove.get();
    p.perception->setScanTap([rec, fox](const std::vector<perception::PointCloud>& scans) {
      const double utc = utcNow();
      if (rec) rec->clouds(utc, scans);
      if (fox) fox->clouds(utc, scans);
    });
  }
  NetworkContext ctx{config_, w, p.backend->model(), p.ground_z, p.nav_config.map_stale_s, *p.control, *p.perception, p.sim,
                     p.blackbox.get(), p.recording.get(), p.foxglove.get(),
                     config_.fleet.enabled ? &p.fleet_forward : nullptr};
  p.network = std::make_unique<NetworkServer>(ctx);
  // The CAN socket runs on a loop of its own: no viewer's traffic delays a valve frame.
  if (p.crane) {
    p.can_io = std::make_unique<IoThread>("can", config_.can_realtime_priority);
    p.can_io->attach(*p.crane);
    // The LiDARs' 2500 packets a second per sensor on a thread of their own, at the
    // perception thread's priority (they feed it), never on the CAN thread.
    const std::vector<IoAttachment*> lidars = p.crane->lidarAttachments();
    if (!lidars.empty()) {
      p.lidar_io = std::make_unique<IoThread>("lidar", config_.perception_realtime_priority);
      for (IoAttachment* a : lidars) p.lidar_io->attach(*a);
    }
  }
}

Service::~Service() { shutdown(); }

void Service::start() {
  Parts& p = *parts_;
  if (p.started) return;
  p.started = true;
  log::write(log::kInfo, "service", "starting on the %s backend (crane '%s')", p.backend->kind().c_str(),
             p.model.name.c_str());
  const std::size_t plain = plainTokenCount(config_.operator_tokens) + plainTokenCount(config_.viewer_tokens);
  if (plain > 0) {
    log::write(log::kWarning, "service",
               "%zu of the configured tokens are stored in plain text (%s): anyone who reads the file holds them; "
               "`craneassist token add` makes tokens that are stored only as salted hashes",
               plain, config_.backend == "sim" ? "the simulation's demo tokens" : "on a real crane, replace them");
  }
  if (p.blackbox) {
    BlackBoxRecord r;
    r.utc = utcNow();
    r.service_time = serviceTime();
    r.kind = "start";
    r.text = "craneassist " CRANEASSIST_VERSION " started on the " + p.backend->kind() + " backend";
    r.detail = nlohmann::json({{"version", CRANEASSIST_VERSION}, {"backend", p.backend->kind()},
                               {"config_file", config_.config_file}, {"config_sha256", p.config_sha256},
                               {"crane", p.model.name}})
                   .dump();
    p.blackbox->append(std::move(r));
    log::write(log::kInfo, "service", "black box: %s (configuration %.12s...)", config_.blackbox->path.c_str(),
               p.config_sha256.c_str());
  } else {
    log::write(log::kWarning, "service", "no black box configured (server.json blackbox): nothing is recorded");
  }
  p.backend->start();
  if (p.can_io) p.can_io->start();
  if (p.lidar_io) p.lidar_io->start();
  p.perception->start();
  p.planner->start();
  p.network->start();
  if (config_.fleet.enabled) {
    std::string dashboard = config_.fleet.dashboard_url;
    if (dashboard.empty()) {
      dashboard = std::string(config_.tls() ? "https://" : "http://") + config_.bind_address + ":" +
                  std::to_string(p.network->port()) + "/dashboard";
    }
    p.fleet = std::make_unique<FleetTelemetry>(config_.fleet, CRANEASSIST_VERSION, dashboard);
    p.fleet->start();
    p.fleet_forward.attach(p.fleet.get());
  }
  p.control->start();
}

int Service::port() const { return parts_->network->port(); }

void Service::shutdown() {
  Parts& p = *parts_;
  if (!p.started || p.stopped) return;
  p.stopped = true;
  log::write(log::kInfo, "service", "shutting down: bringing the crane to rest");
  p.network->beginShutdown();
  p.control->submit(StopCommand{assist::StopCode::kServiceShutdown, ""});
  const double deadline = serviceTime() + config_.shutdown_timeout_s;
  // Wait for at least one cycle to take the stop, then for rest.
  std::this_thread::sleep_for(std::chrono::duration<double>(2.0 / config_.control_hz));
  for (;;) {
    const auto s = p.control->latest();
    const bool stale = s && s->stop_code == assist::StopCode::kJointFeedbackStale;
    const bool moving = s && (s->state == assist::NavigatorState::kMoving || s->state == assist::NavigatorState::kPlanning ||
                              s->state == assist::NavigatorState::kStopping);
    if (!s || stale || (!moving && s->at_rest)) break;
    if (serviceTime() > deadline) {
      log::write(log::kWarning, "service", "the crane was not at rest after %.0f s: valves to neutral anyway",
                 config_.shutdown_timeout_s);
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  p.control->stop();  // valves neutral
  // Every event of the run has been handed over: the last of them, then offline.
  if (p.fleet) p.fleet->stop();
  p.network->stop();
  p.planner->stop();
  p.perception->stop();
  if (p.lidar_io) p.lidar_io->stop();
  if (p.can_io) p.can_io->stop();  // detached: the backend's stop() sends neutral itself
  p.backend->stop();
  const auto s = p.control->latest();
  if (p.blackbox) {
    BlackBoxRecord r;
    r.utc = utcNow();
    r.service_time = serviceTime();
    r.kind = "shutdown";
    r.text = std::string("stopped (").append(s ? s->status.state : std::string("never cycled")).append(")");
    p.blackbox->append(std::move(r));
    p.blackbox->flush();
  }
  if (p.recording) {
    // Closed here (every thread that fed it has ended): the last file is a complete,
    // indexed MCAP as soon as the service has stopped.
    p.recording->flush();
    p.recording_final = p.recording->stats();
    p.recording_final_costs = p.recording->costs();
    p.recording.reset();
    log::write(log::kInfo, "service", "recording closed: %llu messages in %llu files, %llu dropped (%s)",
               static_cast<unsigned long long>(p.recording_final->messages), static_cast<unsigned long long>(p.recording_final->files),
               static_cast<unsigned long long>(p.recording_final->dropped), p.recording_final->current_file.c_str());
  }
  log::write(log::kInfo, "service", "stopped (%s)", s ? s->status.state.c_str() : "never cycled");
}

SimBackend* Service::sim() { return parts_->sim; }
std::optional<record::RecorderStats> Service::recording() const {
  if (!parts_->recording) return parts_->recording_final;
  parts_->recording->flush();
  return parts_->recording->stats();
}

std::optional<RecordingCosts> Service::recordingCosts() const {
  if (!parts_->recording) return parts_->recording_final_costs;
  return parts_->recording->costs();
}

std::optional<BlackBoxStats> Service::blackbox() const {
  if (!parts_->blackbox) return std::nullopt;
  return parts_->blackbox->stats();
}
std::optional<fleet::PublisherStats> Service::fleet() const {
  if (!parts_->fleet) return std::nullopt;
  return parts_->fleet->stats();
}
ControlLoop& Service::control() { return *parts_->control; }
PerceptionWorker& Service::perception() { return *parts_->perception; }
PlannerWorker& Service::planner() { return *parts_->planner; }
NetworkStats Service::network() const { return parts_->network->stats(); }

int runServeCommand(const ServeOptions& options) {
  // Signals are taken by sigwait on this thread; every thread started later inherits the mask.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  const ServerConfig config = resolveServeConfig(options);
  log::startWriter();
  int code = 0;
  try {
    Service service(config, ServiceSeams{options.can_fd});
    service.start();
    int signal = 0;
    sigwait(&signals, &signal);
    log::write(log::kInfo, "service", "%s received", signal == SIGINT ? "SIGINT" : "SIGTERM");
    service.shutdown();
  } catch (const std::exception& e) {
    log::write(log::kError, "service", "%s", e.what());
    code = 2;
  }
  log::stopWriter();
  return code;
}

}  // namespace craneassist::server
