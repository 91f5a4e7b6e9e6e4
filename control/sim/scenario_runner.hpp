// Runs one closed-loop scenario (DESIGN.md's scenario file) in simulated time, faster than
// real time, and measures the result on the scene's true geometry.
//
// With `controller.mpc` (the default), the whole pipeline: simulated LiDAR at 10 Hz ->
// perception -> the navigator (auto towards the goal after 1 s of mapping, or the operator
// timeline's joystick modes) -> the plant with its mismatch. Without the MPC and with a
// goal: the global plan tracked blindly; without either: the plant holding its joints
// (valves neutral) while the disturbances act. A start given as a gripper pose is solved
// by the inverse kinematics. An operator timeline without the MPC is refused.
// `reached`: the grapple centre within 0.1 m of the goal from `time_to_goal` to the end.
#pragma once

#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include <Eigen/Core>

#include "control/assist/navigator.hpp"
#include "control/crane/types.hpp"
#include "control/sim/scenario_file.hpp"

namespace craneassist::perception {
class DistanceFieldSnapshot;
struct PointCloud;
}  // namespace craneassist::perception

namespace craneassist::sim {

struct StopReason {
  std::string code, text;
};

struct MpcFigures {
  double solve_ms_p50 = 0, solve_ms_p99 = 0, solve_ms_max = 0;
  int budget_overruns = 0;   // solves longer than the budget, overshoot included
  int budget_stops = 0;      // solves the budget ended early (the iterate was used)
  int failures = 0;          // cycles without a usable iterate (fallback command)
  double iterations_mean = 0;
  int cycles = 0, plans = 0, replans = 0;
  std::vector<double> solve_ms;  // every cycle's, for the benchmark
  std::vector<double> cpu_ms;    // the same cycles' CPU time of the solving thread
  std::vector<long> preemptions; // the same cycles' involuntary context switches
};

// The crane at one control period (true state, before that period's command acts).
struct Sample {
  double t = 0;
  crane::JointVectorD q = crane::JointVectorD::Zero();
  crane::JointVectorD qd = crane::JointVectorD::Zero();
  Eigen::Vector3d grapple = Eigen::Vector3d::Zero();  // grapple centre, world
  Eigen::Vector3d tip = Eigen::Vector3d::Zero();      // telescope tip (universal joint), world
  std::string state;                                  // the navigator's
  std::string stop_reason;                            // its code, empty without one
  double gate = 1;                                    // the navigator's
  bool valves_neutral = false;                        // the period's command: every valve neutral
};

struct ScenarioResult {
  std::string name;
  std::string outcome;                 // reached | stopped | collided | timeout
  std::optional<StopReason> stop_reason;
  bool collided = false;
  std::optional<double> time_to_goal;  // s
  std::optional<double> final_ee_error;  // m
  std::optional<double> final_tip_error; // m, the universal joint vs where it is with the gripper hanging at the goal
  double min_clearance[3] = {0, 0, 0};   // boom, arm, gripper, m (true geometry)
  // m, the least distance of any collision sphere to space not known free in the map the
  // navigator steered by, over every control period (policy not_known_free only; a sphere
  // touching that space reads 0, one inside it less).
  std::optional<double> min_unobserved_clearance;
  // Cells the crane's sweep made known free while no sensor had observed them, after the
  // first perception step (policy not_known_free only): each is a link that went into
  // unobserved space deeper than the sweep's inset (perception.json), so 0 means that the
  // map's known-free space grew by what sensors saw and nothing else.
  std::optional<std::size_t> unvouched_swept_cells;
  double sway_max_amplitude = 0;         // rad, largest deviation of a sway angle from rest
  std::optional<double> sway_settling_time;  // s after the last disturbance; empty if never settled
  double pump_flow_max_ratio = 0;        // actual flow / Q_max
  std::optional<MpcFigures> mpc;         // with controller.mpc
  double simulated_time = 0;             // s
  double wall_time = 0;                  // s
  std::vector<Sample> samples;           // with the MPC: every control period (not in the JSON)
};

// One control period of a run with the MPC, as the navigator saw it (for recordings:
// `scenario --record`). Valid only during the call.
struct PeriodView {
  double t = 0;                                  // simulated time, s
  crane::JointVectorD q = crane::JointVectorD::Zero(), qd = crane::JointVectorD::Zero();  // the true state
  const assist::CycleOutput* cycle = nullptr;    // the navigator's cycle
  assist::Mode mode = assist::Mode::kAuto;       // its mode after the cycle
  std::shared_ptr<const perception::DistanceFieldSnapshot> field;  // the map it steered by
  const std::vector<perception::PointCloud>* scans = nullptr;      // the clouds this period put into it
  std::optional<crane::GripperPose> goal;        // the scenario's goal, once given
  int plans = 0;                                 // plans answered so far
  const planning::CubicSpline* reference = nullptr;  // the last plan's, when it succeeded
  double stage_s = 0;                            // the MPC's stage length, s
};

struct RunOptions {
  std::string scenario_file;  // for resolving relative paths (DESIGN.md: repository root)
  std::string trace_csv;      // empty: no trace
  std::string plot_svg;       // empty: no plot (sway angles and per-link clearance over time)
  double trace_period = 0.01; // s between trace rows
  // false: the MPC and the planner run to their iteration limits, so that a scenario ends
  // the same way on any machine and under any load (what the tests check). true: they
  // are cut by the service's wall-clock budgets, as on the crane (what `bench mpc` times).
  bool wall_clock_budgets = false;
  // Where perception.json, mpc.json, navigator.json and server.json are read from; empty:
  // the folder of the scenario's crane file (deploy/config/ for the shipped scenarios).
  std::string config_dir;
  // Called once per control period of a run with the MPC; empty: not called.
  std::function<void(const PeriodView&)> on_period;
};

// Resolves a path from a scenario file: as given if absolute or present relative to the
// working directory, else relative to each folder above the scenario file in turn (the
// repository root when the scenario sits in deploy/scenarios/). Throws ScenarioError.
std::string resolveScenarioPath(const std::string& path, const std::string& scenario_file);

// Throws ScenarioError for an unsupported combination, or crane::ConfigError for a bad
// crane file.
ScenarioResult runScenario(const Scenario& scenario, const RunOptions& options);

nlohmann::ordered_json toJson(const ScenarioResult& result);

}  // namespace craneassist::sim
