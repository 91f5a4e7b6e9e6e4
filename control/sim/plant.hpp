// The simulated crane: the full multibody model integrated with a fixed small RK4 step,
// plus the deliberate mismatch against the controller's model (crane.json "plant"):
// other actuator frequency and damping, valve gain and extra deadband, command latency,
// pump saturation (all cylinders slow in proportion when the demanded flow exceeds
// Q_max, as a load-sensing system does), end stops, and noisy joint measurements.
//
// Input is what reaches the valves: normalised spool commands in [-1, 1]. Velocity
// commands are turned into valve commands with the controller's (nominal) valve map,
// so the plant's own valve map is where the mismatch acts.
#pragma once

#include <cstdint>
#include <random>
#include <vector>

#include "control/crane/discrete_dynamics.hpp"
#include "control/crane/parameters.hpp"

namespace craneassist::sim {

struct JointMeasurement {
  double time = 0;
  crane::JointVectorD q = crane::JointVectorD::Zero();
  crane::JointVectorD qd = crane::JointVectorD::Zero();
};

class Plant {
 public:
  // Starts at rest at q (actuators still, passive joints as given).
  Plant(const crane::CraneModel& model, const crane::JointVectorD& q, std::uint64_t seed = 1);

  // Normalised valve commands; they reach the valves after the configured latency.
  void commandValves(const crane::ActuatedVectorD& valves);
  // Commanded joint velocities, through the nominal valve map.
  void commandVelocities(const crane::ActuatedVectorD& velocities);
  // External force on the gripper's COM (world frame, N), held until changed.
  void setForceOnGripper(const Eigen::Vector3d& force) { force_ = force; }

  // Integrates for dt seconds (a whole number of steps; the remainder carries over).
  void advance(double dt);

  JointMeasurement measure();                      // with the configured noise
  const crane::StateVectorD& state() const { return x_; }
  crane::JointVectorD q() const { return x_.head<crane::kJoints>(); }
  crane::JointVectorD qd() const { return x_.segment<crane::kJoints>(crane::kJoints); }
  double time() const { return time_; }
  double step() const { return step_; }
  // Pump flow of the actual joint motion (m^3/s) and the demanded flow of the valve
  // commands before saturation, both at the last step.
  double pumpFlow() const { return flow_; }
  double demandedFlow() const { return demanded_flow_; }
  const crane::ActuatedVectorD& valvesApplied() const { return valves_now_; }

 private:
  void integrateStep();
  void applyEndStops();

  const crane::CraneModel& model_;
  crane::StateVectorD x_ = crane::StateVectorD::Zero();
  double time_ = 0;
  long long steps_ = 0;  // time_ = steps_ * step_, without accumulated rounding
  double pending_ = 0;  // time not yet integrated (less than one step)
  double step_;
  Eigen::Vector3d force_ = Eigen::Vector3d::Zero();
  // Latency line: commands in a ring, each with the time at which it reaches the valves.
  struct Timed {
    double due;
    crane::ActuatedVectorD valves;
  };
  std::vector<Timed> queue_;
  std::size_t head_ = 0, size_ = 0;
  crane::ActuatedVectorD valves_now_ = crane::ActuatedVectorD::Zero();
  double flow_ = 0, demanded_flow_ = 0;
  std::mt19937_64 rng_;
};

}  // namespace craneassist::sim
