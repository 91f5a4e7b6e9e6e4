#include "control/sim/scenario_runner.hpp"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <optional>

#include <nlohmann/json.hpp>

#include "control/crane/collision_spheres.hpp"
#include "control/crane/dynamics.hpp"
#include "control/crane/hydraulics.hpp"
#include "control/crane/inverse_kinematics.hpp"
#include "control/sim/closed_loops.hpp"
#include "control/sim/plant.hpp"
#include "control/sim/svg_plot.hpp"
#include "perception/perception_pipeline.hpp"
#include "perception/scene.hpp"
#include "perception/stopwatch.hpp"
#include "planning/vpsto_planner.hpp"
#include "control/assist/navigator.hpp"
#include "control/assist/supervisor.hpp"
#include "control/crane/json_reader.hpp"
#include "control/mpc/mpc_config.hpp"

namespace craneassist::sim {

using namespace craneassist::crane;
namespace fs = std::filesystem;

namespace {

using loops::BlindGoalRun;
using loops::NavigatedRun;
using loops::kMappingTime;

constexpr double kSettledBand = 0.02;     // rad, DESIGN.md's "at rest" band

// Simulated time runs faster than the wall clock, and the wall clock differs between
// machines: unless RunOptions::wall_clock_budgets, the MPC and the planner are bounded by
// their iteration limits here, not by wall-clock budgets (solve times are still reported
// against the service's budget).
constexpr double kUncutMpcBudgetMs = 1e9;
constexpr double kUncutPlannerBudgetS = 60.0;

void refuseUnsupported(const Scenario& s) {
  if (s.has_operator && !s.mpc) {
    throw ScenarioError("scenario.operator: the joystick modes need the assist (controller.mpc: true)");
  }
}

// The watchdogs' limits: server.json's "watchdogs" beside crane.json, as the service
// reads them.
assist::SupervisorConfig loadSupervisorLimits(const fs::path& server_json, bool enable_required) {
  const config::json j = config::readJsonFile(server_json.string(), "server configuration");
  const std::string path = server_json.string() + ": watchdogs";
  if (!j.is_object() || !j.contains("watchdogs") || !j["watchdogs"].is_object()) config::fail(path, "missing");
  const config::json& w = j["watchdogs"];
  const auto limit = [&](const char* key) {
    if (!w.contains(key) || !w[key].is_number() || !(w[key].get<double>() > 0)) {
      config::fail(path + "." + key, "must be a positive number of seconds");
    }
    return w[key].get<double>();
  };
  assist::SupervisorConfig c;
  c.heartbeat_s = limit("operator_heartbeat_s");
  c.joint_feedback_s = limit("joint_feedback_s");
  c.joystick_s = limit("joystick_s");
  c.lidar_s = limit("lidar_s");  // the simulated sensors' frames (lidar_dropout)
  c.enable_required = enable_required;
  return c;
}

// The joint readings' plausibility limits: server.json's watchdogs.joint_check.
assist::JointCheckConfig loadJointCheck(const fs::path& server_json) {
  const config::json j = config::readJsonFile(server_json.string(), "server configuration");
  const std::string path = server_json.string() + ": watchdogs.joint_check";
  if (!j.is_object() || !j.contains("watchdogs") || !j["watchdogs"].is_object() || !j["watchdogs"].contains("joint_check")) {
    config::fail(path, "missing");
  }
  return assist::parseJointCheckConfig(j["watchdogs"]["joint_check"], path);
}

// Faults need the whole pipeline, and a dropout must name a sensor the crane has.
void refuseUnsupportedFaults(const Scenario& s, const CraneModel& model) {
  if (s.faults.empty()) return;
  if (!s.mpc) throw ScenarioError("scenario.faults: faults are injected into the assist's pipeline (controller.mpc: true)");
  for (std::size_t i = 0; i < s.faults.size(); ++i) {
    const Fault& f = s.faults[i];
    if (f.kind != FaultKind::kLidarDropout || f.sensor < 0) continue;
    const std::string p = "scenario.faults[" + std::to_string(i) + "].sensor";
    if (f.sensor >= static_cast<int>(model.lidar_mounts.size())) {
      throw ScenarioError(p + ": the crane has " + std::to_string(model.lidar_mounts.size()) + " lidar_mounts (0 to " +
                          std::to_string(model.lidar_mounts.size() - 1) + ")");
    }
    if (!model.lidar_mounts[f.sensor].enabled) {
      throw ScenarioError(p + ": lidar_mounts[" + std::to_string(f.sensor) + "] ('" + model.lidar_mounts[f.sensor].name +
                          "') is not fitted (enabled: false)");
    }
  }
}

// The times at which the sticks go from deflected to all neutral: the sway's settling
// time counts from the last of them as it does from the end of a disturbance.
double lastStickRelease(const Scenario& s) {
  double last = 0;
  ActuatedVectorD axes = ActuatedVectorD::Zero();
  for (const OperatorEntry& e : s.operator_timeline) {
    if (!e.axes) continue;
    ActuatedVectorD next;
    for (int j = 0; j < kActuated; ++j) next[j] = (*e.axes)[j];
    if (axes.cwiseAbs().maxCoeff() > 0 && next.cwiseAbs().maxCoeff() == 0) last = e.t;
    axes = next;
  }
  return last;
}

JointVectorD startConfiguration(const CraneModel& m, const Scenario& s) {
  if (s.start.q) {
    JointVectorD q;
    for (int i = 0; i < kJoints; ++i) q[i] = (*s.start.q)[i];
    for (int i = 0; i < kActuated; ++i) {
      if (q[i] < m.limits[i].min || q[i] > m.limits[i].max) {
        throw ScenarioError("scenario.start.q[" + std::to_string(i) + "]: " + kJointNames[i] + " = " +
                            std::to_string(q[i]) + " is outside its limits [" + std::to_string(m.limits[i].min) +
                            ", " + std::to_string(m.limits[i].max) + "]");
      }
    }
    for (int k = 0; k < kPassive; ++k) {
      const double v = q[kActuated + k];
      if (v < m.passive[k].min || v > m.passive[k].max) {
        throw ScenarioError("scenario.start.q[" + std::to_string(kActuated + k) + "]: sway angle outside the "
                            "universal joint's stops");
      }
    }
    return q;
  }
  const auto& ee = *s.start.ee;
  JointVectorD seed = JointVectorD::Zero();
  seed[kBoom] = 0.5 * (m.limits[kBoom].min + m.limits[kBoom].max);
  seed[kArm] = 0.5 * (m.limits[kArm].min + m.limits[kArm].max);
  IkOptions options;
  options.ground_z = s.scene.ground_z;
  const IkResult r = solveInverseKinematics(m, {ee[0], ee[1], ee[2], ee[3]}, seed, options);
  if (!r.ok) throw ScenarioError(std::string("scenario.start.ee: ") + toString(r.failure) + ": " + r.message);
  return r.q;
}

Eigen::Vector3d disturbanceForce(const Scenario& s, double t) {
  Eigen::Vector3d f = Eigen::Vector3d::Zero();
  for (const Disturbance& d : s.disturbances) {
    if (t >= d.t && t < d.t + d.duration) f += d.force;
  }
  return f;
}

// The true clearance of each link against the scene at time t.
std::array<double, kLinks> clearances(const CraneModel& m, const perception::Scene& scene, const JointVectorD& q,
                                      double t) {
  const auto c = linkClearances(collisionSpheres(m, q), [&](const Eigen::Vector3d& p) {
    return perception::distanceToScene(scene, p, t).distance;
  });
  std::array<double, kLinks> out;
  for (int link = 0; link < kLinks; ++link) out[link] = c[link].value;
  return out;
}

class TraceWriter {
 public:
  explicit TraceWriter(const std::string& path) {
    if (path.empty()) return;
    out_.open(path);
    if (!out_) throw ScenarioError("--trace: cannot write '" + path + "'");
    out_ << "t";
    for (const char* prefix : {"q_", "qd_"}) {
      for (const char* name : kJointNames) out_ << ',' << prefix << name;
    }
    for (int i = 0; i < kActuated; ++i) out_ << ",valve_" << kJointNames[i];
    out_ << ",force_x,force_y,force_z,sway_pitch_rest,sway_roll_rest,pump_flow";
    out_ << ",clearance_boom,clearance_arm,clearance_gripper,state,progress,progress_rate,solve_ms";
    for (int k : kHorizonStages) {
      for (const char* axis : {"x", "y", "z"}) out_ << ",horizon" << k << "_gripper_" << axis;
    }
    out_ << '\n';
    out_.precision(9);
  }
  bool enabled() const { return out_.is_open(); }
  // Predicted grapple centre at these stages of the MPC's horizon (empty without the MPC).
  static constexpr std::array<int, 4> kHorizonStages = {10, 20, 30, 40};

