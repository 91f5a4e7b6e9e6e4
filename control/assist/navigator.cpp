#include "control/assist/navigator.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include <nlohmann/json.hpp>

#include "control/crane/collision_spheres.hpp"
#include "control/crane/json_reader.hpp"
#include "perception/distance_field_snapshot.hpp"

namespace craneassist::assist {

using namespace craneassist::crane;


const char* toString(NavigatorState s) {
  switch (s) {
    case NavigatorState::kIdle: return "idle";
    case NavigatorState::kPlanning: return "planning";
    case NavigatorState::kMoving: return "moving";
    case NavigatorState::kStopping: return "stopping";
    case NavigatorState::kStopped: return "stopped";
    case NavigatorState::kReached: return "reached";
    case NavigatorState::kFault: return "fault";
  }
  return "fault";
}

namespace {
std::array<crane::LinkClearance, crane::kLinks> effectiveClearances(const crane::SphereSet<double>& spheres,
                                                                    const perception::DistanceFieldSnapshot& field) {
  return crane::linkClearances(spheres, [&](const Eigen::Vector3d& p) { return field.distance(p); });
}
}  // namespace

bool linkHeldByUnobserved(const crane::CraneModel& model, const perception::DistanceFieldSnapshot& field,
                          const crane::JointVectorD& q, int link) {
  if (!field.tracksObservedSpace() || link < 0 || link >= crane::kLinks) return false;
  const crane::SphereSet<double> spheres = crane::collisionSpheres(model, q);
  const crane::LinkClearance c = effectiveClearances(spheres, field)[link];
  return c.sphere >= 0 && std::isfinite(c.value) && field.unobservedBinds(spheres.center[link][c.sphere]);
}

std::optional<UnobservedBlocker> unobservedBlocker(const crane::CraneModel& model,
                                                   const perception::DistanceFieldSnapshot& field,
                                                   const crane::JointVectorD& q) {
  if (!field.tracksObservedSpace()) return std::nullopt;
  const crane::SphereSet<double> spheres = crane::collisionSpheres(model, q);
  const auto clearances = effectiveClearances(spheres, field);
  const auto nearest = std::min_element(clearances.begin(), clearances.end(),
                                        [](const auto& a, const auto& b) { return a.value < b.value; });
  const int best_link = static_cast<int>(nearest - clearances.begin());
  if (nearest->sphere < 0) return std::nullopt;
  const Eigen::Vector3d best_centre = spheres.center[best_link][nearest->sphere];
  if (!field.unobservedBinds(best_centre)) return std::nullopt;
  // The nearest not-known-free point: down the field's gradient by the sphere's distance.
  Eigen::Vector3d gradient;
  const double d = field.distance(best_centre, gradient);
  const Eigen::Vector3d where = gradient.norm() > 1e-6 ? Eigen::Vector3d(best_centre - gradient.normalized() * d) : best_centre;
  return UnobservedBlocker{best_link, where};
}

bool standsInSeenObstacle(const crane::CraneModel& model, const perception::DistanceFieldSnapshot& field,
                          const crane::JointVectorD& q) {
  const crane::SphereSet<double> spheres = crane::collisionSpheres(model, q);
  const auto clearances =
      crane::linkClearances(spheres, [&](const Eigen::Vector3d& p) { return field.occupiedDistance(p); });
  return std::any_of(clearances.begin(), clearances.end(), [](const crane::LinkClearance& c) { return c.value < 0; });
}

StopReason stopReason(StopCode code, const std::string& detail) {
  StopReason r{code, stopText(code)};
  if (!detail.empty()) r.text += " " + detail;
  return r;
}

bool jointsStill(const NavigatorConfig& c, const JointVectorD& qd) {
  return qd.head<kActuated>().cwiseAbs().maxCoeff() < c.stopped_velocity;
}

bool loadSettled(const NavigatorConfig& c, const JointVectorD& qd, double sway_factor) {
  return qd.tail<kPassive>().cwiseAbs().maxCoeff() < sway_factor * c.stopped_sway_rate;
}

StopCode stopCodeOf(planning::PlanError error) {
  return error == planning::PlanError::kGoalUnreachable ? StopCode::kGoalUnreachable : StopCode::kNoCollisionFreePath;
}

NavigatorConfig parseNavigatorConfig(const nlohmann::json& j) {
  config::Reader r(j, "navigator");
  NavigatorConfig c;
  c.map_stale_s = r.positive("map_stale_s");
  c.blocked_progress_rate = r.positive("blocked_progress_rate");
  c.blocked_time_s = r.positive("blocked_time_s");
  c.blocked_approach = r.positive("blocked_approach");
  const double tries = r.nonNegative("replan_tries");
  if (tries != std::floor(tries) || tries > 20) config::fail(r.pathOf("replan_tries"), "must be a whole number in [0, 20]");
  c.replan_tries = static_cast<int>(tries);
  const double looks = r.nonNegative("look_tries");
  if (looks != std::floor(looks) || looks > 50) config::fail(r.pathOf("look_tries"), "must be a whole number in [0, 50]");
  c.look_tries = static_cast<int>(looks);
  c.reached_tolerance = r.positive("reached_tolerance");
  c.joint_limit_tolerance = r.positive("joint_limit_tolerance");
  c.stopped_velocity = r.positive("stopped_velocity");
  c.stopped_sway_rate = r.positive("stopped_sway_rate");
  c.goal_integral_gain = r.nonNegative("goal_integral_gain");
  c.goal_integral_limit = r.nonNegative("goal_integral_limit");
  c.goal_integral_deadzone = r.nonNegative("goal_integral_deadzone");
  c.joystick = parseJoystickConfig(r.at("joystick"), r.pathOf("joystick"));
  r.finish();
  return c;
}

NavigatorConfig loadNavigatorConfig(const std::string& path) {
  const nlohmann::json j = config::readJsonFile(path, "navigator configuration");
  try {
    return parseNavigatorConfig(j);
  } catch (const ConfigError& e) {
    throw ConfigError(path + ": " + e.what());
  }
}

Navigator::Navigator(const CraneModel& model, const mpc::MpcConfig& mpc_config, const NavigatorConfig& config)
    : model_(model), config_(config), mpc_(model, mpc_config), ts_(mpc_config.step),
      progress_window_(config.blocked_time_s, mpc_config.step, config.blocked_progress_rate) {}

bool Navigator::setGoal(const GripperPose& goal) {
  if (mode_ != Mode::kAuto) return false;
  goal_ = goal;
  goal_offset_.setZero();
  want_plan_ = true;
  replan_ = false;
  replans_ = 0;
  looks_ = 0;
  provisional_ = false;
  reason_.reset();
  return true;
}

void Navigator::setMode(Mode mode) {
  if (mode == mode_) return;
  mode_ = mode;
  goal_.reset();
  plan_.reset();
  want_plan_ = false;
  awaited_ = 0;
  interlock_ = true;
  driving_ = false;
  if (state_ != NavigatorState::kStopping && state_ != NavigatorState::kStopped) {
    state_ = NavigatorState::kIdle;
    reason_.reset();
  }
  have_hold_ = false;  // the next cycle holds where the crane can stop
}

void Navigator::requestStop(StopCode code, const std::string& detail) {
  pending_stop_ = StopReason{code, detail};
}

bool Navigator::resume() {
  if (state_ != NavigatorState::kStopped && state_ != NavigatorState::kStopping) return false;
  if (mode_ != Mode::kAuto) {
    state_ = NavigatorState::kIdle;
    reason_.reset();
    interlock_ = true;
    return true;
  }
  if (!goal_) return false;
  setGoal(*goal_);
  return true;
}

void Navigator::planAnswer(const PlanAnswer& answer) { answer_ = answer; }

ActuatedVectorD Navigator::brakingTarget(const StateVectorD& x) const {
  // Where each joint comes to rest decelerating at its limit: q + v |v| / (2 a).
  ActuatedVectorD q;
  for (int j = 0; j < kActuated; ++j) {
    const JointLimits& lim = model_.limits[j];
    const double v = x[kJoints + j];
    q[j] = std::clamp(x[j] + v * std::abs(v) / (2 * lim.max_acceleration), lim.min, lim.max);
  }
  return q;
}

ActuatedVectorD Navigator::fallbackCommand() {
  if (fallback_index_ < last_good_inputs_.size()) return last_good_inputs_[fallback_index_++];
  // Braking profile: the commanded velocity ramps to zero at the acceleration limits.
  ActuatedVectorD u;
  for (int j = 0; j < kActuated; ++j) {
    const double v = last_command_[j];
    const double dv = model_.limits[j].max_acceleration * ts_;
    u[j] = std::abs(v) <= dv ? 0.0 : v - std::copysign(dv, v);
  }
  return u;
}

void Navigator::blockedStop(const std::string& detail, const StateVectorD& x, const CycleInput& in) {
  // Held back by space no sensor has seen rather than by an obstacle: say so, and where.
  if (in.field) {
    if (const std::optional<UnobservedBlocker> b = unobservedBlocker(model_, *in.field, in.q)) {
      char where[160];
      std::snprintf(where, sizeof where, "The %s would enter unobserved space near (%.1f, %.1f, %.1f) m.",
                    crane::kLinkNames[b->link], b->where.x(), b->where.y(), b->where.z());
      beginStop(StopCode::kUnobservedSpace, detail.empty() ? where : std::string(where) + " " + detail, x);
      return;
    }
  }
  beginStop(StopCode::kBlockedByObstacle, detail, x);
}

void Navigator::planAgainFromHere(const StateVectorD& x) {
  want_plan_ = true;
  replan_ = true;
  state_ = NavigatorState::kPlanning;
  hold_ = brakingTarget(x);
  have_hold_ = true;
}

void Navigator::beginStop(StopCode code, const std::string& detail, const StateVectorD& x) {
  reason_ = stopReason(code, detail);
  state_ = NavigatorState::kStopping;
  hold_ = brakingTarget(x);
  have_hold_ = true;
  want_plan_ = false;
  awaited_ = 0;
}

StateVectorD Navigator::estimateState(const CycleInput& in) const {
  // State estimate: measured positions and velocities, the actuators' accelerations as the
  // model predicts them from the last cycle (the valves' command is known, the
  // acceleration is not measured).
  StateVectorD x = StateVectorD::Zero();
  x.head<kJoints>() = in.q;
  x.segment<kJoints>(kJoints) = in.qd;
  if (have_estimate_) {
    const StateVectorD predicted = discreteStep(model_, estimate_, last_command_, ts_);
    x.tail<kActuated>() = predicted.tail<kActuated>();
  }
  for (int j = 0; j < kActuated; ++j) {
    const double a = model_.limits[j].max_acceleration;
    x[2 * kJoints + j] = std::clamp(x[2 * kJoints + j], -2 * a, 2 * a);
  }
  return x;
}

void Navigator::commandOverridden() {
  last_command_.setZero();
  reaim_stop_ = true;
}

CycleOutput Navigator::cycle(const CycleInput& in) {
  const StateVectorD x = estimateState(in);
  if (reaim_stop_) {
    reaim_stop_ = false;
    if (state_ == NavigatorState::kStopping) hold_ = brakingTarget(x);
  }
  CycleOutput out = mode_ == Mode::kAuto ? autoCycle(in, x) : joystickCycle(in, x);
  estimate_ = x;
  have_estimate_ = true;
  last_command_ = out.command;
  out.status.mode = mode_;
  return out;
}

CycleOutput Navigator::autoCycle(const CycleInput& in, const StateVectorD& x) {
  CycleOutput out;
  // Supervisor.
  const bool active = state_ == NavigatorState::kMoving || state_ == NavigatorState::kPlanning;
  if (pending_stop_) {
    const StopReason stop = *pending_stop_;
    pending_stop_.reset();
    if (state_ != NavigatorState::kStopped && state_ != NavigatorState::kIdle) beginStop(stop.code, stop.text, x);
  }
  // The enable (dead-man) button: released, the goal's motion stops smoothly; held again,
  // it goes on from where the crane stands.
  if (enable_required_) {
    const bool going = state_ == NavigatorState::kMoving || state_ == NavigatorState::kPlanning || want_plan_;
    if (!in.op.enable && going) {
      beginStop(StopCode::kEnableReleased, "", x);
    } else if (in.op.enable && reason_ && reason_->code == StopCode::kEnableReleased && goal_ &&
               (state_ == NavigatorState::kStopping || state_ == NavigatorState::kStopped)) {
      setGoal(*goal_);
    }
  }
  if (active && state_ != NavigatorState::kStopping) {
    if (!in.field || in.time - in.field->stamp() > config_.map_stale_s) {
      beginStop(StopCode::kMapStale, "", x);
    } else {
      for (int j = 0; j < kActuated; ++j) {
        const JointLimits& lim = model_.limits[j];
        if (in.q[j] < lim.min - config_.joint_limit_tolerance || in.q[j] > lim.max + config_.joint_limit_tolerance) {
          beginStop(StopCode::kJointLimit, std::string("(") + kJointNames[j] + ")", x);
          break;
        }
      }
    }
  }

  // Planner traffic.
  if (want_plan_ && goal_) {
    want_plan_ = false;
    PlanRequest request;
    request.id = next_request_++;
    request.start = in.q;
    request.goal = *goal_;
    request.replan = replan_;
    awaited_ = request.id;
    out.plan_request = request;
    state_ = NavigatorState::kPlanning;
    hold_ = brakingTarget(x);
    have_hold_ = true;
  }
  if (answer_ && answer_->id == awaited_ && awaited_ != 0) {
    const PlanAnswer a = *answer_;
    answer_.reset();
    awaited_ = 0;
    if (a.ok && a.reference && !a.reference->empty()) {
      plan_ = a.reference;
      provisional_ = a.provisional;
      tau_ = 0;
      blocked_for_ = 0;
      progress_window_.reset();
      state_ = NavigatorState::kMoving;
      reason_.reset();
    } else if (replan_) {
      const std::string why = "Re-planning from here found no path (" + a.error_message + ").";
      // A goal that stands inside an obstacle a sensor has seen is blocked by that obstacle,
      // whatever unobserved space lies nearer on the way.
      if (a.error_code == StopCode::kNoCollisionFreePath && a.goal_joints && in.field &&
          standsInSeenObstacle(model_, *in.field, *a.goal_joints)) {
        beginStop(StopCode::kBlockedByObstacle, why, x);
      } else {
        blockedStop(why, x, in);
      }
    } else if (const auto b = a.error_code == StopCode::kNoCollisionFreePath && a.goal_joints && in.field
                                  ? unobservedBlocker(model_, *in.field, *a.goal_joints)
                                  : std::nullopt) {
      char where[192];
      std::snprintf(where, sizeof where, "At the goal the %s would stand in unobserved space near (%.1f, %.1f, %.1f) m.",
                    crane::kLinkNames[b->link], b->where.x(), b->where.y(), b->where.z());
      beginStop(StopCode::kUnobservedSpace, where, x);
    } else {
      beginStop(a.error_code, a.error_message, x);
    }
  }

  // The MPC.
  mpc::MpcInput mi;
  mi.x = x;
  mi.field = in.field;
  mi.collision = config_.collision;
  const bool follow = (state_ == NavigatorState::kMoving || state_ == NavigatorState::kReached) && plan_;
  const bool at_plan_end = follow && tau_ >= plan_->duration() - 1e-9;
  if (at_plan_end) {
    // Integral action on the hold target: the plan's end plus the integrated error, so
    // that a static error (valve deadband, gain mismatch) is driven out. Only near the
    // goal and with the load nearly settled, so sway does not wind it up.
    const ActuatedVectorD end = plan_->evaluate(plan_->duration()).position;
    const ActuatedVectorD error = end - in.q.head<kActuated>();
    const bool settled = loadSettled(config_, in.qd, 2.0);
    if (settled) {
      for (int j = 0; j < kActuated; ++j) {
        // Per joint, and not within the deadzone: a joint at its target keeps its offset,
        // so the integrator does not hunt across the valve's deadband.
        if (std::abs(error[j]) <= config_.goal_integral_deadzone || std::abs(error[j]) > 4 * config_.goal_integral_limit) {
          continue;
        }
        goal_offset_[j] = std::clamp(goal_offset_[j] + config_.goal_integral_gain * ts_ * error[j],
                                     -config_.goal_integral_limit, config_.goal_integral_limit);
      }
    }
    hold_ = end + goal_offset_;
    for (int j = 0; j < kActuated; ++j) hold_[j] = std::clamp(hold_[j], model_.limits[j].min, model_.limits[j].max);
    mi.reference.hold = hold_;
    mi.tau = tau_;
    mi.progress = false;
  } else if (follow) {
    mi.reference.spline = plan_;
    mi.tau = tau_;
    mi.progress = true;
  } else {
    if (!have_hold_) {
      hold_ = brakingTarget(x);
      have_hold_ = true;
    }
    mi.reference.hold = hold_;
    mi.progress = false;
  }
  out.status.mpc = mpc_.solve(mi);
  const mpc::MpcSolution& sol = out.status.mpc;
  if (sol.usable) {
    out.command = sol.u0;
    last_good_inputs_ = sol.horizon.inputs;
    fallback_index_ = 1;
    if (follow) tau_ = std::min(tau_ + ts_ * sol.progress_rate, plan_->duration());
  } else {
    out.command = fallbackCommand();
    out.status.fallback = true;
    if (state_ == NavigatorState::kMoving || state_ == NavigatorState::kPlanning) {
      beginStop(StopCode::kSolverFailure, "(" + sol.message + ")", x);
    }
  }

  // Transitions.
  if (state_ == NavigatorState::kMoving) {
    const bool at_end = tau_ >= plan_->duration() - 1e-9;
    const GripperPose g = gripperPose(model_, in.q);
    const bool at_goal =
        goal_ && std::hypot(g.x - goal_->x, g.y - goal_->y, g.z - goal_->z) <= config_.reached_tolerance;
    // No way forward: the progress held near zero short of the plan's end, or the plan's
    // end reached by tau while the crane stands short of the goal (held off by an obstacle).
    // At the plan's end short of the goal, "no way" is judged by the approach, not by
    // standing still: pressed against an obstacle's margin the MPC keeps the crane
    // creeping along it (measured: joints at 0.05-0.15 rad/s for over 10 s), which never
    // reads as standing although the gripper comes no closer.
    const bool standing = jointsStill(config_, in.qd);
    const bool settled = loadSettled(config_, in.qd);
    const double goal_distance = goal_ ? std::hypot(g.x - goal_->x, g.y - goal_->y, g.z - goal_->z) : 0.0;
    bool approaching = false;
    if (at_end && !at_goal) {
      if (!approach_window_ || goal_distance < approach_from_ - config_.blocked_approach) {
        approach_window_ = true;
        approach_from_ = goal_distance;
        approaching = true;
      }
    } else {
      approach_window_ = false;
    }
    bool blocked = false;
    if (at_end) {
      progress_window_.reset();
      if (!at_goal && !approaching) {
        blocked_for_ += ts_;
        blocked = blocked_for_ >= config_.blocked_time_s - 1e-9;
      } else {
        blocked_for_ = 0;  // there, or came closer by blocked_approach
      }
    } else {
      blocked_for_ = 0;
      blocked = progress_window_.blocked(tau_);  // see ProgressWindow
    }
    if (at_end && at_goal && standing && settled) {
      state_ = NavigatorState::kReached;
    } else if (blocked) {
      blocked_for_ = 0;
      progress_window_.reset();
      approach_window_ = false;
      if (provisional_ && looks_ < config_.look_tries) {
        // Held at the border of space not seen when the plan was made: the sensors have
        // looked meanwhile, so plan again from here on what they saw.
        ++looks_;
        planAgainFromHere(x);
      } else if (provisional_) {
        blockedStop("Looked again " + std::to_string(looks_) + " times.", x, in);
      } else if (replans_ < config_.replan_tries) {
        ++replans_;
        planAgainFromHere(x);
      } else {
        blockedStop(replans_ > 0 ? "Re-planned " + std::to_string(replans_) + " times." : std::string(), x, in);
      }
    }
  } else if (state_ == NavigatorState::kStopping) {
    // At rest means the joints still and the load settled: the MPC keeps moving the crane
    // to damp a swinging load, which an operator must not take for "stopped".
    if (atRest(config_, in.qd)) {
      state_ = NavigatorState::kStopped;
    }
  }
  if (state_ == NavigatorState::kReached || state_ == NavigatorState::kMoving) have_hold_ = false;

  NavigatorStatus& st = out.status;
  st.state = state_;
  st.stop_reason = reason_;
  st.replans = replans_;
  st.provisional = provisional_ && plan_ != nullptr;
  st.looks = looks_;
  st.progress_rate = sol.usable ? sol.progress_rate : 0.0;
  if (plan_ && plan_->duration() > 0) {
    st.progress = std::clamp(tau_ / plan_->duration(), 0.0, 1.0);
    st.eta = std::max(plan_->duration() - tau_, 0.0);
  }
  return out;
}

}  // namespace craneassist::assist
