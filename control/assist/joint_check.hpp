// The plausibility of the joint readings: what a fresh reading can still get wrong. The
// supervisor's joint_feedback_stale watchdog sees only when readings stop; this check
// sees readings that keep coming but cannot be true:
//   - not finite (NaN, inf) in any joint it reads;
//   - outside the joint's range by more than range_margin (an actuated joint past its
//     mechanical end, a sway angle past the universal joint's stop);
//   - a jump: a step between two readings larger than jump_rate_factor x the joint's
//     max_velocity x the time between them, plus jump_margin (a slipped or re-zeroed
//     sensor, a corrupted frame);
//   - frozen: an actuated joint commanded at frozen_command_fraction of its max_velocity
//     or more, continuously for frozen_s, whose reading has not changed at all (a stuck
//     encoder; a working one changes with every count).
// A fault latches: the reading stays invalid (valves neutral, joint_feedback_invalid)
// until acknowledge(), which the operator's resume calls; a fault still present is found
// again at once (or, for frozen, after frozen_s of commanded motion).
// No threads, no clocks: fed the readings' stamps, like the supervisor.
#pragma once

#include <string>

#include <nlohmann/json_fwd.hpp>

#include "control/crane/parameters.hpp"
#include "control/crane/types.hpp"

namespace craneassist::assist {

struct JointCheckConfig {
  double frozen_s = 0.5;                  // s of commanded motion without any change
  double frozen_command_fraction = 0.1;   // of max_velocity: what counts as commanded motion
  double jump_rate_factor = 2.0;          // x max_velocity x dt
  double jump_margin = 0.05;              // rad or m, on top
  double sway_max_rate = 5.0;             // rad/s, the sway angles' bound for the jump test
  double range_margin = 0.1;              // rad or m beyond a joint's range
};

// Reads server.json's watchdogs.joint_check object; throws crane::ConfigError naming the
// field (`path` is the object's: "server.watchdogs.joint_check").
JointCheckConfig parseJointCheckConfig(const nlohmann::json& j, const std::string& path);

class JointCheck {
 public:
  JointCheck(const crane::CraneModel& model, const JointCheckConfig& config) : model_(model), config_(config) {}
  const JointCheckConfig& config() const { return config_; }

  // One cycle's reading (stamp on the loop's clock; the same stamp twice is the same
  // reading and adds nothing but the finiteness test) and the velocities commanded in the
  // cycle before (zero while the valves are neutral). sway_measured false: the sway angles
  // are not read (the machine has no sway sensor) and not judged. Returns the fault in
  // words ("arm reads NaN"), empty when the reading is plausible and nothing is latched.
  const std::string& check(double stamp, const crane::JointVectorD& q, const crane::ActuatedVectorD& commanded,
                           bool sway_measured = true);
  // The operator acknowledged the fault (resume): the latch opens, and the next reading is
  // judged on its own (the history starts anew).
  void acknowledge();
  bool latched() const { return !fault_.empty(); }

  // The same judgement without the latch, for a second reader of the same sensors (the
  // perception step, which must not sweep the crane's volume at an impossible reading):
  // an implausible reading is refused and leaves the history as it was, so that readings
  // stay refused while they stay off the last plausible one.
  std::string assess(double stamp, const crane::JointVectorD& q, const crane::ActuatedVectorD& commanded,
                     bool sway_measured = true);

 private:

  const crane::CraneModel& model_;
  JointCheckConfig config_;
  std::string fault_;  // latched
  double last_stamp_ = -1;
  crane::JointVectorD last_q_ = crane::JointVectorD::Zero();
  bool have_last_ = false;
  double changed_at_[crane::kActuated] = {};         // stamp of the last change of each reading
  double commanded_since_[crane::kActuated] = {-1, -1, -1, -1, -1};  // < 0: not commanded now
};

// The perception step's use of the same readings: it places the crane at them (the
// self-filter, and the sweep that makes the crane's own volume known free), so it takes a
// reading only when the control loop has no joint fault latched (`loop_trusts`) and the
// reading passes JointCheck::assess against the last one it took. When the loop trusts
// again (the operator resumed), the next reading is the new baseline.
class PerceptionJointGate {
 public:
  PerceptionJointGate(const crane::CraneModel& model, const JointCheckConfig& config) : check_(model, config) {}
  // true: the step may use q. false: skip the step; `why` (if given) says why, empty when
  // the loop's latch is the reason.
  bool admit(double stamp, const crane::JointVectorD& q, bool sway_measured, bool loop_trusts, std::string* why = nullptr);

 private:
  JointCheck check_;
  bool trusted_before_ = true;
};

}  // namespace craneassist::assist
