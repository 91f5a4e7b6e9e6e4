#include "server/net/command_gate.hpp"

#include <cstdio>

#include "control/crane/inverse_kinematics.hpp"

namespace craneassist::server::net {

namespace {

GateDecision refused(std::string code, std::string message) {
  GateDecision d;
  d.code = std::move(code);
  d.message = std::move(message);
  return d;
}

}  // namespace

GateDecision CommandGate::goal(const protocol::Goal& g, const std::string& sender, const ControlSnapshot* latest) const {
  const crane::GripperPose pose{g.pose.x, g.pose.y, g.pose.z, g.pose.yaw};
  crane::JointVectorD seed = crane::JointVectorD::Zero();
  if (latest) {
    for (int i = 0; i < crane::kJoints; ++i) seed[i] = latest->status.q[i];
  }
  crane::IkOptions ik;
  ik.ground_z = ground_z_;
  const crane::IkResult r = crane::solveInverseKinematics(model_, pose, seed, ik);
  if (!r.ok) {
    return refused("goal_unreachable", std::string("No crane configuration reaches that gripper pose (") +
                                           crane::toString(r.failure) + "): " + r.message);
  }
  if (latest && latest->mode != assist::Mode::kAuto) {
    return refused("wrong_mode",
                   "Goals are driven in auto mode; the crane is in " + latest->status.mode + " mode (switch to auto first).");
  }
  if (latest && !latest->feedback_fresh) {
    return refused("joint_feedback_stale", "No current joint readings from the crane, so it cannot be moved.");
  }
  if (!latest || latest->status.map_version == 0 || latest->status.map_age > map_stale_s_) {
    return refused("map_stale",
                   "The obstacle map is not ready (no recent scan), so no path can be planned yet; try again shortly.");
  }
  GateDecision d;
  d.command = GoalCommand{pose, sender};
  char text[160];
  std::snprintf(text, sizeof text, "Goal x %.2f, y %.2f, z %.2f m, yaw %.2f rad from %s.", pose.x, pose.y, pose.z,
                pose.yaw, sender.c_str());
  d.event = text;
  return d;
}

GateDecision CommandGate::mode(const protocol::ModeRequest& m, const std::string& sender) const {
  const std::optional<assist::Mode> wanted = assist::parseMode(m.mode);
  if (!wanted) return refused("mode_unavailable", "Mode '" + m.mode + "' is not offered.");  // the schema's enum makes this unreachable
  GateDecision d;
  d.command = ModeCommand{*wanted, sender};
  d.event = "Mode " + m.mode + " requested by " + sender + ".";
  return d;
}

GateDecision CommandGate::resume(const std::string& sender, const ControlSnapshot* latest) const {
  const bool stopped = latest && (latest->state == assist::NavigatorState::kStopped ||
                                  latest->state == assist::NavigatorState::kStopping);
  const bool joystick_mode = latest && latest->mode != assist::Mode::kAuto;
  if (!stopped || (!latest->status.goal && !joystick_mode)) {
    return refused("nothing_to_resume", "There is no stopped goal to resume.");
  }
  GateDecision d;
  d.command = ResumeCommand{sender};
  d.event = "Resume from " + sender + ".";
  return d;
}

}  // namespace craneassist::server::net
