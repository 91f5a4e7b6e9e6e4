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

// The pendulum's accelerations for given actuated accelerations: the passive rows of the
// equations of motion solved for qdd_P, with viscous friction on the universal joint's
// relative rates and an optional force on the gripper's COM (world frame, N).
template <class Scalar>
PassiveVector<Scalar> passiveAcceleration(const CraneModel& m, const JointVector<Scalar>& q,
                                          const JointVector<Scalar>& qd, const ActuatedVector<Scalar>& qdd_actuated,
                                          const Vector3<Scalar>& force_on_gripper = Vector3<Scalar>::Zero()) {
  JointVector<Scalar> qdd = JointVector<Scalar>::Zero();
  qdd.template head<kActuated>() = qdd_actuated;
  const JointVector<Scalar> qc = chainCoordinates(q);
  const JointVector<Scalar> qdc = chainCoordinates(qd);
  // Bias: the passive rows with zero passive acceleration (D_M qdd_A + C_P qd + g_P - F_ext).
  const JointVector<Scalar> bias =
      detail::rneaChain(m, qc, qdc, chainCoordinates(qdd), true, force_on_gripper, kCrossBody);
  // D_P: passive rows for unit passive accelerations, without velocity or gravity.
  Eigen::Matrix<Scalar, kPassive, kPassive> D;
  const Vector3<Scalar> no_force = Vector3<Scalar>::Zero();
  const JointVector<Scalar> zero = JointVector<Scalar>::Zero();
  for (int k = 0; k < kPassive; ++k) {
    JointVector<Scalar> unit = zero;
    unit[kCrossBody + k] = Scalar(1);
    const JointVector<Scalar> col = detail::rneaChain(m, qc, zero, unit, false, no_force, kCrossBody);
    D(0, k) = col[kCrossBody];
    D(1, k) = col[kLinkBody];
  }
  PassiveVector<Scalar> rhs;
  rhs[0] = -Scalar(m.passive[0].friction) * qdc[kCrossBody] - bias[kCrossBody];
  rhs[1] = -Scalar(m.passive[1].friction) * qdc[kLinkBody] - bias[kLinkBody];
  // 2x2 solve in closed form (D_P is symmetric positive definite).
  const Scalar det = D(0, 0) * D(1, 1) - D(0, 1) * D(1, 0);
  PassiveVector<Scalar> qdd_p;
  qdd_p[0] = (D(1, 1) * rhs[0] - D(0, 1) * rhs[1]) / det;
  qdd_p[1] = (D(0, 0) * rhs[1] - D(1, 0) * rhs[0]) / det;
  return qdd_p;
}

// Where the gripper hangs at rest for the actuated joints of q (crane still): the passive
// angles with zero gravity torque, by Newton's method from hanging straight down.
PassiveVectorD passiveEquilibrium(const CraneModel& m, const ActuatedVectorD& q_actuated);

// Kinetic plus potential energy of all bodies, from body velocities (Jacobians) and COM
// heights: independent of the Newton-Euler recursion, for checks.
double mechanicalEnergy(const CraneModel& m, const JointVectorD& q, const JointVectorD& qd);

}  // namespace craneassist::crane
