#include "control/assist/supervisor.hpp"

#include <cmath>

namespace craneassist::assist {

SupervisorVerdict Supervisor::check(const SupervisorInput& in) {
  SupervisorVerdict v;
  const auto fresh = [&](double stamp, double limit) { return stamp >= 0 && std::abs(in.now - stamp) <= limit; };
  const auto ms = [&](double stamp) { return std::to_string(static_cast<int>(std::lround(1e3 * std::abs(in.now - stamp)))); };
  // "no reading for 250 ms", or for a stamp from the future "reading stamped 2000 ms ahead of
  // the clock: a clock step".
  // In parentheses, appended (g++ 12 warns falsely about "(" + std::string: PR 105329).
  const auto paren = [](const std::string& text) { return std::string("(").append(text).append(")"); };
  const auto age = [&](const std::string& what, double stamp) {
    return stamp > in.now ? what + " stamped " + ms(stamp) + " ms ahead of the clock: a clock step"
                          : "no " + what + " for " + ms(stamp) + " ms";
  };
  const bool moving = in.state == NavigatorState::kMoving || in.state == NavigatorState::kPlanning;

  // Joint feedback.
  const bool joints_on_time = fresh(in.joints, config_.joint_feedback_s);
  v.feedback_fresh = joints_on_time && in.joints_fault.empty();
  std::optional<WatchdogStop> feedback_stop, joystick_stop, link_stop;
  // At the onset, and again for every move that starts while it lasts (a resume under bad
  // feedback would otherwise move nothing and say nothing: the valves stay neutral).
  v.feedback_lost = !v.feedback_fresh && !feedback_stale_;
  if (!v.feedback_fresh && (v.feedback_lost || moving)) {
    if (!joints_on_time) {
      feedback_stop = WatchdogStop{StopCode::kJointFeedbackStale,
                                   in.joints < 0 ? "(no joint reading received yet)" : paren(age("reading", in.joints))};
    } else {
      feedback_stop = WatchdogStop{StopCode::kJointFeedbackInvalid, paren(in.joints_fault)};
    }
  }
  v.feedback_back = v.feedback_fresh && feedback_stale_;
  feedback_stale_ = !v.feedback_fresh;

  // The joystick: fresh and valid, or no joystick at all. Driving on the sticks (or auto
  // on the enable button) needs it.
  v.joystick_present = in.joystick_valid && fresh(in.joystick, config_.joystick_s);
  const bool sticks_drive = in.mode != Mode::kAuto && in.state == NavigatorState::kMoving;
  const bool enable_drives = in.mode == Mode::kAuto && config_.enable_required && moving;
  if (v.joystick_present) {
    joystick_lost_ = false;
  } else if ((sticks_drive || enable_drives) && !joystick_lost_) {
    const std::string why = in.joystick < 0      ? "(never received)"
                            : in.joystick_valid ? paren(age("reading", in.joystick))
                                                : paren(in.joystick_fault);
    joystick_stop = WatchdogStop{StopCode::kJoystickLost, why};
    v.joystick_why = why;
    v.joystick_lost = joystick_lost_ = true;  // one stop per loss
  }

  // The operator's link, while the crane moves on their goal.
  if (operator_goal_ && moving && !fresh(in.heartbeat, config_.heartbeat_s)) {
    link_stop = WatchdogStop{StopCode::kOperatorLinkLost, ""};
    v.link_lost = true;
    v.heartbeat_age = in.heartbeat < 0 ? INFINITY : in.now - in.heartbeat;
    operator_goal_ = false;  // the goal is given up; a resume takes it up again
  }
  // The live LiDARs, while the crane moves or plans.
  std::optional<WatchdogStop> lidar_stop;
  if (moving) {
    for (const LidarStamp& l : in.lidars) {
      if (fresh(l.stamp, config_.lidar_s)) continue;
      lidar_stop = WatchdogStop{StopCode::kLidarStale,
                                "(" + l.name + (l.stamp < 0 ? ": no frame yet)" : ": " + age("frame", l.stamp) + ")")};
      break;
    }
  }
  v.stop = feedback_stop ? feedback_stop : lidar_stop ? lidar_stop : joystick_stop ? joystick_stop : link_stop;
  return v;
}

}  // namespace craneassist::assist
