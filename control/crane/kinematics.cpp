#include "control/crane/kinematics.hpp"

#include <numbers>

namespace craneassist::crane {

double wrapAngle(double a) {
  a = std::remainder(a, 2 * std::numbers::pi);
  return a <= -std::numbers::pi ? a + 2 * std::numbers::pi : a;
}

GripperPose gripperPose(const CraneModel& m, const JointVectorD& q) {
  const BodyFrames<double> f = bodyFrames(m, q);
  const Eigen::Vector3d p = pointInWorld(f, kGripperBody, m.tcp);
  const Eigen::Vector3d x_axis = f.rotation[kGripperBody].col(0);
  return {p.x(), p.y(), p.z(), std::atan2(x_axis.y(), x_axis.x())};
}

Eigen::Matrix<double, 6, kJoints> pointJacobian(const CraneModel& m, const JointVectorD& q, int body,
                                                const Eigen::Vector3d& point_in_body) {
  const BodyFrames<double> f = bodyFrames(m, q);
  const Eigen::Vector3d p = pointInWorld(f, body, point_in_body);
  // Columns in chain order: each ancestor joint moves the point about (or along) its axis.
  Eigen::Matrix<double, 6, kJoints> chain = Eigen::Matrix<double, 6, kJoints>::Zero();
  for (int i = 0; i <= body; ++i) {
    const ChainJoint& joint = chainJoints()[i];
    const Eigen::Vector3d axis = f.rotation[i] * joint.axis;
    if (joint.prismatic) {
      chain.block<3, 1>(0, i) = axis;
    } else {
      chain.block<3, 1>(0, i) = axis.cross(p - f.position[i]);
      chain.block<3, 1>(3, i) = axis;
    }
  }
  // Chain coordinates qc = T q (kinematics.hpp), so J_q = J_qc T.
  Eigen::Matrix<double, 6, kJoints> J;
  J.col(kSlew) = chain.col(kColumnBody);
  J.col(kBoom) = chain.col(kBoomBody) + chain.col(kCrossBody);
  J.col(kArm) = chain.col(kArmBody) + chain.col(kCrossBody);
  J.col(kTelescope) = chain.col(kTelescopeBody);
  J.col(kRotator) = chain.col(kGripperBody);
  J.col(kSwayPitch) = chain.col(kCrossBody);
  J.col(kSwayRoll) = chain.col(kLinkBody);
  return J;
}

}  // namespace craneassist::crane
