// The navigator: one control cycle from (time, measured joints, distance-field snapshot,
// planner results, operator commands) to (commanded velocities, status, plan requests).
// No threads, no clocks: the server's control loop and the scenario runner step the same
// code, and the host runs the planner when asked (the navigator never waits for it).
//
// States: idle (holding, no goal), planning (a plan was requested; holding), moving
// (the MPC follows the plan), stopping (decelerating within the acceleration limits with
// a stop reason), stopped (at rest with the reason: joints still and the load settled),
// reached (at the plan's end, within the tolerance, at rest and settled; holding the goal,
// with integral action against the valves' static error), fault.
// Holding and stopping are the MPC too, on a fixed reference with its progress frozen: it
// damps the sway and keeps clear of obstacles while standing.
// The supervisor: blocked_by_obstacle (progress rate held near zero short of the goal,
// after the configured number of global re-plans from the current state), map_stale,
// joint_limit, solver_failure (no usable iterate: the rest of the last good horizon, then
// a braking profile; never a jump in the command), operator_stop.
#pragma once

#include <cmath>
#include <cstdint>
#include <deque>
#include <memory>
#include <optional>
#include <string>

#include <nlohmann/json_fwd.hpp>

#include "control/assist/joystick.hpp"
#include "control/assist/stop_code.hpp"
#include "control/crane/kinematics.hpp"
#include "control/crane/parameters.hpp"
#include "control/mpc/mpc_controller.hpp"
#include "planning/cubic_spline.hpp"
#include "planning/vpsto_planner.hpp"

namespace craneassist::assist {

enum class NavigatorState { kIdle, kPlanning, kMoving, kStopping, kStopped, kReached, kFault };
const char* toString(NavigatorState s);

// One of DESIGN.md's stop reasons with the sentence shown to the operator.
struct StopReason {
  StopCode code = StopCode::kOperatorStop;
  std::string text;
};
// The operator's sentence for a code (stop_code.cpp); `detail` is appended.
StopReason stopReason(StopCode code, const std::string& detail = "");
// The stop for a planner's failure.
StopCode stopCodeOf(planning::PlanError error);

// Where unobserved space, not an obstacle, holds the crane back at q: the link whose
// sphere has the smallest effective clearance, when the field's not-known-free part binds
// there, and the nearest such point. Nothing when the field does not track observed space
// or an occupied cell binds.
struct UnobservedBlocker {
  int link = 0;            // crane::Link
  Eigen::Vector3d where;   // world frame, m
};
// Whether unobserved space, not an obstacle, is what the link's nearest sphere at q is
// closest to (false without a not-known-free field).
bool linkHeldByUnobserved(const crane::CraneModel& model, const perception::DistanceFieldSnapshot& field,
                          const crane::JointVectorD& q, int link);
std::optional<UnobservedBlocker> unobservedBlocker(const crane::CraneModel& model,
                                                   const perception::DistanceFieldSnapshot& field,
                                                   const crane::JointVectorD& q);
// Whether some link's sphere at q lies inside occupied space that a sensor has seen (the
// occupied field alone, unobserved space aside).
bool standsInSeenObstacle(const crane::CraneModel& model, const perception::DistanceFieldSnapshot& field,
                          const crane::JointVectorD& q);

// Short of the plan's end, "no progress" is judged on the plan's progress tau over a
// window: blocked when tau advanced less than rate * window. Held at a border the MPC's
// taudot_0 spikes above the threshold now and then (measured: 0 to 0.7 within a second
// while the crane stood), so a test per cycle kept being reset and never judged.
class ProgressWindow {
 public:
  ProgressWindow(double window_s, double step_s, double rate)
      : samples_(static_cast<std::size_t>(std::lround(window_s / step_s))), span_s_(samples_ * step_s), rate_(rate) {}
  // Adds this cycle's tau; true when the window is full and tau advanced too little over it.
  bool blocked(double tau) {
    taus_.push_back(tau);
    if (taus_.size() > samples_ + 1) taus_.pop_front();
    return taus_.size() == samples_ + 1 && taus_.back() - taus_.front() < rate_ * span_s_;
  }
  void reset() { taus_.clear(); }

