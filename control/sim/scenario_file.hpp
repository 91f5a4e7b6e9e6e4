// The scenario file (DESIGN.md, "Scenario file"): one closed-loop simulation run,
// parsed and validated as a whole before anything runs.
//
// Every field of the format is checked here, so the runner can trust a Scenario:
// unknown keys, wrong types, non-finite or out-of-range numbers and inconsistent
// times are refused with a ScenarioError that names the field path and the problem.
#pragma once

#include "control/sim/faults.hpp"
#include "perception/perception_config.hpp"
#include "perception/scene.hpp"

#include <Eigen/Core>
#include <nlohmann/json_fwd.hpp>

#include <array>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace craneassist::sim {

enum class OperatorMode { Manual, Assist, Tip, Auto };

// "manual", "assist", "tip", "auto": the spelling used in scenario files.
const char* toString(OperatorMode mode);

// One step of the operator timeline. It holds from t until the next entry's t; fields
// left empty here are for the runner to carry over (or default), not set by the parser.
struct OperatorEntry {
  double t = 0;
  std::optional<OperatorMode> mode;
  std::optional<std::array<double, 5>> axes;  // each in [-1, 1], actuated-joint order
  std::optional<bool> enable;
  // The inputs the supervisor watches, each on (the default) or off from t: the operator's
  // heartbeat (its link), the joystick's readings, the joint sensors' readings.
  std::optional<bool> heartbeat;
  std::optional<bool> joystick;
  std::optional<bool> joint_feedback;
  bool resume = false;  // the operator presses resume at t
};

// A force on the gripper, constant over [t, t + duration]; the interval lies within
// the scenario's duration.
struct Disturbance {
  double t;
  Eigen::Vector3d force;
  double duration;
};

// Exactly one of q (joint positions, DESIGN.md index order) or ee (gripper x, y, z,
// yaw, to be solved by inverse kinematics) is set.
struct StartState {
  std::optional<std::array<double, 7>> q;
  std::optional<std::array<double, 4>> ee;
};

struct Scenario {
  std::string name;
  std::string crane_path;  // relative to the repository root, as written in the file
  double duration;         // (0, 3600]
  StartState start;
  std::optional<std::array<double, 4>> goal_ee;  // x, y, z, yaw
  perception::Scene scene;
  std::vector<Disturbance> disturbances;  // in file order
  bool mpc = true;
  bool collision = true;
  // "perception": {"unknown_policy": ...}: overrides perception.json's unknown.policy for
  // this run (the observed-space scenarios run under not_known_free whatever is shipped).
  std::optional<perception::UnknownPolicy> unknown_policy;
  // Entry times are non-decreasing and within [0, duration]. Empty exactly when the
  // file has no "operator" field (has_operator == false): auto mode towards goal_ee.
  std::vector<OperatorEntry> operator_timeline;
  bool has_operator = false;
  // Faults injected into the simulation (control/sim/faults.hpp), times in scenario time.
  std::vector<Fault> faults;
};

// A scenario that does not follow the format; what() names the field path and the
// problem, e.g. "scenario.start.q: expected an array of 7 numbers, got an array of 6".
class ScenarioError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Validates and converts a scenario document. Required: name, crane, duration, start.
// Fields of the scene are reported under "scene." (as by perception::parseScene), all
// others under "scenario.".
Scenario parseScenario(const nlohmann::json& j);

// Reads `file` and parses it. Every error message starts with the file name: a file
// that cannot be read, invalid JSON (with line and column), a key given twice in one
// object, or any error of parseScenario.
Scenario loadScenarioFile(const std::string& file);

}  // namespace craneassist::sim
