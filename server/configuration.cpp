#include "server/configuration.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <nlohmann/json.hpp>

#include "control/crane/inverse_kinematics.hpp"
#include "control/crane/json_reader.hpp"

namespace craneassist::server {

using namespace craneassist::crane;

namespace {

perception::Scene loadScene(const std::string& file) {
  if (file.empty()) return perception::Scene{};
  const nlohmann::json j = config::readJsonFile(file, "scene");
  try {
    return perception::parseScene(j);
  } catch (const perception::SceneError& e) {
    throw ConfigError(file + ": " + e.what());
  }
}

JointVectorD simStart(const CraneModel& m, const ServerConfig& c, double ground_z, const std::string& file) {
  if (c.sim_start_q) {
    JointVectorD q;
    for (int i = 0; i < kJoints; ++i) q[i] = (*c.sim_start_q)[i];
    for (int i = 0; i < kActuated; ++i) {
      if (q[i] < m.limits[i].min || q[i] > m.limits[i].max) {
        throw ConfigError(file + ": server.backend.sim.start_q[" + std::to_string(i) + "]: " + kJointNames[i] +
                          " outside its limits");
      }
    }
    return q;
  }
  if (!c.sim_start_ee) throw ConfigError(file + ": server.backend.sim: give start_q or start_ee");
  const auto& e = *c.sim_start_ee;
  JointVectorD seed = JointVectorD::Zero();
  seed[kBoom] = 0.5 * (m.limits[kBoom].min + m.limits[kBoom].max);
  seed[kArm] = 0.5 * (m.limits[kArm].min + m.limits[kArm].max);
  IkOptions ik;
  ik.ground_z = ground_z;
  const IkResult r = solveInverseKinematics(m, {e[0], e[1], e[2], e[3]}, seed, ik);
  if (!r.ok) throw ConfigError(file + ": server.backend.sim.start_ee: " + r.message);
  return r.q;
}

}  // namespace

Configuration loadConfiguration(const ServerConfig& server) {
  Configuration c;
  c.server = server;
  const ServerConfig& s = c.server;
  c.crane = loadCraneModel(s.crane_file);
  c.perception = perception::loadPerceptionConfig(s.perception_file);
  c.mpc = mpc::loadMpcConfig(s.mpc_file);
  c.navigator = assist::loadNavigatorConfig(s.navigator_file);
  const std::string& config_file = s.config_file;

  // The navigator's and the MPC's timers count control cycles of mpc.json's step.
  if (std::abs(1.0 / s.control_hz - c.mpc.step) > 1e-9) {
    char why[512];
    std::snprintf(why, sizeof why, "%s: server.rates.control_hz (%g Hz) must be 1 / %s's horizon.step (%g s)",
                  config_file.c_str(), s.control_hz, s.mpc_file.c_str(), c.mpc.step);
    throw ConfigError(why);
  }
  const double frame = c.perception.lidar_frame_period;
  if (c.navigator.map_stale_s < 2 * frame) {
    throw ConfigError(s.navigator_file + ": navigator.map_stale_s (" + std::to_string(c.navigator.map_stale_s) +
                      " s) must be at least two LiDAR frame periods (perception.json's lidar.frame_period, " +
                      std::to_string(frame) + " s)");
  }
  if (s.backend == "sim") {
    c.scene = loadScene(s.scene_file);
    c.sim_start = simStart(c.crane, s, c.scene.ground_z, config_file);
  } else {
    c.can = can::loadFrameMap(s.can_config_file);
    for (const ServerConfig::LidarEntry& e : s.lidars) {
      const auto& mounts = c.crane.lidar_mounts;
      const auto m = std::find_if(mounts.begin(), mounts.end(), [&](const crane::SensorMount& x) { return x.name == e.mount; });
      if (m == mounts.end() || !m->enabled) {
        throw ConfigError(config_file + ": server.backend.crane_io.lidars: '" + e.mount + "' is not a fitted lidar mount of " +
                          s.crane_file);
      }
      const crane::LidarModel wanted = e.model == "mid360" ? crane::LidarModel::kMid360 : crane::LidarModel::kAvia;
      if (m->model != wanted) {
        throw ConfigError(config_file + ": server.backend.crane_io.lidars: '" + e.mount + "' carries model \"" +
                          crane::toString(m->model) + "\" in " + s.crane_file + ", not the \"" + e.model + "\" this entry drives");
      }
    }
    if (s.lidars.empty() && std::abs(s.replay_hz * frame - 1.0) > 1e-9) {
      throw ConfigError(config_file + ": server.backend.crane_io.replay_hz (" + std::to_string(s.replay_hz) +
                        " Hz) must be 1 / perception.json's lidar.frame_period (" + std::to_string(frame) + " s)");
    }
  }
  return c;
}

nlohmann::ordered_json describeConfiguration(const Configuration& c) {
  using json = nlohmann::ordered_json;
  const ServerConfig& s = c.server;
  json j;
  j["files"] = {{"server", s.config_file}, {"crane", s.crane_file}, {"mpc", s.mpc_file},
                {"navigator", s.navigator_file}, {"perception", s.perception_file}};
  if (s.backend == "sim") j["files"]["scene"] = s.scene_file.empty() ? json(nullptr) : json(s.scene_file);
  else j["files"]["can"] = s.can_config_file;
  j["server"] = {{"backend", s.backend}, {"bind_address", s.bind_address}, {"port", s.port},
                 {"web_root", s.web_root}, {"control_hz", s.control_hz}, {"status_hz", s.status_hz},
                 {"operator_tokens", s.operator_tokens.size()}, {"viewer_tokens", s.viewer_tokens.size()},
                 {"plain_tokens", plainTokenCount(s.operator_tokens) + plainTokenCount(s.viewer_tokens)},
                 {"watchdogs_s", {{"operator_heartbeat", s.operator_heartbeat_s}, {"joint_feedback", s.joint_feedback_s},
                                  {"joystick", s.joystick_s}, {"authority_lease", s.authority_lease_s},
                                  {"shutdown_timeout", s.shutdown_timeout_s}}},
                 {"max_sessions", s.max_sessions}, {"planner_time_budget_s", s.planner_time_budget},
                 {"realtime_priority", s.realtime_priority}};
  j["server"]["foxglove"] = {{"enabled", s.foxglove.enabled}, {"max_sessions", s.foxglove.max_sessions}};
  // The fleet's broker and login, never its password.
  j["server"]["fleet"] = {{"enabled", s.fleet.enabled}};
  if (s.fleet.enabled) {
    j["server"]["fleet"]["crane_id"] = s.fleet.crane_id;
    j["server"]["fleet"]["broker"] = s.fleet.host + ":" + std::to_string(s.fleet.port);
    j["server"]["fleet"]["user"] = s.fleet.user();
    j["server"]["fleet"]["password_file"] = s.fleet.password_file.empty() ? json(nullptr) : json(s.fleet.password_file);
    j["server"]["fleet"]["tls"] = s.fleet.tls.enabled;
  }
  json mounts = json::array();
  for (const SensorMount& m : c.crane.lidar_mounts) {
    if (m.enabled) mounts.push_back(m.name);
  }
  j["crane"] = {{"name", c.crane.name}, {"boom_length_m", c.crane.boom_length}, {"arm_length_m", c.crane.arm_length},
                {"pump_max_flow", c.crane.pump_max_flow}, {"lidar_mounts_enabled", mounts}};
  j["mpc"] = {{"steps", c.mpc.steps}, {"step_s", c.mpc.step}, {"margin_m", c.mpc.margin}, {"budget_ms", c.mpc.budget_ms}};
  j["navigator"] = {{"map_stale_s", c.navigator.map_stale_s}, {"reached_tolerance_m", c.navigator.reached_tolerance},
                    {"replan_tries", c.navigator.replan_tries}, {"look_tries", c.navigator.look_tries}};
  j["perception"] = {{"resolution_m", c.perception.resolution},
                     {"unknown_policy", perception::toString(c.perception.unknown_policy)},
                     {"lidar_frame_period_s", c.perception.lidar_frame_period}};
  if (s.backend == "sim") {
    j["sim"] = {{"boxes", c.scene.boxes.size()}, {"cylinders", c.scene.cylinders.size()},
                {"start_q", std::vector<double>(c.sim_start.data(), c.sim_start.data() + kJoints)}};
  } else {
    j["can"] = {{"interface", c.can->interface_name}, {"sensor_frames", c.can->sensors.size()},
                {"valve_frames", c.can->valves.size()}};
    if (s.lidars.empty()) {
      j["scans"] = {{"replay_dir", s.replay_dir}, {"replay_hz", s.replay_hz}};
    } else {
      json lidars = json::array();
      for (const ServerConfig::LidarEntry& e : s.lidars) {
        const std::string& code = e.model == "mid360" ? e.serial : e.broadcast_code;
        lidars.push_back({{"mount", e.mount}, {"model", e.model}, {"device", code.empty() ? e.device_ip : code},
                          {"host_ip", e.host_ip}, {"cmd_port", e.cmd_port}, {"data_port", e.data_port}});
      }
      j["scans"] = {{"lidars", lidars}};
    }
  }
  return j;
}

}  // namespace craneassist::server
