// What the service drives: a crane, simulated or real. The control loop reads joint
// feedback and sends commanded joint velocities; the perception thread waits for scans.
// Implementations: SimBackend (plant + simulated LiDAR in real time, the scenario
// runner's code) and CraneBackend (the machine: CAN joints and valves, point clouds).
//
// Thread contract: joints() and command() are called from the control thread,
// nextScans() from the perception thread, the rest from any thread; every method is
// safe against the others. None blocks for longer than its argument says.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <vector>

#include "control/assist/lidar_stamp.hpp"
#include "control/crane/parameters.hpp"
#include "control/crane/types.hpp"
#include "perception/point_cloud.hpp"
#include "server/clock.hpp"
#include "server/lidar_health.hpp"

namespace craneassist::server {

struct JointFeedback {
  double stamp = -1;  // s on the service clock; < 0: never received
  crane::JointVectorD q = crane::JointVectorD::Zero();
  crane::JointVectorD qd = crane::JointVectorD::Zero();
  // false: the machine has no sway sensor (both angles are not in the CAN map), and
  // q[5..6], qd[5..6] read 0 instead of a measurement
  bool sway_measured = true;
};

// The operator's joystick as the backend reads it: the five functions in [-1, 1] in the
// actuated joints' order (binding and sign applied), the enable (dead-man) button and the
// mode button. stamp < 0: never received. valid == false: the latest reading is unusable
// (lost, "error"/"not available", out of range) and counts as no input at all; `why`
// says why, for the joystick_lost stop.
struct JoystickState {
  double stamp = -1;  // s on the service clock
  crane::ActuatedVectorD axes = crane::ActuatedVectorD::Zero();
  bool enable = false;
  bool mode_button = false;
  bool valid = false;
  std::string why;
};

class Backend {
 public:
  virtual ~Backend() = default;
  virtual std::string kind() const = 0;  // "sim" | "crane"
  virtual const crane::CraneModel& model() const = 0;
  // Starts the backend's own threads (stamps are on serviceTime()).
  virtual void start() = 0;
  virtual void stop() = 0;

  virtual JointFeedback joints() = 0;
  // The live LiDARs' last frames, for the lidar_stale watchdog (none by default: the
  // simulated backend's sensors are part of the simulation, the replay has no sensor).
  virtual std::vector<assist::LidarStamp> lidarStamps() { return {}; }
  // Each live LiDAR's link, for the status message (none: no live LiDARs).
  virtual std::vector<LidarHealth> lidarHealth() { return {}; }
  // Commanded velocities for the actuated joints (through the valve map); held until the
  // next call. neutral() puts every valve to neutral (the crane holds where it is).
  virtual void command(const crane::ActuatedVectorD& velocities) = 0;
  virtual void neutral() = 0;
  // The latest joystick reading (control thread). SimBackend: what the operator's
  // `joystick` messages last said; CraneBackend: the CAN joysticks.
  virtual JoystickState joystick() = 0;

  // The next frame of every sensor (one cloud per sensor, each with its own origin, all
  // of one instant), waiting at most timeout_s; empty on timeout or after stop().
  virtual std::optional<std::vector<perception::PointCloud>> nextScans(double timeout_s) = 0;
  // The ground height the planner's inverse kinematics keeps the gripper above.
  virtual double groundZ() const = 0;
};

}  // namespace craneassist::server