 private:
  std::size_t samples_;
  double span_s_, rate_;
  std::deque<double> taus_;
};

struct NavigatorConfig {
  double map_stale_s = 1.0;            // field older than this: map_stale
  double blocked_progress_rate = 0.2;  // taudot_0 averaged below this over blocked_time_s: blocked
  double blocked_time_s = 1.5;         // s, that window
  // m: at the plan's end short of the goal, the grapple centre must come this much closer
  // to the goal within blocked_time_s, else the way counts as blocked.
  double blocked_approach = 0.03;
  int replan_tries = 2;                // global re-plans before blocked_by_obstacle
  // A provisional plan (through space no sensor has seen yet) held at the border of that
  // space: re-planned from there, after the sensors have looked, up to this many times
  // before the stop says unobserved_space.
  int look_tries = 3;
  double reached_tolerance = 0.1;      // m, grapple centre to the goal at the plan's end
  double joint_limit_tolerance = 0.05; // rad or m beyond a limit: joint_limit
  double stopped_velocity = 0.02;      // rad/s or m/s: at rest
  double stopped_sway_rate = 0.05;     // rad/s: the load has settled (stopped and reached need it)
  // At the plan's end the valves' deadband leaves a static error that the MPC (no integral
  // action) cannot see; the hold reference is shifted by the integral of the actuated
  // joints' error, at this gain (1/s) and up to this magnitude (rad or m) per joint.
  double goal_integral_gain = 0.5;
  double goal_integral_limit = 0.05;
  double goal_integral_deadzone = 0.002;  // rad or m: a joint this close integrates no further (no hunting)
  bool collision = true;               // the MPC's collision terms
  JoystickConfig joystick;             // navigator.json's "joystick": the modes' stick mapping and gate
};
// At rest, the one definition: the actuated joints still (below stopped_velocity) and the
// load settled (its sway rates below stopped_sway_rate, times `sway_factor`). The MPC
// keeps moving the crane to damp a swinging load, which must not read as "stopped".
bool jointsStill(const NavigatorConfig& c, const crane::JointVectorD& qd);
bool loadSettled(const NavigatorConfig& c, const crane::JointVectorD& qd, double sway_factor = 1.0);
inline bool atRest(const NavigatorConfig& c, const crane::JointVectorD& qd) { return jointsStill(c, qd) && loadSettled(c, qd); }

NavigatorConfig parseNavigatorConfig(const nlohmann::json& j);
NavigatorConfig loadNavigatorConfig(const std::string& path);

struct PlanRequest {
  std::uint64_t id = 0;
  crane::JointVectorD start = crane::JointVectorD::Zero();
  crane::GripperPose goal;
  bool replan = false;  // a re-plan from a blocked state (not the operator's first)
};

// The planner's answer to a request.
struct PlanAnswer {
  std::uint64_t id = 0;
  bool ok = false;
  std::shared_ptr<const planning::CubicSpline> reference;
  StopCode error_code = StopCode::kNoCollisionFreePath;  // when !ok: goal_unreachable, no_collision_free_path, map_stale
  std::string error_message;
  // The planner's target configuration when it had one (no_collision_free_path): where
  // unobserved space holds the goal, the stop says unobserved_space instead.
  std::optional<crane::JointVectorD> goal_joints;
  // The path passes through space no sensor has seen (planning::planObserved): followed
  // as far as known-free space reaches, then planned again from there.
  bool provisional = false;
};

struct CycleInput {
  double time = 0;  // s
  crane::JointVectorD q = crane::JointVectorD::Zero();
  crane::JointVectorD qd = crane::JointVectorD::Zero();
  std::shared_ptr<const perception::DistanceFieldSnapshot> field;
  OperatorInput op;  // the joystick (ignored in auto mode but for the enable button)
};

struct NavigatorStatus {
  NavigatorState state = NavigatorState::kIdle;
  Mode mode = Mode::kAuto;
  std::optional<StopReason> stop_reason;
  double progress = 0;       // tau / plan duration, [0, 1]
  double eta = 0;            // s to the plan's end at the nominal rate
  double progress_rate = 0;  // taudot_0
  int replans = 0;           // re-plans used for the current goal
  bool provisional = false;  // the plan followed passes through space not yet seen
  int looks = 0;             // re-plans from the border of unobserved space for this goal
  mpc::MpcSolution mpc;      // this cycle's solve (horizon, timing, predicted clearance)
  bool solved = true;        // false: no solve this cycle (manual mode while the operator drives)
  bool fallback = false;     // the command came from the fallback, not from this solve
  // Joystick modes: the fraction of the operator's requested motion the assist let through
  // this cycle (manual: the gate's scale; assist and tip: the MPC's progress rate), and
  // the link that held it back (-1: none, or not known).
  double gate = 1;
  int gate_link = -1;
  // The gate_link is held back by space no sensor has seen (not known free), not by an
  // obstacle: the gate holds at the border of unobserved space, and the status says so.
  bool gate_unobserved = false;
};

struct CycleOutput {
  crane::ActuatedVectorD command = crane::ActuatedVectorD::Zero();  // commanded velocities
  std::optional<PlanRequest> plan_request;
  NavigatorStatus status;
};

class Navigator {
 public:
  Navigator(const crane::CraneModel& model, const mpc::MpcConfig& mpc_config, const NavigatorConfig& config);