  void row(double t, const Plant& plant, const Eigen::Vector3d& force, const PassiveVectorD& rest,
           const std::array<double, kLinks>& clearance, const assist::CycleOutput* cycle) {
    out_ << t;
    const StateVectorD& x = plant.state();
    for (int i = 0; i < 2 * kJoints; ++i) out_ << ',' << x[i];
    for (int i = 0; i < kActuated; ++i) out_ << ',' << plant.valvesApplied()[i];
    out_ << ',' << force.x() << ',' << force.y() << ',' << force.z() << ',' << rest[0] << ',' << rest[1] << ','
         << plant.pumpFlow();
    for (double c : clearance) out_ << ',' << c;
    if (cycle) {
      const assist::NavigatorStatus& st = cycle->status;
      out_ << ',' << assist::toString(st.state) << ',' << st.progress << ',' << st.progress_rate << ','
           << st.mpc.solve_ms;
    } else {
      out_ << ",,,,";
    }
    for (int k : kHorizonStages) {
      const auto& sk = cycle ? cycle->status.mpc.horizon.skeleton : std::vector<std::array<Eigen::Vector3d, 4>>{};
      for (int axis = 0; axis < 3; ++axis) {
        out_ << ',';
        if (k < static_cast<int>(sk.size())) out_ << sk[k][3][axis];
      }
    }
    out_ << '\n';
  }

