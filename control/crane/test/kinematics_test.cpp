#include "control/crane/kinematics.hpp"

#include <cmath>
#include <numbers>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "control/crane/test/test_model.hpp"

namespace craneassist::crane {
namespace {

using test::defaultCrane;

TEST(Kinematics, StretchedOutCraneHasTipAtSumOfLengthsAndGripperBelowIt) {
  const CraneModel& m = defaultCrane();
  const JointVectorD q = JointVectorD::Zero();
  const Eigen::Vector3d tip = tipPosition(m, q);
  EXPECT_NEAR(tip.x(), m.boom_pivot.x() + m.boom_length + m.arm_length, 1e-12);
  EXPECT_NEAR(tip.y(), m.boom_pivot.y(), 1e-12);
  EXPECT_NEAR(tip.z(), m.boom_pivot.z(), 1e-12);
  const GripperPose g = gripperPose(m, q);
  EXPECT_NEAR(g.x, tip.x() + m.tcp.x(), 1e-12);
  EXPECT_NEAR(g.z, tip.z() - m.rotator_offset + m.tcp.z(), 1e-12);
  EXPECT_NEAR(g.yaw, 0.0, 1e-12);
}

TEST(Kinematics, SlewedAndFoldedPoseMatchesHandComputedPlanarGeometry) {
  const CraneModel& m = defaultCrane();
  JointVectorD q = JointVectorD::Zero();
  q[kSlew] = std::numbers::pi / 2;
  q[kBoom] = 0.5;
  q[kArm] = -1.2;
  q[kTelescope] = 0.8;
  q[kRotator] = 0.3;
  // In the crane's plane: boom at 0.5 rad above horizontal, arm at 0.5 - 1.2 = -0.7 rad.
  const double radial = m.boom_pivot.x() + m.boom_length * std::cos(0.5) + (m.arm_length + 0.8) * std::cos(-0.7);
  const double height = m.boom_pivot.z() + m.boom_length * std::sin(0.5) + (m.arm_length + 0.8) * std::sin(-0.7);
  const Eigen::Vector3d tip = tipPosition(m, q);
  // Slewed by 90 degrees: the crane's x axis points along world y.
  EXPECT_NEAR(tip.x(), -m.boom_pivot.y(), 1e-12);
  EXPECT_NEAR(tip.y(), radial, 1e-12);
  EXPECT_NEAR(tip.z(), height, 1e-12);
  const GripperPose g = gripperPose(m, q);
  EXPECT_NEAR(g.yaw, std::numbers::pi / 2 + 0.3, 1e-12);
  // Hanging straight (sway zero): the grapple centre is right below the tip.
  const double drop = m.rotator_offset - m.tcp.z();
  EXPECT_NEAR(g.z, height - drop, 1e-12);
}

TEST(Kinematics, SwayAnglesTiltTheHangingLinkAboutTheirAxes) {
  const CraneModel& m = defaultCrane();
  JointVectorD q = JointVectorD::Zero();
  q[kBoom] = 0.4;
  q[kArm] = -1.0;
  const Eigen::Vector3d tip = tipPosition(m, q);
  const double drop = m.rotator_offset - m.tcp.z();
  const double a = 0.2;
  q[kSwayPitch] = a;  // about y: the gripper swings towards the column (-x)
  GripperPose g = gripperPose(m, q);
  EXPECT_NEAR(g.x, tip.x() - drop * std::sin(a), 1e-12);
  EXPECT_NEAR(g.z, tip.z() - drop * std::cos(a), 1e-12);
  q[kSwayPitch] = 0;
  q[kSwayRoll] = a;  // about x: sideways, towards +y
  g = gripperPose(m, q);
  EXPECT_NEAR(g.y, tip.y() + drop * std::sin(a), 1e-12);
  EXPECT_NEAR(g.z, tip.z() - drop * std::cos(a), 1e-12);
}

TEST(Kinematics, SwayAnglesAreAbsoluteSoPitchingTheBoomKeepsTheLinkVertical) {
  const CraneModel& m = defaultCrane();
  JointVectorD q = JointVectorD::Zero();
  for (double boom : {-0.2, 0.3, 1.1}) {
    q[kBoom] = boom;
    q[kArm] = -1.5;
    const BodyFrames<double> f = bodyFrames(m, q);
    const Eigen::Vector3d link_axis = f.rotation[kLinkBody].col(2);
    EXPECT_NEAR(link_axis.z(), 1.0, 1e-12) << "boom " << boom;
  }
}

TEST(Kinematics, GeometricJacobianMatchesFiniteDifferences) {
  const CraneModel& m = defaultCrane();
  std::mt19937 rng(7);
  for (int trial = 0; trial < 50; ++trial) {
    const JointVectorD q = test::randomConfiguration(m, rng);
    for (int body : {kBoomBody, kTelescopeBody, kGripperBody}) {
      const Eigen::Vector3d point = body == kGripperBody ? m.tcp : Eigen::Vector3d(0.3, 0.1, -0.2);
      const Eigen::Matrix<double, 6, kJoints> J = pointJacobian(m, q, body, point);
      Eigen::Matrix<double, 6, kJoints> fd;
      const double h = 1e-6;
      for (int j = 0; j < kJoints; ++j) {
        JointVectorD qp = q, qm = q;
        qp[j] += h;
        qm[j] -= h;
        const BodyFrames<double> fp = bodyFrames(m, qp), fm = bodyFrames(m, qm);
        fd.block<3, 1>(0, j) = (pointInWorld(fp, body, point) - pointInWorld(fm, body, point)) / (2 * h);
        const Eigen::AngleAxisd rot(fp.rotation[body] * fm.rotation[body].transpose());
        fd.block<3, 1>(3, j) = rot.axis() * rot.angle() / (2 * h);
      }
      const double scale = std::max(1.0, J.norm());
      EXPECT_LE((J - fd).norm() / scale, 1e-6) << "trial " << trial << " body " << body << "\n" << J << "\n" << fd;
    }
  }
}

}  // namespace
}  // namespace craneassist::crane
