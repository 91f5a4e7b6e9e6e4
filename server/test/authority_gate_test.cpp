// The authority lease and the command gate on their own: no sockets, the service time
// passed in (the attacks on them through real sockets are in tests/security_*_test.cpp).
#include <gtest/gtest.h>

#include "control/crane/test/test_model.hpp"
#include "server/net/authority.hpp"
#include "server/net/command_gate.hpp"

namespace craneassist::server::net {
namespace {

TEST(Authority, TheLeaseIsKeptByHeartbeatsAndPongsAndLostWithoutEither) {
  Authority a(2.0, 0.5);
  EXPECT_FALSE(a.held());
  a.take(7, "operator-7 (127.0.0.1)", 10.0);
  EXPECT_TRUE(a.heldBy(7));
  EXPECT_FALSE(a.heldBy(8));
  EXPECT_FALSE(a.heldBy(0));
  EXPECT_EQ(a.judge(10.0, 10.0), Authority::Lease::kPingDue) << "the first ping at once";
  EXPECT_EQ(a.judge(10.2, 10.0), Authority::Lease::kKept);
  EXPECT_EQ(a.judge(10.5, 10.0), Authority::Lease::kPingDue) << "every ping_s";
  a.heartbeat(11.9);
  EXPECT_EQ(a.judge(12.0, 11.0), Authority::Lease::kPingDue);
  EXPECT_EQ(a.judge(13.9, 13.0), Authority::Lease::kPingDue) << "2.0 s since the heartbeat: still kept";
  EXPECT_EQ(a.judge(13.95, 13.0), Authority::Lease::kNoHeartbeat);
  a.heartbeat(14.0);
  EXPECT_EQ(a.judge(15.1, 13.0), Authority::Lease::kNotReading) << "heartbeats, but no pong for 2.1 s";
  EXPECT_EQ(a.release(), "operator-7 (127.0.0.1)");
  EXPECT_FALSE(a.held());
  EXPECT_EQ(a.label(), "");
  EXPECT_EQ(a.release(), "") << "nobody held it";
}

class Gate : public ::testing::Test {
 protected:
  Gate() : gate_(crane::test::defaultCrane(), 0.0, 1.0) {}
  // A snapshot of a crane at rest in `mode`, with fresh feedback and a fresh map.
  static ControlSnapshot ready(assist::Mode mode = assist::Mode::kAuto) {
    ControlSnapshot s;
    s.mode = mode;
    s.status.mode = assist::toString(mode);
    s.state = assist::NavigatorState::kIdle;
    s.feedback_fresh = true;
    s.status.map_version = 3;
    s.status.map_age = 0.1;
    s.status.q = {0.0, 0.6, -1.6, 0.5, 0.0, 0.0, 0.0};
    return s;
  }
  static protocol::Goal goalAt(double x, double y, double z) {
    protocol::Goal g;
    g.pose = {x, y, z, 0.0};
    return g;
  }
  CommandGate gate_;
};

TEST_F(Gate, AGoalIsTakenInAutoWithFreshFeedbackAndAFreshMapAndRefusedOtherwise) {
  ControlSnapshot s = ready();
  GateDecision d = gate_.goal(goalAt(5.0, 2.0, 1.5), "operator-1", &s);
  ASSERT_TRUE(d.accepted()) << d.code << ": " << d.message;
  const auto* goal = std::get_if<GoalCommand>(&*d.command);
  ASSERT_NE(goal, nullptr);
  EXPECT_EQ(goal->session, "operator-1");
  EXPECT_DOUBLE_EQ(goal->pose.x, 5.0);
  EXPECT_EQ(d.event, "Goal x 5.00, y 2.00, z 1.50 m, yaw 0.00 rad from operator-1.");

  EXPECT_EQ(gate_.goal(goalAt(13.0, 0.0, 1.5), "operator-1", &s).code, "goal_unreachable");
  ControlSnapshot manual = ready(assist::Mode::kManual);
  const GateDecision wrong = gate_.goal(goalAt(5.0, 2.0, 1.5), "operator-1", &manual);
  EXPECT_EQ(wrong.code, "wrong_mode");
  EXPECT_NE(wrong.message.find("manual mode"), std::string::npos) << wrong.message;
  ControlSnapshot stale = ready();
  stale.feedback_fresh = false;
  EXPECT_EQ(gate_.goal(goalAt(5.0, 2.0, 1.5), "operator-1", &stale).code, "joint_feedback_stale");
  ControlSnapshot old_map = ready();
  old_map.status.map_age = 1.5;
  EXPECT_EQ(gate_.goal(goalAt(5.0, 2.0, 1.5), "operator-1", &old_map).code, "map_stale");
  ControlSnapshot no_map = ready();
  no_map.status.map_version = 0;
  EXPECT_EQ(gate_.goal(goalAt(5.0, 2.0, 1.5), "operator-1", &no_map).code, "map_stale");
  EXPECT_EQ(gate_.goal(goalAt(5.0, 2.0, 1.5), "operator-1", nullptr).code, "map_stale") << "before the first snapshot";
}

TEST_F(Gate, ResumeNeedsAStopToResumeFrom) {
  ControlSnapshot idle = ready();
  EXPECT_EQ(gate_.resume("operator-1", &idle).code, "nothing_to_resume");
  EXPECT_EQ(gate_.resume("operator-1", nullptr).code, "nothing_to_resume");
  ControlSnapshot stopped = ready();
  stopped.state = assist::NavigatorState::kStopped;
  EXPECT_EQ(gate_.resume("operator-1", &stopped).code, "nothing_to_resume") << "auto without a goal";
  stopped.status.goal = protocol::Pose{5.0, 2.0, 1.5, 0.0};
  EXPECT_TRUE(gate_.resume("operator-1", &stopped).accepted());
  ControlSnapshot stopping = ready(assist::Mode::kAssist);
  stopping.state = assist::NavigatorState::kStopping;
  const GateDecision d = gate_.resume("operator-2", &stopping);
  ASSERT_TRUE(d.accepted()) << "a joystick mode hands the sticks back";
  EXPECT_EQ(std::get<ResumeCommand>(*d.command).session, "operator-2");
  EXPECT_EQ(d.event, "Resume from operator-2.");
}

TEST_F(Gate, ModeRequestsBecomeModeCommands) {
  protocol::ModeRequest m;
  m.mode = "tip";
  const GateDecision d = gate_.mode(m, "operator-1");
  ASSERT_TRUE(d.accepted());
  EXPECT_EQ(std::get<ModeCommand>(*d.command).mode, assist::Mode::kTip);
  m.mode = "fly";
  EXPECT_EQ(gate_.mode(m, "operator-1").code, "mode_unavailable");
}

}  // namespace
}  // namespace craneassist::server::net
