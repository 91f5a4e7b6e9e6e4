// The navigator's cycle in the joystick modes (manual, assist, tip): the operator drives,
// the gate and the MPC keep the crane out of obstacles and damp the sway (README.md,
// "Joystick modes"). The auto cycle and the supervisor's stops are in navigator.cpp.
#include "control/assist/navigator.hpp"

#include <algorithm>
#include <cmath>

#include "control/crane/collision_spheres.hpp"
#include "perception/distance_field_snapshot.hpp"

namespace craneassist::assist {

using namespace craneassist::crane;

CycleOutput Navigator::joystickCycle(const CycleInput& in, const StateVectorD& x) {
  CycleOutput out;
  NavigatorStatus& st = out.status;
  const JoystickConfig& jc = config_.joystick;
  if (pending_stop_) {
    const StopReason stop = *pending_stop_;
    pending_stop_.reset();
    if (driving_ || state_ == NavigatorState::kMoving) beginStop(stop.code, stop.text, x);
  }
  const bool halted = state_ == NavigatorState::kStopping || state_ == NavigatorState::kStopped;
  const bool sticks = deflected(jc, in.op);
  if (!sticks) interlock_ = false;
  bool drive = sticks && !interlock_ && !halted;
  if (drive && (!in.field || in.time - in.field->stamp() > config_.map_stale_s)) {
    beginStop(StopCode::kMapStale, "", x);
    drive = false;
  }
  const ActuatedVectorD axes = shapedAxes(jc, in.op);
  if (!drive) manual_filter_for_ = 0;

  // manual: the operator's valve command through the gate, without a solve, while the gate
  // lets all of it through; held back, the MPC filters the command; when even braking is
  // not safe (a load swinging towards an obstacle) the MPC holds, since only active motion
  // helps then; and on release the MPC holds and damps.
  bool intervene = false;      // the MPC holds (even braking is unsafe)
  bool manual_filter = false;  // the MPC follows the operator's command as a safety filter
  if (drive && mode_ == Mode::kManual) {
    const ActuatedVectorD u_op = manualVelocities(model_, axes);
    const GateResult g = manualGate(model_, jc, x, u_op, in.field.get(), ts_);
    st.gate = g.scale;
    st.gate_link = g.limiting_link;
    st.gate_unobserved = g.scale < 1.0 && in.field && linkHeldByUnobserved(model_, *in.field, in.q, g.limiting_link);
    intervene = !g.braking_safe;
    // Held back near an obstacle, the MPC takes the operator's command as its reference
    // (with collision terms and sway damping) until the gate has let the full command
    // through for manual_release_s again: scaling alone leaves a load swinging at the
    // obstacle and the command chattering with the swing.
    if (g.scale < 1.0 || intervene) {
      manual_filter_for_ = jc.manual_release_s;
    } else {
      manual_filter_for_ = std::max(0.0, manual_filter_for_ - ts_);
    }
    manual_filter = !intervene && manual_filter_for_ > 0;
    if (!intervene && !manual_filter) {
      // Ramped as a crane's valve controller ramps the operator's command (neutral to
      // full in manual_ramp_s, never faster than the acceleration limit): a stick slammed
      // from neutral to full would otherwise kick the load into a swing that takes
      // seconds to damp (measured: 0.69 rad unramped, 0.59 rad at the acceleration limit).
      const ActuatedVectorD wanted = g.scale * u_op;
      for (int j = 0; j < kActuated; ++j) {
        const double full = std::max(model_.actuators[j].valve.full_velocity_positive,
                                     model_.actuators[j].valve.full_velocity_negative);
        const double dv = std::min(model_.limits[j].max_acceleration, full / jc.manual_ramp_s) * ts_;
        out.command[j] = std::clamp(wanted[j], last_command_[j] - dv, last_command_[j] + dv);
      }
      st.solved = false;
      st.mpc.message = "manual mode: the operator's command through the collision gate";
      state_ = NavigatorState::kMoving;
      driving_ = true;
      warm_start_stale_ = true;
      have_hold_ = false;
      st.state = state_;
      st.stop_reason = reason_;
      return out;
    }
  }

  mpc::MpcInput mi;
  mi.x = x;
  mi.field = in.field;
  mi.collision = config_.collision;
  if (warm_start_stale_) {
    mpc_.resetWarmStart();
    warm_start_stale_ = false;
  }
  if (drive && !intervene) {
    // The sticks' motion over the horizon as the reference, followed with progress: the
    // MPC may lag behind it (taudot < 1) to keep clear, never run ahead or backwards.
    const int steps = mpc_.config().steps;
    if (manual_filter) {
      mi.reference.spline = std::make_shared<planning::CubicSpline>(
          jointReference(model_, x.head<kActuated>(), manualVelocities(model_, axes), ts_, steps));
    } else if (mode_ == Mode::kAssist) {
      mi.reference.spline = std::make_shared<planning::CubicSpline>(
          jointReference(model_, x.head<kActuated>(), assistVelocities(model_, axes), ts_, steps));
    } else {
      // One straight line per stick direction: anchored where that direction began.
      const TipCommand tc = tipCommand(jc, axes);
      const Eigen::Vector2d dir = Eigen::Vector2d(tc.radial, tc.vertical).normalized();
      if (!tip_line_ || !driving_ || dir.norm() == 0 || (dir - tip_direction_).norm() > 0.05) {
        tip_line_ = planeTip(model_, x.head<kJoints>());
        tip_direction_ = dir;
      }
      mi.reference.spline = std::make_shared<planning::CubicSpline>(
          tipReference(model_, jc, x.head<kJoints>(), tc, ts_, steps, tip_line_).spline);
    }
    mi.tau = 0;
    mi.progress = true;
    state_ = NavigatorState::kMoving;
    have_hold_ = false;
  } else {
    // Sticks released (or held off, or the gate's take-over): hold where the crane can
    // stop, damping the sway and keeping clear.
    if (state_ == NavigatorState::kMoving && !intervene) state_ = NavigatorState::kIdle;
    if (!have_hold_) {
      hold_ = brakingTarget(x);
      have_hold_ = true;
    }
    mi.reference.hold = hold_;
    mi.progress = false;
    mi.track_scale = jc.release_track_scale;
  }
  st.mpc = mpc_.solve(mi);
  const mpc::MpcSolution& sol = st.mpc;
  if (sol.usable) {
    out.command = sol.u0;
    last_good_inputs_ = sol.horizon.inputs;
    fallback_index_ = 1;
    if (drive && !intervene) {
      st.gate = std::min(manual_filter ? st.gate : 1.0, std::clamp(sol.progress_rate, 0.0, 1.0));
      if (st.gate < 0.9) {
        st.gate_link = static_cast<int>(std::min_element(sol.min_clearance.begin(), sol.min_clearance.end()) -
                                        sol.min_clearance.begin());
        st.gate_unobserved = in.field && linkHeldByUnobserved(model_, *in.field, in.q, st.gate_link);
      }
    }
  } else {
    out.command = fallbackCommand();
    st.fallback = true;
    if (drive) beginStop(StopCode::kSolverFailure, "(" + sol.message + ")", x);
  }
  if (state_ == NavigatorState::kStopping && atRest(config_, in.qd)) {
    state_ = NavigatorState::kStopped;
  }
  driving_ = drive && state_ == NavigatorState::kMoving;
  st.state = state_;
  st.stop_reason = reason_;
  st.progress_rate = sol.usable ? sol.progress_rate : 0.0;
  return out;
}

}  // namespace craneassist::assist
