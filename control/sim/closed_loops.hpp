// The two closed loops the scenario runner drives, one control period per tick: auto mode
// tracked blindly (BlindGoalRun: the plan without the MPC), and the whole pipeline
// (NavigatedRun: simulated LiDARs -> perception -> supervisor and navigator with the MPC,
// the planner asked at once), with the scenario's faults injected where the service's
// simulated backend injects them. Internal to scenario_runner.cpp.
#pragma once

#include <optional>
#include <vector>

#include "control/assist/joint_check.hpp"
#include "control/assist/navigator.hpp"
#include "control/assist/supervisor.hpp"
#include "control/sim/faults.hpp"
#include "control/sim/plant.hpp"
#include "control/sim/scenario_file.hpp"
#include "perception/perception_pipeline.hpp"
#include "perception/scene.hpp"
#include "planning/vpsto_planner.hpp"

namespace craneassist::sim::loops {

using namespace craneassist::crane;

inline constexpr double kMappingTime = 1.0;      // s of mapping before the first global plan (DESIGN.md)
inline constexpr double kTrackingGain = 1.0;     // 1/s, position feedback on top of the reference velocity

inline assist::Mode toMode(OperatorMode m) {
  switch (m) {
    case OperatorMode::Manual: return assist::Mode::kManual;
    case OperatorMode::Assist: return assist::Mode::kAssist;
    case OperatorMode::Tip: return assist::Mode::kTip;
    case OperatorMode::Auto: return assist::Mode::kAuto;
  }
  return assist::Mode::kAuto;
}

// The operator's side at time t: each timeline entry's fields hold from its time on, the
// ones it leaves out carry over (before the first: auto, sticks neutral, enable released).
struct OperatorSide {
  assist::Mode mode = assist::Mode::kAuto;
  ActuatedVectorD axes = ActuatedVectorD::Zero();
  bool enable = false;
  bool heartbeat = true, joystick = true, joint_feedback = true;  // the watched inputs arrive
};

inline OperatorSide operatorAt(const Scenario& s, double t) {
  OperatorSide o;
  for (const OperatorEntry& e : s.operator_timeline) {
    if (e.t > t + 1e-9) break;
    if (e.mode) o.mode = toMode(*e.mode);
    if (e.axes) {
      for (int j = 0; j < kActuated; ++j) o.axes[j] = (*e.axes)[j];
    }
    if (e.enable) o.enable = *e.enable;
    if (e.heartbeat) o.heartbeat = *e.heartbeat;
    if (e.joystick) o.joystick = *e.joystick;
    if (e.joint_feedback) o.joint_feedback = *e.joint_feedback;
  }
  return o;
}


// Auto mode without the MPC: the simulated LiDARs map the scene at 10 Hz, the first second
// only maps, then PFRC-VP-STO plans to the goal on the distance field and the actuators
// track the reference blindly (reference velocity plus position feedback, through the
// nominal valve map).
class BlindGoalRun {
 public:
  BlindGoalRun(const CraneModel& m, const perception::PerceptionConfig& config, const Scenario& s,
               double planner_budget_s)
      : m_(m), pipeline_(m, config), lidars_(perception::simulatedLidars(m, config)),
        goal_{(*s.goal_ee)[0], (*s.goal_ee)[1], (*s.goal_ee)[2], (*s.goal_ee)[3]}, ground_z_(s.scene.ground_z),
        planner_budget_s_(planner_budget_s) {}

  // One control period: a scan, then the command for the next period.
  ActuatedVectorD tick(const perception::Scene& scene, const JointVectorD& q_true, const JointMeasurement& y) {
    pipeline_.process(perception::scanAll(lidars_, scene, q_true, y.time), y.q);
    if (!planned_ && y.time >= kMappingTime - 1e-9) plan(y);
    if (!plan_.ok) return ActuatedVectorD::Zero();
    const planning::SplineSample d = plan_.reference.evaluate(y.time - plan_start_);
    return d.velocity + kTrackingGain * (d.position - y.q.head<kActuated>());
  }

  bool failed() const { return planned_ && !plan_.ok; }
  const planning::PlanResult& plan() const { return plan_; }
  const GripperPose& goal() const { return goal_; }

