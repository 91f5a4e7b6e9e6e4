// Multibody dynamics of the whole 7-joint chain (recursive Newton-Euler), and from it the
// pendulum dynamics of DESIGN.md:
//   qdd_P = -D_P(q)^-1 (D_M(q) qdd_A + C_P(q, qd) qd + g_P(q))  (+ friction, external force)
// Templated on the scalar so that AutoDiff differentiates through it.
//
// The hydraulic actuators are stiff velocity sources: q_A follows the actuator model and
// the passive rows of the equations of motion give the sway. The actuated rows give the
// joint torques/forces the cylinders must supply (used for checks and sizing only).
#pragma once

#include <Eigen/Core>
#include <Eigen/Dense>

#include "control/crane/kinematics.hpp"
#include "control/crane/parameters.hpp"
#include "control/crane/types.hpp"

namespace craneassist::crane {

namespace detail {

// Newton-Euler in body coordinates (Luh-Walker-Paul form) over chain coordinates. Returns
// the generalised forces of the chain joints from `first_row` on (the rest left zero):
// for the passive rows only the pendulum bodies need the backward pass.
template <class Scalar>
JointVector<Scalar> rneaChain(const CraneModel& m, const JointVector<Scalar>& qc, const JointVector<Scalar>& qdc,
                              const JointVector<Scalar>& qddc, bool with_gravity,
                              const Vector3<Scalar>& force_on_gripper_world, int first_row = 0) {
  using V3 = Vector3<Scalar>;
  using M3 = Matrix3<Scalar>;
  std::array<M3, kBodies> R;    // parent-to-child rotation (child frame expressed in parent)
  std::array<V3, kBodies> r;    // child origin in the parent frame
  std::array<V3, kBodies> F, N; // inertial force and moment about the COM, body frame
  std::array<M3, kBodies> R_world;

  V3 w = V3::Zero(), dw = V3::Zero();
  // The base accelerates upwards at g: gravity enters every body through the recursion.
  V3 a = with_gravity ? V3(Scalar(0), Scalar(0), Scalar(m.gravity)) : V3::Zero();
  M3 Rw = M3::Identity();
  for (int i = 0; i < kBodies; ++i) {
    const ChainJoint& joint = chainJoints()[i];
    R[i] = chainJointRotation(i, qc[i]);
    r[i] = chainJointTranslation(m, i, qc[i]);
    Rw = Rw * R[i];
    R_world[i] = Rw;
    const M3 Rt = R[i].transpose();
    const V3 z = joint.axis.template cast<Scalar>();
    // Acceleration of this body's origin, from the parent's motion (parent frame).
    const V3 a_origin_parent = a + dw.cross(r[i]) + w.cross(w.cross(r[i]));
    V3 w_i = Rt * w;
    V3 dw_i = Rt * dw;
    V3 a_i = Rt * a_origin_parent;
    if (joint.prismatic) {
      a_i = a_i + z * qddc[i] + Scalar(2) * w_i.cross(z * qdc[i]);
    } else {
      dw_i = dw_i + z * qddc[i] + w_i.cross(z * qdc[i]);
      w_i = w_i + z * qdc[i];
    }
    w = w_i;
    dw = dw_i;
    a = a_i;
    const RigidBody& body = m.bodies[i];
    const V3 c = body.com.template cast<Scalar>();
    const V3 a_com = a + dw.cross(c) + w.cross(w.cross(c));
    const V3 I = body.inertia.template cast<Scalar>();
    const V3 Iw = I.cwiseProduct(w);
    F[i] = Scalar(body.mass) * a_com;
    N[i] = I.cwiseProduct(dw) + w.cross(Iw);
  }
  // External force on the gripper at its COM (a rope pull), world frame.
  const V3 f_ext = R_world[kGripperBody].transpose() * force_on_gripper_world;

  JointVector<Scalar> tau = JointVector<Scalar>::Zero();
  V3 f = V3::Zero(), n = V3::Zero();  // force and moment (about the origin) of the child on this body
  for (int i = kBodies - 1; i >= first_row; --i) {
    const V3 c = m.bodies[i].com.template cast<Scalar>();
    V3 f_i = F[i];
    V3 n_i = N[i] + c.cross(F[i]);
    if (i == kGripperBody) {
      f_i = f_i - f_ext;
      n_i = n_i - c.cross(f_ext);
    }
    if (i + 1 < kBodies) {
      const V3 f_child = R[i + 1] * f;
      f_i = f_i + f_child;
      n_i = n_i + R[i + 1] * n + r[i + 1].cross(f_child);
    }
    f = f_i;
    n = n_i;
    const V3 z = chainJoints()[i].axis.template cast<Scalar>();
    tau[i] = chainJoints()[i].prismatic ? f.dot(z) : n.dot(z);
  }
  return tau;
}

template <class Scalar>
JointVector<Scalar> toJointOrder(const JointVector<Scalar>& tau_c) {
  // Generalised forces transform with T^T where qc = T q (kinematics.hpp).
  JointVector<Scalar> tau;
  tau << tau_c[kColumnBody], tau_c[kBoomBody] + tau_c[kCrossBody], tau_c[kArmBody] + tau_c[kCrossBody],
      tau_c[kTelescopeBody], tau_c[kGripperBody], tau_c[kCrossBody], tau_c[kLinkBody];
  return tau;
}

}  // namespace detail

// Inverse dynamics in joint-vector coordinates: generalised forces (N m or N) needed for
// the accelerations qdd, including gravity and an optional force on the gripper's COM.
template <class Scalar>
JointVector<Scalar> inverseDynamics(const CraneModel& m, const JointVector<Scalar>& q, const JointVector<Scalar>& qd,
                                    const JointVector<Scalar>& qdd,
                                    const Vector3<Scalar>& force_on_gripper = Vector3<Scalar>::Zero()) {
  const JointVector<Scalar> tau_c = detail::rneaChain(m, chainCoordinates(q), chainCoordinates(qd),
                                                      chainCoordinates(qdd), true, force_on_gripper);
  return detail::toJointOrder(tau_c);
}

// Joint-space mass matrix D(q), built column by column from unit accelerations.
Eigen::Matrix<double, kJoints, kJoints> massMatrix(const CraneModel& m, const JointVectorD& q);

namespace detail {

// Motion of the universal joint's frame base, expressed in the slewing (column) frame:
// the frame's angular velocity and acceleration (about z, from the slew) and the tip's
// linear acceleration as seen from the inertial frame, plus g upwards (gravity enters the
// recursion as a base acceleration). Closed form from the planar boom-arm-telescope chain.
template <class Scalar>
struct PivotMotion {
  Vector3<Scalar> omega, alpha, accel;
};

template <class Scalar>
PivotMotion<Scalar> pivotMotion(const CraneModel& m, const JointVector<Scalar>& q, const JointVector<Scalar>& qd,
                                const ActuatedVector<Scalar>& qdd, bool with_gravity) {
  using std::cos;
  using std::sin;
  using V3 = Vector3<Scalar>;
  const Scalar t1 = q[kBoom], t12 = q[kBoom] + q[kArm];
  const Scalar w1 = qd[kBoom], w12 = qd[kBoom] + qd[kArm];
  const Scalar a1 = qdd[kBoom], a12 = qdd[kBoom] + qdd[kArm];
  const Scalar len = Scalar(m.arm_length) + q[kTelescope];
  const Scalar ext_rate = qd[kTelescope], ext_acc = qdd[kTelescope];
  const Scalar c1 = cos(t1), s1 = sin(t1), c12 = cos(t12), s12 = sin(t12);
  const Scalar L1(m.boom_length);
  // Tip position, radial velocity and acceleration in the column frame's x-z plane (the
  // vertical velocity has no Coriolis term about the vertical slewing axis).
  const Scalar px = Scalar(m.boom_pivot.x()) + L1 * c1 + len * c12;
  const Scalar py = Scalar(m.boom_pivot.y());
  const Scalar vx = -L1 * s1 * w1 + ext_rate * c12 - len * s12 * w12;
  const Scalar ax = L1 * (-s1 * a1 - c1 * w1 * w1) + ext_acc * c12 - Scalar(2) * ext_rate * w12 * s12 +
                    len * (-s12 * a12 - c12 * w12 * w12);
  const Scalar az = L1 * (c1 * a1 - s1 * w1 * w1) + ext_acc * s12 + Scalar(2) * ext_rate * w12 * c12 +
                    len * (c12 * a12 - s12 * w12 * w12);
  // The column turns at w about z: add Coriolis, Euler and centripetal terms.
  const Scalar w = qd[kSlew], dw = qdd[kSlew];
  PivotMotion<Scalar> out;
  out.omega = V3(Scalar(0), Scalar(0), w);
  out.alpha = V3(Scalar(0), Scalar(0), dw);
  out.accel = V3(ax - dw * py - w * w * px,
                 Scalar(2) * w * vx + dw * px - w * w * py,
                 az + (with_gravity ? Scalar(m.gravity) : Scalar(0)));
  return out;
}

// Elementary rotations about a body axis (0 x, 1 y, 2 z) by the angle with cosine c and
// sine s: R v (child to parent) and R^T v (parent to child), without 3x3 products.
template <class Scalar>
Vector3<Scalar> rotateToParent(int axis, const Scalar& c, const Scalar& s, const Vector3<Scalar>& v) {
  switch (axis) {
    case 0: return {v.x(), c * v.y() - s * v.z(), s * v.y() + c * v.z()};
    case 1: return {c * v.x() + s * v.z(), v.y(), c * v.z() - s * v.x()};
    default: return {c * v.x() - s * v.y(), s * v.x() + c * v.y(), v.z()};
  }
}
template <class Scalar>
Vector3<Scalar> rotateToChild(int axis, const Scalar& c, const Scalar& s, const Vector3<Scalar>& v) {
  return rotateToParent<Scalar>(axis, c, Scalar(-s), v);
}

// Newton-Euler over the pendulum subtree only (cross, link, gripper), from the pivot's
// motion: the generalised forces of sway_pitch and sway_roll. The sway angles are relative
// to the slewing frame, which is why the base is that frame (kinematics.hpp). The joints
// turn about y (cross), x (link) and z (rotator); only the rotator sits at an offset.
template <class Scalar>
PassiveVector<Scalar> pendulumRnea(const CraneModel& m, const PivotMotion<Scalar>& base, const JointVector<Scalar>& q,
                                   const JointVector<Scalar>& qd, const Scalar& qdd_rotator,
                                   const PassiveVector<Scalar>& qdd_passive, const Vector3<Scalar>& force_world,
                                   bool with_force = true) {
  using std::cos;
  using std::sin;
  using V3 = Vector3<Scalar>;
  constexpr int kFirst = kCrossBody, kCount = kBodies - kCrossBody;
  constexpr int kAxis[kCount] = {1, 0, 2};
  const Scalar value[kCount] = {q[kSwayPitch], q[kSwayRoll], q[kRotator]};
  const Scalar rate[kCount] = {qd[kSwayPitch], qd[kSwayRoll], qd[kRotator]};
  const Scalar acc[kCount] = {qdd_passive[0], qdd_passive[1], qdd_rotator};
  const V3 rotator_offset(Scalar(0), Scalar(0), Scalar(-m.rotator_offset));
  Scalar c[kCount], s[kCount];
  std::array<V3, kCount> F, N;
  V3 w = base.omega, dw = base.alpha, a = base.accel;
  for (int k = 0; k < kCount; ++k) {
    c[k] = cos(value[k]);
    s[k] = sin(value[k]);
    const int ax = kAxis[k];
    if (k == kCount - 1) a = a + dw.cross(rotator_offset) + w.cross(w.cross(rotator_offset));
    const V3 w_in = rotateToChild(ax, c[k], s[k], w);
    dw = rotateToChild(ax, c[k], s[k], dw);
    a = rotateToChild(ax, c[k], s[k], a);
    // dw += z acc + w_in x (z rate), z the joint's unit axis.
    dw[ax] += acc[k];
    dw[(ax + 1) % 3] += w_in[(ax + 2) % 3] * rate[k];
    dw[(ax + 2) % 3] -= w_in[(ax + 1) % 3] * rate[k];
    w = w_in;
    w[ax] += rate[k];
    const RigidBody& body = m.bodies[kFirst + k];
    const V3 com = body.com.template cast<Scalar>();
    const V3 I = body.inertia.template cast<Scalar>();
    F[k] = Scalar(body.mass) * (a + dw.cross(com) + w.cross(w.cross(com)));
    N[k] = I.cwiseProduct(dw) + w.cross(I.cwiseProduct(w));
  }
  V3 f_ext = V3::Zero();
  if (with_force) {
    // The pull on the gripper's COM, into the gripper frame (the slewing frame is the
    // world turned about z by q[slew]).
    const Scalar cs = cos(q[kSlew]), ss = sin(q[kSlew]);
    f_ext = rotateToChild(2, cs, ss, force_world);
    for (int k = 0; k < kCount; ++k) f_ext = rotateToChild(kAxis[k], c[k], s[k], f_ext);
  }
  PassiveVector<Scalar> tau;
  V3 f = V3::Zero(), n = V3::Zero();
  for (int k = kCount - 1; k >= 0; --k) {
    const V3 com = m.bodies[kFirst + k].com.template cast<Scalar>();
    V3 f_i = F[k], n_i = N[k] + com.cross(F[k]);
    if (k == kCount - 1 && with_force) {
      f_i = f_i - f_ext;
      n_i = n_i - com.cross(f_ext);
    }
    if (k + 1 < kCount) {
      const V3 f_child = rotateToParent(kAxis[k + 1], c[k + 1], s[k + 1], f);
      f_i = f_i + f_child;
      n_i = n_i + rotateToParent(kAxis[k + 1], c[k + 1], s[k + 1], n);
      if (k + 1 == kCount - 1) n_i = n_i + rotator_offset.cross(f_child);
    }
    f = f_i;
    n = n_i;
    if (k < kPassive) tau[k] = n[kAxis[k]];
  }
  return tau;
}

}  // namespace detail

// The pendulum's accelerations for given actuated accelerations: the passive rows of the
// equations of motion solved for qdd_P, with viscous friction on the universal joint's
// relative rates and an optional force on the gripper's COM (world frame, N).
// Only the pendulum subtree enters: its pivot's motion comes in closed form from the
// planar boom-arm-telescope chain (equal to the full chain's rows, see the tests).
// D_P: the passive rows for unit passive accelerations (at rest, without gravity). It
// depends on the pendulum's own angles only (rotator and sway).
template <class Scalar>
Eigen::Matrix<Scalar, kPassive, kPassive> passiveMassBlock(const CraneModel& m, const JointVector<Scalar>& q) {
  detail::PivotMotion<Scalar> still;
  still.omega = still.alpha = still.accel = Vector3<Scalar>::Zero();
  const JointVector<Scalar> zero7 = JointVector<Scalar>::Zero();
  const Vector3<Scalar> no_force = Vector3<Scalar>::Zero();
  Eigen::Matrix<Scalar, kPassive, kPassive> D;
  for (int k = 0; k < kPassive; ++k) {
    PassiveVector<Scalar> unit = PassiveVector<Scalar>::Zero();
    unit[k] = Scalar(1);
    D.col(k) = detail::pendulumRnea(m, still, q, zero7, Scalar(0), unit, no_force, false);
  }
  return D;
}

// Bias of the passive rows: their value at zero passive acceleration
// (D_M qdd_A + C_P qd + g_P - F_ext).
template <class Scalar>
PassiveVector<Scalar> passiveBias(const CraneModel& m, const JointVector<Scalar>& q, const JointVector<Scalar>& qd,
                                  const ActuatedVector<Scalar>& qdd_actuated,
                                  const Vector3<Scalar>& force_on_gripper = Vector3<Scalar>::Zero(),
                                  bool with_force = true) {
  const detail::PivotMotion<Scalar> base = detail::pivotMotion(m, q, qd, qdd_actuated, true);
  return detail::pendulumRnea(m, base, q, qd, qdd_actuated[kRotator], PassiveVector<Scalar>::Zero().eval(),
                              force_on_gripper, with_force);
}

// Solves D_P qdd_P = friction - bias in closed form (D_P is symmetric positive definite).
// Friction acts on the universal joint's relative rates (kinematics.hpp).
template <class Scalar>
PassiveVector<Scalar> solvePassive(const CraneModel& m, const Eigen::Matrix<Scalar, kPassive, kPassive>& D,
                                   const PassiveVector<Scalar>& bias, const JointVector<Scalar>& qd) {
  PassiveVector<Scalar> rhs;
  rhs[0] = -Scalar(m.passive[0].friction) * (qd[kSwayPitch] + qd[kBoom] + qd[kArm]) - bias[0];
  rhs[1] = -Scalar(m.passive[1].friction) * qd[kSwayRoll] - bias[1];
  const Scalar det = D(0, 0) * D(1, 1) - D(0, 1) * D(1, 0);
  PassiveVector<Scalar> qdd_p;
  qdd_p[0] = (D(1, 1) * rhs[0] - D(0, 1) * rhs[1]) / det;
  qdd_p[1] = (D(0, 0) * rhs[1] - D(1, 0) * rhs[0]) / det;
  return qdd_p;
}

// The pendulum's accelerations for given actuated accelerations: the passive rows of the
// equations of motion solved for qdd_P, with viscous friction on the universal joint's
// relative rates and an optional force on the gripper's COM (world frame, N).
// Only the pendulum subtree enters: its pivot's motion comes in closed form from the
// planar boom-arm-telescope chain (equal to the full chain's rows, see the tests).
template <class Scalar>
PassiveVector<Scalar> passiveAcceleration(const CraneModel& m, const JointVector<Scalar>& q,
                                          const JointVector<Scalar>& qd, const ActuatedVector<Scalar>& qdd_actuated,
                                          const Vector3<Scalar>& force_on_gripper = Vector3<Scalar>::Zero()) {
  return solvePassive<Scalar>(m, passiveMassBlock<Scalar>(m, q), passiveBias<Scalar>(m, q, qd, qdd_actuated, force_on_gripper),
                              qd);
}

// Where the gripper hangs at rest for the actuated joints of q (crane still): the passive
// angles with zero gravity torque, by Newton's method from hanging straight down.
PassiveVectorD passiveEquilibrium(const CraneModel& m, const ActuatedVectorD& q_actuated);

// Kinetic plus potential energy of all bodies, from body velocities (Jacobians) and COM
// heights: independent of the Newton-Euler recursion, for checks.
double mechanicalEnergy(const CraneModel& m, const JointVectorD& q, const JointVectorD& qd);

}  // namespace craneassist::crane
