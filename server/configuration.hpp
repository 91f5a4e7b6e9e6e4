// The service's whole configuration, loaded in one place: server.json and every file it
// names (crane, MPC, navigator, perception; the simulated yard or the CAN frame map),
// each validated where it is read, then checked against each other. Every error is one
// type, crane::ConfigError, whose text starts with the file's path and names the field
// ("/etc/craneassist/mpc.json: mpc.horizon.step: must be > 0").
//
// Checks across files:
//   - rates.control_hz = 1 / mpc.json's horizon.step (the navigator's and the MPC's timers
//     count cycles of that step);
//   - crane backend: crane_io.replay_hz = 1 / perception.json's lidar.frame_period (the
//     simulated backend scans at that period by construction);
//   - navigator.json's map_stale_s at least two LiDAR frame periods (else the map is
//     stale between two frames).
#pragma once

#include <optional>
#include <string>

#include <nlohmann/json_fwd.hpp>

#include "control/assist/navigator.hpp"
#include "control/crane/parameters.hpp"
#include "control/mpc/mpc_config.hpp"
#include "perception/perception_config.hpp"
#include "perception/scene.hpp"
#include "server/can/frame_map.hpp"
#include "server/server_config.hpp"

namespace craneassist::server {

struct Configuration {
  ServerConfig server;
  crane::CraneModel crane;
  perception::PerceptionConfig perception;
  mpc::MpcConfig mpc;
  assist::NavigatorConfig navigator;
  // sim backend: the yard (open ground when none is named) and the start joints.
  perception::Scene scene;
  crane::JointVectorD sim_start = crane::JointVectorD::Zero();
  // crane backend: the CAN frame map.
  std::optional<can::FrameMap> can;
};

// Loads every file `server` names and checks them against each other; throws
// crane::ConfigError.
Configuration loadConfiguration(const ServerConfig& server);

// The resolved configuration for `craneassist config check`: the files read and the
// figures the service runs with, grouped by file.
nlohmann::ordered_json describeConfiguration(const Configuration& c);

}  // namespace craneassist::server