 private:
  void plan(const JointMeasurement& y) {
    planned_ = true;
    planning::PlannerOptions options;
    options.ground_z = ground_z_;
    options.time_budget = planner_budget_s_;
    plan_ = planning::planToPose(m_, planning::SnapshotDistance(pipeline_.snapshot()), y.q, goal_, options);
    plan_start_ = y.time;
  }

  const CraneModel& m_;
  perception::PerceptionPipeline pipeline_;
  std::vector<perception::SimulatedLidar> lidars_;
  GripperPose goal_;
  double ground_z_;
  double planner_budget_s_;
  bool planned_ = false;
  planning::PlanResult plan_;
  double plan_start_ = 0;
};

// The whole pipeline with the MPC: the simulated LiDARs map the scene at 10 Hz, the
// navigator runs one cycle per period on the latest field (holding still, damping the
// sway, when there is no goal); after 1 s of mapping the goal is handed over, and every
// plan the navigator asks for (the first and the re-plans) is made at once on the field of
// that moment. Planning therefore takes no simulated time here (in the server it runs on
// its own thread while the navigator holds).
class NavigatedRun {
 public:
  NavigatedRun(const CraneModel& m, const perception::PerceptionConfig& config, const mpc::MpcConfig& mpc_config,
               const assist::NavigatorConfig& nav_config, const assist::SupervisorConfig& limits,
               const assist::JointCheckConfig& joint_check, const Scenario& s, double planner_budget_s)
      : m_(m), pipeline_(m, config), lidars_(perception::simulatedLidars(m, config)),
        navigator_(m, mpc_config, nav_config), supervisor_(limits), joint_check_(m, joint_check),
        perception_gate_(m, joint_check), ground_z_(s.scene.ground_z), planner_budget_s_(planner_budget_s),
        scenario_(s), faults_(s.faults) {
    if (s.goal_ee) goal_ = GripperPose{(*s.goal_ee)[0], (*s.goal_ee)[1], (*s.goal_ee)[2], (*s.goal_ee)[3]};
    // With an operator timeline the operator holds the enable button (or not) for auto.
    navigator_.setEnableRequired(limits.enable_required);
    // Each simulated sensor's mount index (lidar_dropout names sensors by it).
    for (const perception::SimulatedLidar& l : lidars_) {
      for (std::size_t i = 0; i < m.lidar_mounts.size(); ++i) {
        if (m.lidar_mounts[i].name == l.mount().name) mount_of_.push_back(static_cast<int>(i));
      }
    }
    lidar_stamps_.assign(lidars_.size(), -1.0);
  }

