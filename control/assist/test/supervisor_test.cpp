// The supervisor's watchdogs on time stamps alone: onset, once per loss, recovery, the
// limits' edges and which stop wins when several fire together.
#include "control/assist/supervisor.hpp"

#include <gtest/gtest.h>

namespace craneassist::assist {
namespace {

SupervisorConfig config() {
  SupervisorConfig c;
  c.heartbeat_s = 0.5;
  c.joint_feedback_s = 0.2;
  c.joystick_s = 0.2;
  return c;
}

// Everything fresh at `now`, the crane moving in `mode`.
SupervisorInput allFresh(double now, Mode mode = Mode::kAuto) {
  SupervisorInput in;
  in.now = now;
  in.heartbeat = in.joints = in.joystick = now;
  in.joystick_valid = true;
  in.mode = mode;
  in.state = NavigatorState::kMoving;
  return in;
}

TEST(Supervisor, JointFeedbackStopsOncePerLossAndRecovers) {
  Supervisor s(config());
  SupervisorInput in = allFresh(1.0);
  in.joints = -1;
  SupervisorVerdict v = s.check(in);
  ASSERT_TRUE(v.stop);
  EXPECT_EQ(v.stop->code, StopCode::kJointFeedbackStale);
  EXPECT_EQ(v.stop->detail, "(no joint reading received yet)");
  EXPECT_FALSE(v.feedback_fresh);
  EXPECT_TRUE(v.feedback_lost);
  in.now = 1.1;
  in.state = NavigatorState::kStopping;  // as the navigator does on the stop
  v = s.check(in);
  EXPECT_FALSE(v.stop) << "one stop per loss";
  EXPECT_FALSE(v.feedback_fresh) << "the valves stay neutral while it lasts";
  in.state = NavigatorState::kMoving;
  in.joints = 1.2, in.now = 1.2;
  v = s.check(in);
  EXPECT_TRUE(v.feedback_fresh);
  EXPECT_TRUE(v.feedback_back);
  EXPECT_FALSE(v.stop);
  // At the limit still fresh; past it stale, with the age in the detail.
  in.now = 1.4;
  EXPECT_TRUE(s.check(in).feedback_fresh);
  in.now = 1.45;
  v = s.check(in);
  EXPECT_FALSE(v.feedback_fresh);
  ASSERT_TRUE(v.stop);
  EXPECT_EQ(v.stop->detail, "(no reading for 250 ms)");
}

TEST(Supervisor, AMoveThatStartsWhileTheJointFeedbackIsStaleIsStoppedAgain) {
  // A resume under stale feedback would move nothing (the valves stay neutral) and say
  // nothing: the supervisor stops it again, naming the feedback.
  Supervisor s(config());
  SupervisorInput in = allFresh(1.0);
  in.joints = 0.5;
  ASSERT_TRUE(s.check(in).stop);
  in.now = 1.1;
  in.state = NavigatorState::kStopped;
  EXPECT_FALSE(s.check(in).stop);
  in.now = 1.2;
  in.state = NavigatorState::kPlanning;  // the operator resumed
  const SupervisorVerdict v = s.check(in);
  ASSERT_TRUE(v.stop);
  EXPECT_EQ(v.stop->code, StopCode::kJointFeedbackStale);
  EXPECT_FALSE(v.feedback_lost) << "the loss began before: logged once";
}

TEST(Supervisor, AStampAheadOfTheClockByMoreThanItsLimitIsAClockStepNotAFreshReading) {
  // The joint sensors' clock stepped 2 s forward: their readings look 2 s "younger" than
  // now. Counted as fresh they would hold the watchdog off for 2 s after they stop.
  Supervisor s(config());
  SupervisorInput in = allFresh(10.0);
  in.joints = 12.0;
  SupervisorVerdict v = s.check(in);
  EXPECT_FALSE(v.feedback_fresh);
  ASSERT_TRUE(v.stop);
  EXPECT_EQ(v.stop->code, StopCode::kJointFeedbackStale);
  EXPECT_EQ(v.stop->detail, "(reading stamped 2000 ms ahead of the clock: a clock step)");
  // Within the limit ahead (a stamp taken while the cycle ran) still fresh.
  Supervisor t(config());
  in.joints = 10.15;
  EXPECT_TRUE(t.check(in).feedback_fresh);
  // The operator's heartbeat from the future: the link counts as lost.
  Supervisor u(config());
  u.setOperatorGoal(true);
  in = allFresh(10.0);
  in.heartbeat = 11.0;
  v = u.check(in);
  ASSERT_TRUE(v.stop);
  EXPECT_EQ(v.stop->code, StopCode::kOperatorLinkLost);
}

TEST(Supervisor, AFreshButImpossibleReadingStopsWithJointFeedbackInvalidAndItsReason) {
  Supervisor s(config());
  SupervisorInput in = allFresh(1.0);
  in.joints_fault = "arm reads NaN";
  SupervisorVerdict v = s.check(in);
  EXPECT_FALSE(v.feedback_fresh) << "valves neutral";
  ASSERT_TRUE(v.stop);
  EXPECT_EQ(v.stop->code, StopCode::kJointFeedbackInvalid);
  EXPECT_EQ(v.stop->detail, "(arm reads NaN)");
  // Stale and impossible at once: stale names it (no reading is newer than the limit).
  Supervisor t(config());
  in.joints = 0.5;
  EXPECT_EQ(t.check(in).stop->code, StopCode::kJointFeedbackStale);
}

TEST(Supervisor, JoystickLossStopsOnlyWhileTheSticksOrTheEnableButtonDrive) {
  for (const Mode mode : {Mode::kManual, Mode::kAssist, Mode::kTip}) {
    Supervisor s(config());
    SupervisorInput in = allFresh(2.0, mode);
    EXPECT_TRUE(s.check(in).joystick_present);
    in.now = 2.3;  // the reading is 0.3 s old
    in.heartbeat = in.joints = 2.3;
    SupervisorVerdict v = s.check(in);
    EXPECT_FALSE(v.joystick_present);
    ASSERT_TRUE(v.stop) << toString(mode);
    EXPECT_EQ(v.stop->code, StopCode::kJoystickLost);
    EXPECT_EQ(v.stop->detail, "(no reading for 300 ms)");
    in.now = 2.4, in.heartbeat = in.joints = 2.4;
    EXPECT_FALSE(s.check(in).stop) << "one stop per loss";
    in.joystick = 2.4;
    EXPECT_TRUE(s.check(in).joystick_present);
    in.joystick_valid = false;
    in.joystick_fault = "checksum error";
    v = s.check(in);
    ASSERT_TRUE(v.stop) << "a new loss after the recovery";
    EXPECT_EQ(v.stop->detail, "(checksum error)");
  }
  // Standing in a joystick mode, or in auto without the enable requirement: no stop.
  Supervisor s(config());
  SupervisorInput in = allFresh(3.0, Mode::kManual);
  in.joystick = -1;
  in.state = NavigatorState::kIdle;
  EXPECT_FALSE(s.check(in).stop);
  in.mode = Mode::kAuto;
  in.state = NavigatorState::kMoving;
  EXPECT_FALSE(s.check(in).stop);
  // Auto on the enable button: the joystick is needed while planning or moving.
  SupervisorConfig c = config();
  c.enable_required = true;
  Supervisor e(c);
  in.state = NavigatorState::kPlanning;
  const SupervisorVerdict v = e.check(in);
  ASSERT_TRUE(v.stop);
  EXPECT_EQ(v.stop->code, StopCode::kJoystickLost);
  EXPECT_EQ(v.stop->detail, "(never received)");
}

TEST(Supervisor, HeartbeatGuardsOnlyAGoalAnOperatorSent) {
  Supervisor s(config());
  SupervisorInput in = allFresh(5.0);
  in.heartbeat = 4.0;  // 1 s old
  EXPECT_FALSE(s.check(in).stop) << "a goal from nobody on the network";
  s.setOperatorGoal(true);
  in.state = NavigatorState::kReached;
  EXPECT_FALSE(s.check(in).stop) << "standing at the goal";
  in.state = NavigatorState::kMoving;
  in.heartbeat = 4.5;  // at the limit
  EXPECT_FALSE(s.check(in).stop);
  in.heartbeat = 4.49;
  const SupervisorVerdict v = s.check(in);
  ASSERT_TRUE(v.stop);
  EXPECT_EQ(v.stop->code, StopCode::kOperatorLinkLost);
  EXPECT_TRUE(v.link_lost);
  EXPECT_NEAR(v.heartbeat_age, 0.51, 1e-9);
  EXPECT_FALSE(s.operatorGoal()) << "the goal is given up";
  EXPECT_FALSE(s.check(in).stop) << "one stop per loss";
}

TEST(Supervisor, TheMostSevereStopWinsWhenSeveralFireTogether) {
  Supervisor s(config());
  s.setOperatorGoal(true);
  SupervisorInput in = allFresh(10.0, Mode::kManual);
  in.heartbeat = in.joystick = in.joints = 9.0;
  const SupervisorVerdict v = s.check(in);
  EXPECT_TRUE(v.feedback_lost && v.joystick_lost && v.link_lost);
  ASSERT_TRUE(v.stop);
  EXPECT_EQ(v.stop->code, StopCode::kJointFeedbackStale);
  Supervisor t(config());
  t.setOperatorGoal(true);
  in.joints = 10.0;
  const SupervisorVerdict w = t.check(in);
  ASSERT_TRUE(w.stop);
  EXPECT_EQ(w.stop->code, StopCode::kJoystickLost);
}

TEST(Supervisor, ASilentLidarStopsEveryMoveNamingItAndNothingWhileStill) {
  SupervisorConfig c = config();
  c.lidar_s = 0.3;
  Supervisor s(c);
  SupervisorInput in = allFresh(5.0);
  in.lidars = {{"column_avia_left", 4.9}, {"column_avia_top", 4.5}};
  SupervisorVerdict v = s.check(in);
  ASSERT_TRUE(v.stop);
  EXPECT_EQ(v.stop->code, StopCode::kLidarStale);
  EXPECT_EQ(v.stop->detail, "(column_avia_top: no frame for 500 ms)");
  // Not once per onset: the next move while it is still silent is stopped again.
  v = s.check(in);
  ASSERT_TRUE(v.stop);
  EXPECT_EQ(v.stop->code, StopCode::kLidarStale);
  in.state = NavigatorState::kPlanning;
  EXPECT_TRUE(s.check(in).stop) << "a plan is a move about to start";
  in.state = NavigatorState::kStopped;
  EXPECT_FALSE(s.check(in).stop) << "standing still with a silent sensor is no reason to stop";
  in.state = NavigatorState::kMoving;
  in.lidars[1].stamp = 4.75;  // 0.25 s old: within the limit
  EXPECT_FALSE(s.check(in).stop);
  in.lidars[0].stamp = -1;
  ASSERT_TRUE(s.check(in).stop);
  EXPECT_EQ(s.check(in).stop->detail, "(column_avia_left: no frame yet)");
  in.lidars.clear();  // no live LiDAR (the simulated backend)
  EXPECT_FALSE(s.check(in).stop);
}

TEST(Supervisor, ASilentLidarRanksBelowJointFeedbackAndAboveTheJoystick) {
  Supervisor s(config());
  SupervisorInput in = allFresh(5.0, Mode::kAssist);
  in.lidars = {{"column_avia_left", 1.0}};
  in.joystick = 1.0;
  SupervisorVerdict v = s.check(in);
  ASSERT_TRUE(v.stop);
  EXPECT_EQ(v.stop->code, StopCode::kLidarStale);
  Supervisor t(config());
  in.joints = 1.0;
  v = t.check(in);
  ASSERT_TRUE(v.stop);
  EXPECT_EQ(v.stop->code, StopCode::kJointFeedbackStale);
}

}  // namespace
}  // namespace craneassist::assist