  // The operator's goal (auto mode only; false in the others): a plan is requested at the
  // next cycle.
  bool setGoal(const crane::GripperPose& goal);
  // Mode change, from the cab display or a joystick button, taken at the next cycle. The
  // crane decelerates from whatever it was doing (a goal is dropped); a stop with a reason
  // stays until resume(). The sticks act only after they have been back in neutral.
  void setMode(Mode mode);
  Mode mode() const { return mode_; }
  // A plan was requested and its answer is still awaited (or about to be requested): the
  // host may cancel a running plan when this is false.
  bool awaitingPlan() const { return awaited_ != 0 || want_plan_; }
  // Auto mode moves only while the operator holds the enable button (the real crane's
  // joystick); off where there is no such button (the simulated backend's tablet alone).
  void setEnableRequired(bool required) { enable_required_ = required; }
  void operatorStop() { requestStop(StopCode::kOperatorStop); }
  // A stop with one of DESIGN.md's codes (the host's watchdogs: operator_link_lost,
  // joint_feedback_stale, service_shutdown, ...), taken at the next cycle; ignored when
  // there is nothing to stop (idle, or already stopped).
  void requestStop(StopCode code, const std::string& detail = "");
  // The host put the valves to neutral instead of this cycle's command (no joint feedback):
  // the state estimate then predicts from neutral valves, and a stop under way is re-aimed
  // at the next cycle from where the crane is measured then, rather than driven back to the
  // point it was aimed at from the last reading before the loss.
  void commandOverridden();
  // After a stop: in auto mode plan again from where the crane stands to the same goal; in
  // the joystick modes hand the sticks back (after neutral). False when there is nothing
  // to resume.
  bool resume();
  const std::optional<crane::GripperPose>& goal() const { return goal_; }
  void planAnswer(const PlanAnswer& answer);

  CycleOutput cycle(const CycleInput& in);
  NavigatorState state() const { return state_; }

 private:
  crane::StateVectorD estimateState(const CycleInput& in) const;
  CycleOutput autoCycle(const CycleInput& in, const crane::StateVectorD& x);
  CycleOutput joystickCycle(const CycleInput& in, const crane::StateVectorD& x);
  // blocked_by_obstacle, or unobserved_space naming the link and where when that binds.
  // A global re-plan from the current state (blocked, or held at unobserved space), holding meanwhile.
  void planAgainFromHere(const crane::StateVectorD& x);
  void blockedStop(const std::string& detail, const crane::StateVectorD& x, const CycleInput& in);
  void beginStop(StopCode code, const std::string& detail, const crane::StateVectorD& x);
  crane::ActuatedVectorD brakingTarget(const crane::StateVectorD& x) const;
  crane::ActuatedVectorD fallbackCommand();

  const crane::CraneModel& model_;
  NavigatorConfig config_;
  mpc::MpcController mpc_;
  double ts_;

  NavigatorState state_ = NavigatorState::kIdle;
  Mode mode_ = Mode::kAuto;
  bool enable_required_ = false;
  bool interlock_ = true;   // joystick modes: the sticks must pass neutral before they act
  bool driving_ = false;    // joystick modes: the sticks commanded motion last cycle
  bool warm_start_stale_ = false;  // manual driving ran without the MPC
  double manual_filter_for_ = 0;   // manual: s the MPC goes on filtering the operator's command
  std::optional<Eigen::Vector2d> tip_line_;  // tip mode: where the current straight motion began (r, z)
  Eigen::Vector2d tip_direction_ = Eigen::Vector2d::Zero();
  std::optional<StopReason> reason_;
  std::optional<crane::GripperPose> goal_;
  bool want_plan_ = false;
  std::optional<StopReason> pending_stop_;
  bool replan_ = false;
  std::uint64_t next_request_ = 1, awaited_ = 0;
  std::optional<PlanAnswer> answer_;
  std::shared_ptr<const planning::CubicSpline> plan_;
  double tau_ = 0;
  double blocked_for_ = 0;
  ProgressWindow progress_window_;  // short of the plan's end
  bool approach_window_ = false;  // at the plan's end short of the goal: measuring the approach
  double approach_from_ = 0;      // the goal distance the current window started from
  int replans_ = 0;
  bool provisional_ = false;  // the plan followed passes through unobserved space
  int looks_ = 0;
  bool have_hold_ = false;
  crane::ActuatedVectorD hold_ = crane::ActuatedVectorD::Zero();
  crane::ActuatedVectorD goal_offset_ = crane::ActuatedVectorD::Zero();  // integral action at the plan's end

  // State estimate: qdd_A predicted by the model from the last cycle.
  bool have_estimate_ = false;
  bool reaim_stop_ = false;  // commandOverridden(): re-aim a stop under way
  crane::StateVectorD estimate_ = crane::StateVectorD::Zero();
  crane::InputVectorD last_command_ = crane::InputVectorD::Zero();
  // Fallback: the last good horizon's inputs and how far into it we are.
  std::vector<crane::InputVectorD> last_good_inputs_;
  std::size_t fallback_index_ = 0;
};

}  // namespace craneassist::assist