  // One control cycle at the reading's time: the command for the plant, or nothing when
  // the valves are neutral (the supervisor's verdict, or a bus that carries nothing).
  std::optional<ActuatedVectorD> tick(const perception::Scene& scene, const JointVectorD& q_true,
                                      const JointMeasurement& measured) {
    const double now = measured.time;
    const OperatorSide op = operatorAt(scenario_, now);
    // The faults: what the sensors and the bus hand over now.
    const bool bus_off = faults_.busOff(now);
    JointMeasurement reading = measured;
    faults_.corruptJoints(now, reading.q, reading.qd);
    // The watched inputs: each arrives (its stamp is now, on the sensors' clock for the
    // joints) unless the timeline or a fault holds it off; without joint readings the loop
    // works on the last one, as the service does.
    if (op.heartbeat) heartbeat_ = now;
    if (op.joystick && !bus_off) joystick_ = now;
    const bool joints_arrive = op.joint_feedback && !bus_off;
    if (joints_arrive) joints_ = now + faults_.clockOffset(now);
    if (joints_arrive || !last_reading_) last_reading_ = reading;
    // Judged (assist::JointCheck): the navigator steers on the last plausible reading.
    const std::string joint_fault = joints_ >= 0 ? joint_check_.check(joints_, last_reading_->q, last_command_) : "";
    if (joint_fault.empty() && joints_ >= 0) plausible_ = *last_reading_;
    const JointMeasurement& y = plausible_ ? *plausible_ : *last_reading_;
    // Perception: every sensor's frame unless it dropped out, one step unless it stalls,
    // the crane placed at the reading only if that reading is admitted.
    std::vector<perception::PointCloud> scans = perception::scanAll(lidars_, scene, q_true, now);
    std::vector<perception::PointCloud> arrived;
    for (std::size_t i = 0; i < scans.size(); ++i) {
      if (faults_.lidarDropped(now, mount_of_[i])) continue;
      lidar_stamps_[i] = now;
      arrived.push_back(std::move(scans[i]));
    }
    if (!arrived.empty() && !faults_.perceptionStalled(now) && joints_ >= 0 &&
        perception_gate_.admit(joints_, last_reading_->q, true, joint_fault.empty())) {
      pipeline_.process(arrived, last_reading_->q);
      last_scans_ = std::move(arrived);
    } else {
      last_scans_.clear();
    }
    if (op.mode != navigator_.mode()) {
      navigator_.setMode(op.mode);
      supervisor_.setOperatorGoal(false);
      goal_given_ = false;  // a mode change drops the goal; auto again takes it anew
    }
    if (goal_ && !goal_given_ && now >= kMappingTime - 1e-9 && op.mode == assist::Mode::kAuto) {
      goal_given_ = navigator_.setGoal(*goal_);
      supervisor_.setOperatorGoal(goal_given_);  // the scenario's goal stands for an operator's
    }
    const std::vector<OperatorEntry>& timeline = scenario_.operator_timeline;
    for (; next_entry_ < timeline.size() && timeline[next_entry_].t <= now + 1e-9; ++next_entry_) {
      if (!timeline[next_entry_].resume) continue;
      joint_check_.acknowledge();  // takes effect with the next reading, as in the service
      if (navigator_.resume()) supervisor_.setOperatorGoal(navigator_.mode() == assist::Mode::kAuto);
    }
    assist::SupervisorInput watch;
    watch.now = now;
    watch.heartbeat = heartbeat_;
    watch.joints = joints_;
    watch.joints_fault = joint_fault;
    watch.joystick = joystick_;
    watch.joystick_valid = true;
    watch.mode = navigator_.mode();
    watch.state = navigator_.state();
    for (std::size_t i = 0; i < lidars_.size(); ++i) watch.lidars.push_back({lidars_[i].mount().name, lidar_stamps_[i]});
    const assist::SupervisorVerdict verdict = supervisor_.check(watch);
    if (verdict.stop) navigator_.requestStop(verdict.stop->code, verdict.stop->detail);
    if (!plausible_) {  // never a plausible reading: nothing to steer on
      last_ = assist::CycleOutput{};
      last_.status.solved = false;
      last_.status.state = navigator_.state();
      last_.status.mode = navigator_.mode();
      last_.status.stop_reason = assist::stopReason(
          joints_ < 0 ? assist::StopCode::kJointFeedbackStale : assist::StopCode::kJointFeedbackInvalid,
          joint_fault.empty() ? "(no joint reading received yet)" : std::string("(").append(joint_fault).append(")"));
      last_command_.setZero();
      return std::nullopt;
    }
    assist::CycleInput in;
    in.time = now;
    in.q = y.q;
    in.qd = y.qd;
    in.field = pipeline_.snapshot();
    in.op.present = verdict.joystick_present;
    if (in.op.present) {
      in.op.axes = op.axes;
      in.op.enable = op.enable;
    }
    last_ = navigator_.cycle(in);
    if (last_.plan_request) {
      planning::PlannerOptions options;
      options.ground_z = ground_z_;
      options.time_budget = planner_budget_s_;
      ++plans_;
      assist::PlanAnswer a;
      a.id = last_.plan_request->id;
      try {
        if (faults_.plannerThrows(now)) throw InjectedPlannerFault();
        plan_ = planning::planObserved(m_, pipeline_.snapshot(), last_.plan_request->start, last_.plan_request->goal,
                                       options);
        a.ok = plan_.ok;
        a.provisional = plan_.provisional;
        if (plan_.ok) {
          a.reference = std::make_shared<planning::CubicSpline>(plan_.reference);
          have_plan_ = true;
          plan_goal_ = plan_.goal;
        }
        a.error_code = assist::stopCodeOf(plan_.error);
        a.error_message = plan_.message;
        if (plan_.error == planning::PlanError::kNoCollisionFreePath) a.goal_joints = plan_.goal;
      } catch (const std::exception& e) {  // as the service's planner worker answers one
        a.ok = false;
        a.error_code = assist::StopCode::kPlannerFailure;
        a.error_message = std::string("(").append(e.what()).append(")");
      }
      navigator_.planAnswer(a);
    }
    const mpc::MpcSolution& sol = last_.status.mpc;
    if (last_.status.solved) {  // manual mode while the operator drives solves nothing
      solve_ms_.push_back(sol.solve_ms);
      cpu_ms_.push_back(sol.cpu_ms);
      preemptions_.push_back(sol.preemptions);
      iterations_ += sol.iterations;
      if (sol.status == mpc::SolveStatus::kBudget) ++budget_stops_;
      if (!sol.usable) ++failures_;
    }
    if (!verdict.feedback_fresh || bus_off) {  // on a dead bus no valve frame arrives: the spools close
      navigator_.commandOverridden();
      last_command_.setZero();
      return std::nullopt;
    }
    last_command_ = last_.command;
    return last_.command;
  }

