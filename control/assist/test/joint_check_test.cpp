// The joint readings' plausibility: what a fresh reading can still get wrong (not finite,
// out of range, a jump, frozen under a command), the latch until the operator's resume,
// and the perception step's gate on the same readings. Numbers from the shipped crane.json
// (slew max_velocity 0.5 rad/s, boom range [-0.35, 1.35] rad).
#include "control/assist/joint_check.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "control/crane/parameters.hpp"

namespace craneassist::assist {
namespace {

using namespace craneassist::crane;

const std::string kRoot = CRANEASSIST_SOURCE_DIR;

const CraneModel& model() {
  static const CraneModel m = loadCraneModel(kRoot + "/deploy/config/crane.json");
  return m;
}

JointVectorD start() {
  JointVectorD q = JointVectorD::Zero();
  q[kBoom] = 0.6;
  q[kArm] = -1.6;
  q[kTelescope] = 0.5;
  return q;
}

TEST(JointCheck, NonFiniteReadingsAreNamedWithTheirJoint) {
  JointCheck c(model(), JointCheckConfig{});
  JointVectorD q = start();
  EXPECT_EQ(c.check(0.0, q, ActuatedVectorD::Zero()), "");
  q[kArm] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(c.check(0.1, q, ActuatedVectorD::Zero()), "arm reads NaN");
  JointCheck d(model(), JointCheckConfig{});
  q = start();
  q[kBoom] = -std::numeric_limits<double>::infinity();
  EXPECT_EQ(d.check(0.0, q, ActuatedVectorD::Zero()), "boom reads -inf");
}

TEST(JointCheck, ASwayAngleIsJudgedOnlyWhereTheMachineMeasuresIt) {
  JointVectorD q = start();
  q[kSwayPitch] = std::numeric_limits<double>::quiet_NaN();
  JointCheck measured(model(), JointCheckConfig{});
  EXPECT_EQ(measured.check(0.0, q, ActuatedVectorD::Zero(), true), "sway_pitch reads NaN");
  JointCheck unmeasured(model(), JointCheckConfig{});
  EXPECT_EQ(unmeasured.check(0.0, q, ActuatedVectorD::Zero(), false), "");
}

TEST(JointCheck, AReadingBeyondTheJointsRangeByMoreThanTheMarginIsRefused) {
  JointCheckConfig k;
  k.range_margin = 0.1;
  JointVectorD q = start();
  q[kBoom] = model().limits[kBoom].max + 0.09;  // within the margin: a sensor's offset
  JointCheck c(model(), k);
  EXPECT_EQ(c.check(0.0, q, ActuatedVectorD::Zero()), "");
  JointCheck d(model(), k);
  q[kBoom] = model().limits[kBoom].max + 0.11;
  EXPECT_NE(d.check(0.0, q, ActuatedVectorD::Zero()).find("boom reads 1.460, outside its range"), std::string::npos);
}

TEST(JointCheck, AStepFasterThanTheJointCanMoveIsAJumpAndTheFastestRealMotionIsNot) {
  // Bound over 0.1 s for the slew: 2 x 0.5 rad/s x 0.1 s + 0.05 rad = 0.15 rad.
  const JointCheckConfig k;
  const double bound = k.jump_rate_factor * model().limits[kSlew].max_velocity * 0.1 + k.jump_margin;
  JointCheck c(model(), k);
  JointVectorD q = start();
  ASSERT_EQ(c.check(0.0, q, ActuatedVectorD::Zero()), "");
  q[kSlew] += 0.1 * model().limits[kSlew].max_velocity;  // at full speed for 0.1 s
  EXPECT_EQ(c.check(0.1, q, ActuatedVectorD::Zero()), "");
  q[kSlew] += bound + 0.01;
  EXPECT_NE(c.check(0.2, q, ActuatedVectorD::Zero()).find("slew jumped by 0.160 in 100 ms"), std::string::npos);
}

TEST(JointCheck, AReadingThatDoesNotChangeWhileItsJointIsCommandedIsFrozenAfterFrozenS) {
  JointCheckConfig k;
  k.frozen_s = 0.5;
  JointCheck c(model(), k);
  const JointVectorD q = start();
  ActuatedVectorD u = ActuatedVectorD::Zero();
  u[kSlew] = 0.2;  // 40 % of the slew's max_velocity
  double t = 0;
  std::string fault;
  for (; t < 2.0 && fault.empty(); t += 0.1) fault = c.check(t, q, u);
  EXPECT_NE(fault.find("slew reading frozen at 0.000"), std::string::npos) << fault;
  // Commanded since the reading at 0 (the reading at 0.1 is the first to see it): frozen
  // with the reading at 0.5.
  EXPECT_NEAR(t - 0.1, 0.5, 1e-9);
}

TEST(JointCheck, AStillReadingIsNoFaultWhileTheJointIsNotCommandedOrCommandedBelowTheFraction) {
  JointCheck c(model(), JointCheckConfig{});
  const JointVectorD q = start();
  ActuatedVectorD u = ActuatedVectorD::Zero();
  u[kSlew] = 0.04;  // 8 %: below frozen_command_fraction 0.1 (dead band, creeping)
  for (double t = 0; t < 3.0; t += 0.1) ASSERT_EQ(c.check(t, q, u), "") << t;
}

TEST(JointCheck, AFaultLatchesUntilAcknowledgedAndTheNextReadingStartsAFreshHistory) {
  JointCheck c(model(), JointCheckConfig{});
  JointVectorD q = start();
  ASSERT_EQ(c.check(0.0, q, ActuatedVectorD::Zero()), "");
  q[kSlew] += 0.3;  // slipped
  ASSERT_FALSE(c.check(0.1, q, ActuatedVectorD::Zero()).empty());
  // Later readings agree with each other, but the latch holds.
  EXPECT_FALSE(c.check(0.2, q, ActuatedVectorD::Zero()).empty());
  EXPECT_TRUE(c.latched());
  c.acknowledge();
  EXPECT_FALSE(c.latched());
  EXPECT_EQ(c.check(0.3, q, ActuatedVectorD::Zero()), "") << "the operator accepted the reading";
}

TEST(JointCheck, AssessRefusesWithoutLatchingAndKeepsTheLastPlausibleReadingAsItsBaseline) {
  JointCheck c(model(), JointCheckConfig{});
  JointVectorD q = start();
  ASSERT_EQ(c.assess(0.0, q, ActuatedVectorD::Zero()), "");
  JointVectorD slipped = q;
  slipped[kSlew] += 0.3;
  EXPECT_FALSE(c.assess(0.1, slipped, ActuatedVectorD::Zero()).empty());
  EXPECT_FALSE(c.latched());
  EXPECT_FALSE(c.assess(0.15, slipped, ActuatedVectorD::Zero()).empty()) << "still 0.3 rad off the baseline";
  EXPECT_EQ(c.assess(0.2, q, ActuatedVectorD::Zero()), "") << "back at the baseline";
}

TEST(PerceptionJointGate, TakesNoReadingWhileTheLoopHoldsAFaultAndTheFirstAfterwardsIsTheBaseline) {
  PerceptionJointGate g(model(), JointCheckConfig{});
  JointVectorD q = start();
  EXPECT_TRUE(g.admit(0.0, q, true, true));
  JointVectorD slipped = q;
  slipped[kSlew] += 0.3;
  std::string why;
  EXPECT_FALSE(g.admit(0.1, slipped, true, true, &why)) << "a jump the gate sees before the loop";
  EXPECT_NE(why.find("slew jumped"), std::string::npos) << why;
  EXPECT_FALSE(g.admit(0.2, slipped, true, false, &why)) << "the loop latched it";
  EXPECT_TRUE(why.empty());
  EXPECT_TRUE(g.admit(0.3, slipped, true, true)) << "the operator resumed: the reading is the new baseline";
  JointVectorD nan = slipped;
  nan[kArm] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(g.admit(0.4, nan, true, true));
}

}  // namespace
}  // namespace craneassist::assist
