#include "control/crane/inverse_kinematics.hpp"

#include <cmath>
#include <numbers>

#include <gtest/gtest.h>

#include "control/crane/collision_spheres.hpp"
#include "control/crane/dynamics.hpp"
#include "control/crane/kinematics.hpp"
#include "control/crane/test/test_model.hpp"

namespace craneassist::crane {
namespace {

using test::defaultCrane;

JointVectorD seedPose() {
  JointVectorD q = JointVectorD::Zero();
  q[kBoom] = 0.6;
  q[kArm] = -1.6;
  q[kTelescope] = 0.5;
  return q;
}

bool allSpheresAboveGround(const CraneModel& m, const JointVectorD& q) {
  const SphereSet<double> s = collisionSpheres(m, q);
  for (int link = 0; link < kLinks; ++link) {
    for (int k = 0; k < s.count[link]; ++k) {
      if (s.center[link][k].z() - s.radius[link][k] < 0) return false;
    }
  }
  return true;
}

TEST(InverseKinematics, SolvesThousandRandomReachablePosesToAMillimetreAndATenthOfADegree) {
  // Poses made by forward kinematics of random configurations (gripper hanging at rest,
  // every sphere above the ground), solved from one fixed seed.
  const CraneModel& m = defaultCrane();
  std::mt19937 rng(21);
  int solved = 0, total = 0;
  while (total < 1000) {
    JointVectorD q = test::randomConfiguration(m, rng);
    q.tail<kPassive>() = passiveEquilibrium(m, q.head<kActuated>());
    if (!allSpheresAboveGround(m, q)) continue;
    ++total;
    const GripperPose target = gripperPose(m, q);
    const IkResult r = solveInverseKinematics(m, target, seedPose());
    if (!r.ok) continue;
    const GripperPose got = gripperPose(m, r.q);
    const double position_error = std::hypot(got.x - target.x, got.y - target.y, got.z - target.z);
    const double yaw_error = std::abs(wrapAngle(got.yaw - target.yaw));
    ASSERT_LE(position_error, 1e-3);
    ASSERT_LE(yaw_error, 0.1 * std::numbers::pi / 180);
    for (int i = 0; i < kActuated; ++i) {
      ASSERT_GE(r.q[i], m.limits[i].min - 1e-9);
      ASSERT_LE(r.q[i], m.limits[i].max + 1e-9);
    }
    const PassiveVectorD rest = passiveEquilibrium(m, r.q.head<kActuated>());
    ASSERT_LT((r.q.tail<kPassive>() - rest).norm(), 1e-9);  // hanging at rest
    ++solved;
  }
  RecordProperty("solved", solved);
  EXPECT_GE(solved, 995) << solved << " of " << total;
}

TEST(InverseKinematics, PosesOutOfReachAreReportedUnreachableNeverAnswered) {
  const CraneModel& m = defaultCrane();
  const double reach = m.boom_pivot.x() + m.boom_length + m.arm_length + m.limits[kTelescope].max;
  std::mt19937 rng(23);
  for (int trial = 0; trial < 200; ++trial) {
    const double yaw = std::uniform_real_distribution<double>(-3, 3)(rng);
    const double radius = std::uniform_real_distribution<double>(reach + 0.5, reach + 5)(rng);
    const double z = std::uniform_real_distribution<double>(0.5, 4)(rng);
    const IkResult r = solveInverseKinematics(m, {radius * std::cos(yaw), radius * std::sin(yaw), z, 0.0}, seedPose());
    EXPECT_FALSE(r.ok);
    EXPECT_EQ(r.failure, IkFailure::kOutOfReach) << r.message;
  }
  const IkResult above = solveInverseKinematics(m, {3.0, 0.0, 14.0, 0.0}, seedPose());
  EXPECT_FALSE(above.ok);
  EXPECT_EQ(above.failure, IkFailure::kOutOfReach);
}

TEST(InverseKinematics, TargetBelowTheGroundIsReportedAsSuch) {
  const CraneModel& m = defaultCrane();
  const IkResult r = solveInverseKinematics(m, {5.0, 1.0, 0.2, 0.0}, seedPose());
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.failure, IkFailure::kBelowGround) << r.message;
}

TEST(InverseKinematics, RedundancyResolvesToTheConfigurationNearestTheSeed) {
  // The same target from two seeds with different telescope extensions: each answer
  // keeps the telescope near its seed.
  const CraneModel& m = defaultCrane();
  const GripperPose target{6.0, 1.0, 1.5, 0.3};
  JointVectorD short_seed = seedPose(), long_seed = seedPose();
  short_seed[kTelescope] = 0.2;
  long_seed[kTelescope] = 1.8;
  const IkResult a = solveInverseKinematics(m, target, short_seed);
  const IkResult b = solveInverseKinematics(m, target, long_seed);
  ASSERT_TRUE(a.ok && b.ok);
  EXPECT_LT(a.q[kTelescope], b.q[kTelescope]);
}

TEST(InverseKinematics, DesignExampleGoalIsReachable) {
  const CraneModel& m = defaultCrane();
  const IkResult r = solveInverseKinematics(m, {5.0, 3.0, 1.5, 0.0}, seedPose());
  ASSERT_TRUE(r.ok) << r.message;
  const GripperPose got = gripperPose(m, r.q);
  EXPECT_NEAR(got.x, 5.0, 1e-6);
  EXPECT_NEAR(got.y, 3.0, 1e-6);
  EXPECT_NEAR(got.z, 1.5, 1e-6);
}

}  // namespace
}  // namespace craneassist::crane
