// Fault injection for the simulated crane: the faults a scenario file's "faults" list or
// the service's sim configuration (server.json backend.sim.faults) schedules, and the
// injector that applies them to what the simulation hands the controller. The same list,
// the same meanings, in the scenario runner (simulated time) and in the service's
// simulated backend (seconds since the backend started).
//
// Kinds and what each does from `t` for `duration` s (duration 0: to the end of the run):
//   perception_stall  the perception step does not run (the field ages): map_stale
//   planner_throws    every plan started meanwhile throws from inside the planner
//   joint_nan         the joint's reading is NaN (its rate too)
//   joint_inf         the joint's reading is +inf
//   joint_frozen      the joint's reading holds the value it had at t, its rate 0
//   joint_jump        the joint's reading is off by `offset` (rad or m): a slipped sensor
//   lidar_dropout     the sensor `sensor` (index into crane.json lidar_mounts; absent:
//                     every sensor) sends no frames
//   can_bus_off       nothing crosses the bus: no joint or joystick readings reach the
//                     service and no valve command reaches the valves (they close)
//   clock_step        the joint sensors' clock steps by `offset` s from t on (either
//                     sign): their readings carry stamps that far off
#pragma once

#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "control/crane/types.hpp"

namespace craneassist::sim {

enum class FaultKind {
  kPerceptionStall,
  kPlannerThrows,
  kJointNan,
  kJointInf,
  kJointFrozen,
  kJointJump,
  kLidarDropout,
  kCanBusOff,
  kClockStep,
};

// The file spelling ("perception_stall", ...).
const char* toString(FaultKind kind);

struct Fault {
  FaultKind kind = FaultKind::kPerceptionStall;
  double t = 0;          // s, onset
  double duration = 0;   // s; 0: until the end
  int joint = -1;        // joint faults: index in DESIGN.md's joint order
  int sensor = -1;       // lidar_dropout: index into lidar_mounts; -1: every sensor
  double offset = 0;     // joint_jump: rad or m; clock_step: s

  bool activeAt(double time) const { return time >= t - 1e-9 && (duration <= 0 || time < t + duration - 1e-9); }
};

// A fault list that does not follow the format; what() names the entry and the problem.
class FaultError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Validates a "faults" array (`path` names it in errors: "scenario.faults"). Kinds that
// need a joint take "joint" as a name ("slew", "boom", ...); lidar_dropout's "sensor" must
// be below sensor_count (< 0: not known here, checked by the caller); every field a kind
// does not use is refused.
std::vector<Fault> parseFaults(const nlohmann::json& j, const std::string& path, int sensor_count);

// The thrown exception of planner_throws: what a planner bug looks like from outside.
class InjectedPlannerFault : public std::runtime_error {
 public:
  InjectedPlannerFault() : std::runtime_error("injected fault: the planner threw") {}
};

// Applies a fault list on one clock. Not thread-safe by itself: the service's simulated
// backend calls it under its own lock.
class FaultInjector {
 public:
  FaultInjector() = default;
  explicit FaultInjector(std::vector<Fault> faults) : faults_(std::move(faults)), frozen_(faults_.size()) {}

  bool empty() const { return faults_.empty(); }
  void add(const Fault& fault) {
    faults_.push_back(fault);
    frozen_.emplace_back();
  }
  const std::vector<Fault>& faults() const { return faults_; }

  // The joint reading as the faulty sensors give it at `time`: NaN, inf, frozen, jumped.
  void corruptJoints(double time, crane::JointVectorD& q, crane::JointVectorD& qd);
  // s to add to the joint readings' stamps at `time` (every clock step since its onset).
  double clockOffset(double time) const;
  bool perceptionStalled(double time) const { return any(FaultKind::kPerceptionStall, time); }
  bool plannerThrows(double time) const { return any(FaultKind::kPlannerThrows, time); }
  bool busOff(double time) const { return any(FaultKind::kCanBusOff, time); }
  bool lidarDropped(double time, int sensor) const { return dropoutSince(time, sensor).has_value(); }
  // The onset of the earliest lidar_dropout of `sensor` active at `time`; nullopt: none.
  std::optional<double> dropoutSince(double time, int sensor) const;
  // The end of the active faults of `kind` at `time` (for a stall that blocks its thread);
  // nullopt when none is active, +inf for one without an end.
  std::optional<double> activeUntil(FaultKind kind, double time) const;

 private:
  bool any(FaultKind kind, double time) const;

  std::vector<Fault> faults_;
  std::vector<std::optional<double>> frozen_;  // per fault: the reading it holds (joint_frozen)
};

}  // namespace craneassist::sim