  const assist::CycleOutput& last() const { return last_; }
  // The clouds this tick put into the map (none when perception skipped it).
  const std::vector<perception::PointCloud>& lastScans() const { return last_scans_; }
  // The last plan answered (plans() counts them); its reference when it succeeded.
  const planning::PlanResult& plan() const { return plan_; }
  assist::Mode mode() const { return navigator_.mode(); }
  std::shared_ptr<const perception::DistanceFieldSnapshot> field() const { return pipeline_.snapshot(); }
  const perception::PerceptionPipeline& pipeline() const { return pipeline_; }
  const std::optional<GripperPose>& goal() const { return goal_; }
  bool havePlan() const { return have_plan_; }
  const JointVectorD& planGoal() const { return plan_goal_; }
  const std::vector<double>& solveTimes() const { return solve_ms_; }
  const std::vector<double>& cpuTimes() const { return cpu_ms_; }
  const std::vector<long>& preemptions() const { return preemptions_; }
  long iterations() const { return iterations_; }
  int budgetStops() const { return budget_stops_; }
  int failures() const { return failures_; }
  int plans() const { return plans_; }

 private:
  const CraneModel& m_;
  perception::PerceptionPipeline pipeline_;
  std::vector<perception::SimulatedLidar> lidars_;
  assist::Navigator navigator_;
  assist::Supervisor supervisor_;
  assist::JointCheck joint_check_;
  assist::PerceptionJointGate perception_gate_;
  double ground_z_;
  double planner_budget_s_;
  const Scenario& scenario_;
  FaultInjector faults_;
  std::vector<int> mount_of_;          // per simulated sensor: its crane.json mount index
  std::vector<double> lidar_stamps_;   // per simulated sensor: its last frame
  double heartbeat_ = -1, joystick_ = -1, joints_ = -1;  // stamps of the watched inputs
  std::optional<JointMeasurement> last_reading_;  // the last that arrived, as it arrived
  std::optional<JointMeasurement> plausible_;     // the last that passed joint_check_
  ActuatedVectorD last_command_ = ActuatedVectorD::Zero();  // sent last cycle (0: neutral)
  std::size_t next_entry_ = 0;  // the first timeline entry whose resume is still ahead
  std::optional<GripperPose> goal_;
  bool goal_given_ = false;
  assist::CycleOutput last_;
  std::vector<perception::PointCloud> last_scans_;
  planning::PlanResult plan_;
  bool have_plan_ = false;
  JointVectorD plan_goal_ = JointVectorD::Zero();
  std::vector<double> solve_ms_, cpu_ms_;
  std::vector<long> preemptions_;
  long iterations_ = 0;
  int budget_stops_ = 0, failures_ = 0, plans_ = 0;
};

}  // namespace craneassist::sim::loops
