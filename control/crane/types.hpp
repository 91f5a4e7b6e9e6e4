// Joint-space vector types and index conventions of the crane model.
//
// Index order everywhere (DESIGN.md): 0 slew, 1 boom, 2 arm, 3 telescope (m),
// 4 rotator, 5 sway_pitch, 6 sway_roll. The first five are actuated (q_A), the last two
// passive (q_P). The sway angles are absolute: zero means the link hangs along world -z
// (for the slewing frame); see kinematics.hpp for the exact frames.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace craneassist::crane {

inline constexpr int kJoints = 7;
inline constexpr int kActuated = 5;
inline constexpr int kPassive = 2;

enum Joint : int {
  kSlew = 0,
  kBoom = 1,
  kArm = 2,
  kTelescope = 3,
  kRotator = 4,
  kSwayPitch = 5,
  kSwayRoll = 6,
};

template <class Scalar>
using JointVector = Eigen::Matrix<Scalar, kJoints, 1>;
template <class Scalar>
using ActuatedVector = Eigen::Matrix<Scalar, kActuated, 1>;
template <class Scalar>
using PassiveVector = Eigen::Matrix<Scalar, kPassive, 1>;
template <class Scalar>
using Vector3 = Eigen::Matrix<Scalar, 3, 1>;
template <class Scalar>
using Matrix3 = Eigen::Matrix<Scalar, 3, 3>;

using JointVectorD = JointVector<double>;
using ActuatedVectorD = ActuatedVector<double>;
using PassiveVectorD = PassiveVector<double>;

// A gripper pose in the operator's terms: grapple centre position and yaw about world z.
struct GripperPose {
  double x = 0, y = 0, z = 0, yaw = 0;
};

}  // namespace craneassist::crane