 private:
  std::ofstream out_;
};

}  // namespace

std::string resolveScenarioPath(const std::string& path, const std::string& scenario_file) {
  const fs::path p(path);
  if (p.is_absolute() || fs::exists(p)) return p.string();
  std::error_code ec;
  fs::path dir = fs::absolute(fs::path(scenario_file), ec).parent_path();
  for (; !dir.empty(); dir = dir.parent_path()) {
    if (fs::exists(dir / p)) return (dir / p).string();
    if (dir == dir.root_path()) break;
  }
  throw ScenarioError("'" + path + "' not found (looked relative to the working directory and to the folders above "
                      "the scenario file)");
}

ScenarioResult runScenario(const Scenario& s, const RunOptions& options) {
  const auto wall_start = std::chrono::steady_clock::now();
  refuseUnsupported(s);
  const CraneModel model = loadCraneModel(resolveScenarioPath(s.crane_path, options.scenario_file));
  refuseUnsupportedFaults(s, model);
  const JointVectorD q0 = startConfiguration(model, s);

  Plant plant(model, q0);
  std::optional<BlindGoalRun> goal_run;
  std::optional<NavigatedRun> nav_run;
  double mpc_budget_ms = 0;
  double control_period = 0, reached_tolerance = 0;  // s, m: from mpc.json and navigator.json below
  const double planner_budget_s = options.wall_clock_budgets ? planning::PlannerOptions{}.time_budget : kUncutPlannerBudgetS;
  {
    const fs::path config_dir = !options.config_dir.empty()
                                    ? fs::path(options.config_dir)
                                    : fs::path(resolveScenarioPath(s.crane_path, options.scenario_file)).parent_path();
    perception::PerceptionConfig perception_config = perception::loadPerceptionConfig((config_dir / "perception.json").string());
    if (s.unknown_policy) perception_config.unknown_policy = *s.unknown_policy;
    // The control period is the MPC's step and "reached" the navigator's tolerance, as in
    // the service (which refuses a control rate other than the step), for every run.
    assist::NavigatorConfig nav_config = assist::loadNavigatorConfig((config_dir / "navigator.json").string());
    mpc::MpcConfig mpc_config = mpc::loadMpcConfig((config_dir / "mpc.json").string());
    control_period = mpc_config.step;
    reached_tolerance = nav_config.reached_tolerance;
    if (s.mpc) {
      nav_config.collision = s.collision;
      mpc_budget_ms = mpc_config.budget_ms;
      // Every solve runs to its iteration cap, never cut by the wall clock, so that a
      // scenario ends the same way on any machine and under any load; budget_overruns
      // counts the solves that took longer than the service's budget.
      if (!options.wall_clock_budgets) mpc_config.budget_ms = kUncutMpcBudgetMs;
      nav_run.emplace(model, perception_config, mpc_config, nav_config,
                      loadSupervisorLimits(config_dir / "server.json", s.has_operator),
                      loadJointCheck(config_dir / "server.json"), s, planner_budget_s);
    } else if (s.goal_ee) {
      goal_run.emplace(model, perception_config, s, planner_budget_s);
    }
  }
  double inside_since = -1;  // start of the current stretch with the gripper at the goal
  // Plot samples every 50 ms: sway relative to rest, clearance per link.
  std::vector<double> plot_t;
  std::vector<PlotPanel> plot = {
      {"sway angle from rest", "rad", {{"sway_pitch", "#1f5fbf", {}}, {"sway_roll", "#d4572a", {}}}},
      {"clearance to the true geometry", "m", {{"boom", "#333333", {}}, {"arm", "#2a9d4b", {}}, {"gripper", "#8e44ad", {}}}}};
  double next_plot = 0;
  TraceWriter trace(options.trace_csv);
  ScenarioResult r;
  r.name = s.name;
  std::fill(std::begin(r.min_clearance), std::end(r.min_clearance), std::numeric_limits<double>::infinity());

  double last_disturbance_end = 0;
  for (const Disturbance& d : s.disturbances) last_disturbance_end = std::max(last_disturbance_end, d.t + d.duration);
  last_disturbance_end = std::max(last_disturbance_end, lastStickRelease(s));
  double last_outside = -1;  // last time a sway angle was outside the band, after the disturbances
  double next_control = 0, next_trace = 0;
  PassiveVectorD rest = passiveEquilibrium(model, q0.head<kActuated>());
  ActuatedVectorD rest_for = q0.head<kActuated>();

  const double h = plant.step();
  while (plant.time() < s.duration - 1e-9) {
    const double t = plant.time();
    if (t >= next_control - 1e-9) {
      if (nav_run) {
        const std::optional<ActuatedVectorD> u = nav_run->tick(s.scene, plant.q(), plant.measure());
        if (u) {
          plant.commandVelocities(*u);
        } else {
          plant.commandValves(ActuatedVectorD::Zero());  // no usable joint feedback, or a dead bus: valves neutral
        }
        Sample sample;
        sample.t = t;
        sample.valves_neutral = !u;
        sample.q = plant.q();
        sample.qd = plant.state().segment<kJoints>(kJoints);
        sample.grapple = tcpPosition(model, sample.q);
        sample.tip = tipPosition(model, sample.q);
        sample.state = assist::toString(nav_run->last().status.state);
        sample.gate = nav_run->last().status.gate;
        if (nav_run->last().status.stop_reason) sample.stop_reason = assist::toString(nav_run->last().status.stop_reason->code);
        r.samples.push_back(sample);
        if (options.on_period) {
          PeriodView view;
          view.t = t;
          view.q = sample.q;
          view.qd = sample.qd;
          view.cycle = &nav_run->last();
          view.mode = nav_run->mode();
          view.field = nav_run->field();
          view.scans = &nav_run->lastScans();
          if (t >= kMappingTime - 1e-9) view.goal = nav_run->goal();
          view.plans = nav_run->plans();
          if (nav_run->plans() > 0 && nav_run->plan().ok) view.reference = &nav_run->plan().reference;
          view.stage_s = control_period;
          options.on_period(view);
        }
        // How near the crane came to space not known free in the map it was steered by.
        if (const auto field = nav_run->field(); field && field->tracksObservedSpace()) {
          double least = r.min_unobserved_clearance.value_or(std::numeric_limits<double>::infinity());
          for (const crane::LinkClearance& c : crane::linkClearances(
                   crane::collisionSpheres(model, sample.q),
                   [&](const Eigen::Vector3d& p) { return field->notKnownFreeDistance(p); })) {
            least = std::min(least, c.value);
          }
          r.min_unobserved_clearance = least;
        }
      } else if (goal_run) {
        plant.commandVelocities(goal_run->tick(s.scene, plant.q(), plant.measure()));
      } else {
        plant.commandValves(ActuatedVectorD::Zero());  // hold: valves neutral
      }
      next_control += control_period;
    }
    const Eigen::Vector3d force = disturbanceForce(s, t);
    plant.setForceOnGripper(force);
    plant.advance(h);

    const JointVectorD q = plant.q();
    if ((q.head<kActuated>() - rest_for).cwiseAbs().maxCoeff() > 1e-6) {
      rest_for = q.head<kActuated>();
      rest = passiveEquilibrium(model, rest_for);
    }
    const double deviation = (q.tail<kPassive>() - rest).cwiseAbs().maxCoeff();
    r.sway_max_amplitude = std::max(r.sway_max_amplitude, deviation);
    if (plant.time() >= last_disturbance_end && deviation > kSettledBand) last_outside = plant.time();
    const auto c = clearances(model, s.scene, q, plant.time());
    for (int link = 0; link < kLinks; ++link) r.min_clearance[link] = std::min(r.min_clearance[link], c[link]);
    r.pump_flow_max_ratio = std::max(r.pump_flow_max_ratio, plant.pumpFlow() / model.pump_max_flow);
    const std::optional<GripperPose> goal =
        goal_run ? std::optional<GripperPose>(goal_run->goal()) : (nav_run ? nav_run->goal() : std::nullopt);
    if (goal) {
      const GripperPose g = gripperPose(model, q);
      const double error = std::hypot(g.x - goal->x, g.y - goal->y, g.z - goal->z);
      r.final_ee_error = error;
      if (goal_run && goal_run->plan().ok) {
        r.final_tip_error = (tipPosition(model, q) - tipPosition(model, goal_run->plan().goal)).norm();
      } else if (nav_run && nav_run->havePlan()) {
        r.final_tip_error = (tipPosition(model, q) - tipPosition(model, nav_run->planGoal())).norm();
      }
      if (error <= reached_tolerance) {
        if (inside_since < 0) inside_since = plant.time();
      } else {
        inside_since = -1;
      }
    }
    if (!options.plot_svg.empty() && plant.time() >= next_plot - 1e-9) {
      plot_t.push_back(plant.time());
      plot[0].series[0].values.push_back(q[kSwayPitch] - rest[0]);
      plot[0].series[1].values.push_back(q[kSwayRoll] - rest[1]);
      for (int link = 0; link < kLinks; ++link) plot[1].series[link].values.push_back(std::min(c[link], 3.0));
      next_plot += 0.05;
    }
    if (trace.enabled() && plant.time() >= next_trace - 1e-9) {
      trace.row(plant.time(), plant, force, rest, c, nav_run ? &nav_run->last() : nullptr);
      next_trace += options.trace_period;
    }
  }

  if (!options.plot_svg.empty()) writeSvgPlot(options.plot_svg, s.name, plot_t, plot);
  for (double c : r.min_clearance) r.collided = r.collided || c < 0;
  r.outcome = r.collided ? "collided" : "timeout";
  if (nav_run) {
    const assist::NavigatorStatus& st = nav_run->last().status;
    if (nav_run->pipeline().occupancy().tracksKnownFree()) {
      r.unvouched_swept_cells = nav_run->pipeline().occupancy().unvouchedGrants();
    }
    if (st.stop_reason) r.stop_reason = StopReason{assist::toString(st.stop_reason->code), st.stop_reason->text};
    if (!r.collided) {
      if (st.stop_reason && (st.state == assist::NavigatorState::kStopped || st.state == assist::NavigatorState::kStopping)) {
        r.outcome = "stopped";
      } else if (nav_run->goal() && inside_since >= 0) {
        r.outcome = "reached";
        r.time_to_goal = inside_since;
      }
    }
    MpcFigures f;
    f.solve_ms_p50 = perception::percentile(nav_run->solveTimes(), 0.5);
    f.solve_ms_p99 = perception::percentile(nav_run->solveTimes(), 0.99);
    f.solve_ms_max = perception::percentile(nav_run->solveTimes(), 1.0);
    f.cycles = static_cast<int>(nav_run->solveTimes().size());
    f.budget_overruns = static_cast<int>(std::count_if(nav_run->solveTimes().begin(), nav_run->solveTimes().end(),
                                                       [&](double ms) { return ms > mpc_budget_ms; }));
    f.budget_stops = nav_run->budgetStops();
    f.failures = nav_run->failures();
    f.iterations_mean = f.cycles ? static_cast<double>(nav_run->iterations()) / f.cycles : 0.0;
    f.plans = nav_run->plans();
    f.replans = st.replans;
    f.solve_ms = nav_run->solveTimes();
    f.cpu_ms = nav_run->cpuTimes();
    f.preemptions = nav_run->preemptions();
    r.mpc = f;
  }
  if (goal_run && !r.collided) {
    if (goal_run->failed()) {
      r.outcome = "stopped";
      r.stop_reason = StopReason{planning::toString(goal_run->plan().error), goal_run->plan().message};
    } else if (inside_since >= 0) {
      r.outcome = "reached";
      r.time_to_goal = inside_since;
    }
  }
  const double settled_at = std::max(last_outside, last_disturbance_end);
  // Settled only if the band held for a meaningful stretch before the run ended.
  if (last_outside < s.duration - 2 * control_period) r.sway_settling_time = settled_at - last_disturbance_end;
  r.simulated_time = plant.time();
  r.wall_time = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  return r;
}

nlohmann::ordered_json toJson(const ScenarioResult& r) {
  using json = nlohmann::ordered_json;
  const auto opt = [](const std::optional<double>& v) { return v ? json(*v) : json(nullptr); };
  json j;
  j["name"] = r.name;
  j["outcome"] = r.outcome;
  j["stop_reason"] = r.stop_reason ? json{{"code", r.stop_reason->code}, {"text", r.stop_reason->text}} : json(nullptr);
  j["collided"] = r.collided;
  j["time_to_goal"] = opt(r.time_to_goal);
  j["final_ee_error"] = opt(r.final_ee_error);
  j["final_tip_error"] = opt(r.final_tip_error);
  j["min_clearance"] = {{"boom", r.min_clearance[0]}, {"arm", r.min_clearance[1]}, {"gripper", r.min_clearance[2]}};
  j["min_unobserved_clearance"] = r.min_unobserved_clearance ? nlohmann::ordered_json(*r.min_unobserved_clearance) : nullptr;
  j["unvouched_swept_cells"] = r.unvouched_swept_cells ? nlohmann::ordered_json(*r.unvouched_swept_cells) : nullptr;
  j["sway"] = {{"max_amplitude", r.sway_max_amplitude}, {"settling_time", opt(r.sway_settling_time)}};
  j["pump_flow"] = {{"max_ratio", r.pump_flow_max_ratio}};
  if (r.mpc) {
    const MpcFigures& f = *r.mpc;
    j["mpc"] = {{"solve_ms_p50", f.solve_ms_p50}, {"solve_ms_p99", f.solve_ms_p99}, {"solve_ms_max", f.solve_ms_max},
                {"budget_overruns", f.budget_overruns}, {"budget_stops", f.budget_stops}, {"failures", f.failures},
                {"iterations_mean", f.iterations_mean}, {"cycles", f.cycles}, {"plans", f.plans},
                {"replans", f.replans}};
  } else {
    j["mpc"] = nullptr;  // the plant ran without the MPC
  }
  j["simulated_time"] = r.simulated_time;
  j["wall_time"] = r.wall_time;
  return j;
}

}  // namespace craneassist::sim
