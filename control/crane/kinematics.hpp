// Forward kinematics of the knuckle-boom crane, templated on the scalar so that Eigen's
// AutoDiffScalar runs through it.
//
// Frames (world: z up, origin at the slewing column's base on the ground):
//   column     rotates about world z by q[slew]
//   boom       at boom_pivot in the column frame, pitches about -y by q[boom] (up > 0)
//   arm        at (boom_length, 0, 0) in the boom frame, pitches about -y by q[arm]
//   telescope  slides along the arm's x by q[telescope]; its origin is the tip
//   cross      universal joint at the tip; about y, so that the hanging link's angle to
//              the vertical in the crane's plane is q[sway_pitch] (absolute, see below)
//   link       about the cross's x by q[sway_roll] (sideways swing); hangs along -z
//   gripper    rotator at (0, 0, -rotator_offset) in the link frame, about z by q[rotator]
//
// The sway angles are the joint-vector coordinates, absolute with respect to the slewing
// frame: zero means hanging straight down whatever the boom and arm do. The physical
// universal-joint angle relative to the telescope is q[sway_pitch] + q[boom] + q[arm]
// (the cross turns about the same axis as the pitch joints). "Chain coordinates" are those
// relative angles in chain order; dynamics.hpp works in them and maps back.
#pragma once

#include <array>
#include <cmath>

#include <Eigen/Core>

#include "control/crane/parameters.hpp"
#include "control/crane/types.hpp"

namespace craneassist::crane {

template <class Scalar>
struct BodyFrames {
  std::array<Matrix3<Scalar>, kBodies> rotation;   // body-to-world
  std::array<Vector3<Scalar>, kBodies> position;   // body origin in world
};

template <class Scalar>
Matrix3<Scalar> rotationX(const Scalar& a) {
  using std::cos;
  using std::sin;
  const Scalar c = cos(a), s = sin(a);
  Matrix3<Scalar> r;
  r << Scalar(1), Scalar(0), Scalar(0), Scalar(0), c, -s, Scalar(0), s, c;
  return r;
}
template <class Scalar>
Matrix3<Scalar> rotationY(const Scalar& a) {
  using std::cos;
  using std::sin;
  const Scalar c = cos(a), s = sin(a);
  Matrix3<Scalar> r;
  r << c, Scalar(0), s, Scalar(0), Scalar(1), Scalar(0), -s, Scalar(0), c;
  return r;
}
template <class Scalar>
Matrix3<Scalar> rotationZ(const Scalar& a) {
  using std::cos;
  using std::sin;
  const Scalar c = cos(a), s = sin(a);
  Matrix3<Scalar> r;
  r << c, -s, Scalar(0), s, c, Scalar(0), Scalar(0), Scalar(0), Scalar(1);
  return r;
}

// Joint-vector order -> chain order with relative universal-joint angles.
template <class Scalar>
JointVector<Scalar> chainCoordinates(const JointVector<Scalar>& q) {
  JointVector<Scalar> c;
  c << q[kSlew], q[kBoom], q[kArm], q[kTelescope], q[kSwayPitch] + q[kBoom] + q[kArm], q[kSwayRoll], q[kRotator];
  return c;
}

// The chain's joints: body i hangs on chain joint i.
struct ChainJoint {
  bool prismatic;
  Eigen::Vector3d axis;  // in the child body frame (equal to the parent's at zero angle)
};
inline const std::array<ChainJoint, kBodies>& chainJoints() {
  static const std::array<ChainJoint, kBodies> joints = {{
      {false, Eigen::Vector3d::UnitZ()},   // slew
      {false, -Eigen::Vector3d::UnitY()},  // boom
      {false, -Eigen::Vector3d::UnitY()},  // arm
      {true, Eigen::Vector3d::UnitX()},    // telescope
      {false, Eigen::Vector3d::UnitY()},   // cross (sway_pitch, relative)
      {false, Eigen::Vector3d::UnitX()},   // link (sway_roll)
      {false, Eigen::Vector3d::UnitZ()},   // gripper (rotator)
  }};
  return joints;
}

// Offset of chain joint i's origin in its parent body's frame at zero joint value.
inline Eigen::Vector3d chainOffset(const CraneModel& m, int i) {
  switch (i) {
    case kBoomBody: return m.boom_pivot;
    case kArmBody: return {m.boom_length, 0, 0};
    case kTelescopeBody: return {m.arm_length, 0, 0};
    case kGripperBody: return {0, 0, -m.rotator_offset};
    default: return Eigen::Vector3d::Zero();
  }
}

// Rotation of body i relative to its parent for chain coordinate qc_i.
template <class Scalar>
Matrix3<Scalar> chainJointRotation(int i, const Scalar& qc_i) {
  switch (i) {
    case kColumnBody: return rotationZ(qc_i);
    case kBoomBody:
    case kArmBody: return rotationY<Scalar>(-qc_i);
    case kTelescopeBody: return Matrix3<Scalar>::Identity();
    case kCrossBody: return rotationY(qc_i);
    case kLinkBody: return rotationX(qc_i);
    default: return rotationZ(qc_i);
  }
}

// Position of body i's origin in its parent's frame.
template <class Scalar>
Vector3<Scalar> chainJointTranslation(const CraneModel& m, int i, const Scalar& qc_i) {
  Vector3<Scalar> r = chainOffset(m, i).template cast<Scalar>();
  if (i == kTelescopeBody) r[0] += qc_i;
  return r;
}

template <class Scalar>
BodyFrames<Scalar> bodyFrames(const CraneModel& m, const JointVector<Scalar>& q) {
  const JointVector<Scalar> qc = chainCoordinates(q);
  BodyFrames<Scalar> f;
  Matrix3<Scalar> R = Matrix3<Scalar>::Identity();
  Vector3<Scalar> p = Vector3<Scalar>::Zero();
  for (int i = 0; i < kBodies; ++i) {
    p = p + R * chainJointTranslation(m, i, qc[i]);
    R = R * chainJointRotation(i, qc[i]);
    f.rotation[i] = R;
    f.position[i] = p;
  }
  return f;
}

// Telescope tip (the universal joint), world frame.
template <class Scalar>
Vector3<Scalar> tipPosition(const CraneModel& m, const JointVector<Scalar>& q) {
  return bodyFrames(m, q).position[kTelescopeBody];
}

// A point fixed in a body, in world coordinates.
template <class Scalar>
Vector3<Scalar> pointInWorld(const BodyFrames<Scalar>& f, int body, const Eigen::Vector3d& point_in_body) {
  return f.position[body] + f.rotation[body] * point_in_body.cast<Scalar>();
}

// Grapple centre (the tool centre point), world frame.
template <class Scalar>
Vector3<Scalar> tcpPosition(const CraneModel& m, const JointVector<Scalar>& q) {
  return pointInWorld(bodyFrames(m, q), kGripperBody, m.tcp);
}

// The operator's 4D gripper pose: grapple centre and the heading of the gripper's x axis
// in the horizontal plane, wrapped to (-pi, pi].
GripperPose gripperPose(const CraneModel& m, const JointVectorD& q);

// Geometric Jacobian (rows 0-2 linear velocity of the point, rows 3-5 angular velocity of
// the body, world frame) with respect to the joint vector (joint-vector order).
Eigen::Matrix<double, 6, kJoints> pointJacobian(const CraneModel& m, const JointVectorD& q, int body,
                                                const Eigen::Vector3d& point_in_body);

// Wrap an angle to (-pi, pi].
double wrapAngle(double a);

}  // namespace craneassist::crane
