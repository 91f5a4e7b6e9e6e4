// The supervisor: the watchdogs on what the navigator is fed from outside, decided on time
// stamps alone. No threads, no clocks: the server's control loop feeds it the service
// clock and the stamps of the last operator heartbeat, joystick reading and joint reading;
// the scenario runner feeds it simulated time and the stamps its operator timeline lets
// through. Both therefore run the same watchdogs, and a scenario can drop each input.
//
// The watchdogs (each stops once per onset, with its reason):
//   joint_feedback_stale  no joint reading within joint_feedback_s (or none yet): no
//                         closed loop is possible, the valves go neutral until readings
//                         are fresh again; a move that starts meanwhile (a resume) is
//                         stopped again, as for lidar_stale;
//   joint_feedback_invalid the reading is fresh but impossible (assist::JointCheck: not
//                         finite, out of range, a jump, frozen); valves neutral as for a
//                         stale one;
//   joystick_lost         no valid joystick reading within joystick_s while the sticks
//                         drive (manual, assist, tip) or the enable button drives auto;
//   operator_link_lost    no operator heartbeat within heartbeat_s while the crane moves
//                         on a goal that an operator sent;
//   lidar_stale           a live LiDAR without a frame within lidar_s while the crane
//                         moves or plans, naming it; not once per onset: every move that
//                         starts while a sensor is silent is stopped (the map could not
//                         keep up with what that sensor alone sees).
// When several fire in one cycle the most severe is the stop: feedback, LiDAR, joystick,
// link.
// A stamp ahead of `now` by more than its limit counts as stale too: a clock that stepped
// (back, for the loop; forward, for the source) makes every age meaningless, and an input
// that looks fresh for as long as the step must not hold a watchdog off.
// The navigator keeps the checks on its own inputs (the field's age: map_stale; the joint
// limits; progress: blocked_by_obstacle), where it acts on them within the same cycle.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "control/assist/lidar_stamp.hpp"
#include "control/assist/navigator.hpp"

namespace craneassist::assist {

struct SupervisorConfig {
  double heartbeat_s = 0.5;       // operator heartbeat age, s
  double joint_feedback_s = 0.2;  // joint reading age, s
  double joystick_s = 0.2;        // joystick reading age, s
  bool enable_required = false;   // auto moves only while the joystick's enable button is held
  double lidar_s = 0.3;           // a live LiDAR's last frame age, s
};


// One cycle's stamps, in seconds on one clock; a stamp < 0 was never received.
struct SupervisorInput {
  double now = 0;
  double heartbeat = -1;        // the operator's last heartbeat
  double joints = -1;           // the last joint reading
  std::string joints_fault;     // assist::JointCheck's verdict on it (empty: plausible)
  double joystick = -1;         // the last joystick reading
  bool joystick_valid = false;  // that reading passed its checks
  std::string joystick_fault;   // why not, when not
  Mode mode = Mode::kAuto;
  NavigatorState state = NavigatorState::kIdle;
  std::vector<LidarStamp> lidars;  // every live LiDAR (none: no such watchdog)
};

// A stop the supervisor asks the navigator to begin: the code and the detail appended to
// its sentence (Navigator::requestStop).
struct WatchdogStop {
  StopCode code = StopCode::kJointFeedbackStale;
  std::string detail;
};

struct SupervisorVerdict {
  bool joystick_present = false;  // fresh and valid: its sticks and buttons count this cycle
  bool feedback_fresh = false;    // false: valves neutral, whatever the navigator commands
  std::optional<WatchdogStop> stop;  // begin this stop now
  // Onsets and recoveries of this cycle, for the log.
  bool feedback_lost = false, feedback_back = false, joystick_lost = false, link_lost = false;
  std::string joystick_why;       // when joystick_lost
  double heartbeat_age = 0;       // s, when link_lost
};

class Supervisor {
 public:
  explicit Supervisor(const SupervisorConfig& config) : config_(config) {}
  const SupervisorConfig& config() const { return config_; }

  // The crane now moves on (or no longer on) a goal an operator sent: the heartbeat
  // watchdog guards it while it does.
  void setOperatorGoal(bool active) { operator_goal_ = active; }
  bool operatorGoal() const { return operator_goal_; }

  SupervisorVerdict check(const SupervisorInput& in);

 private:
  SupervisorConfig config_;
  bool operator_goal_ = false;
  bool feedback_stale_ = false;
  bool joystick_lost_ = false;
};

}  // namespace craneassist::assist
