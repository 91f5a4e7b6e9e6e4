#include "control/crane/dynamics.hpp"

#include <unsupported/Eigen/AutoDiff>

namespace craneassist::crane {

Eigen::Matrix<double, kJoints, kJoints> massMatrix(const CraneModel& m, const JointVectorD& q) {
  Eigen::Matrix<double, kJoints, kJoints> D;
  const JointVectorD zero = JointVectorD::Zero();
  const JointVectorD qc = chainCoordinates(q);
  for (int j = 0; j < kJoints; ++j) {
    JointVectorD unit = zero;
    unit[j] = 1;
    const JointVectorD tau_c =
        detail::rneaChain(m, qc, zero, chainCoordinates(unit), false, Eigen::Vector3d::Zero().eval());
    D.col(j) = detail::toJointOrder(tau_c);
  }
  return D;
}

PassiveVectorD passiveEquilibrium(const CraneModel& m, const ActuatedVectorD& q_actuated) {
  using AD = Eigen::AutoDiffScalar<Eigen::Vector2d>;
  PassiveVectorD q_p = PassiveVectorD::Zero();
  for (int iter = 0; iter < 30; ++iter) {
    JointVector<AD> q;
    for (int i = 0; i < kActuated; ++i) q[i] = AD(q_actuated[i], Eigen::Vector2d::Zero());
    q[kSwayPitch] = AD(q_p[0], Eigen::Vector2d::UnitX());
    q[kSwayRoll] = AD(q_p[1], Eigen::Vector2d::UnitY());
    const JointVector<AD> zero = JointVector<AD>::Zero();
    const JointVector<AD> tau = inverseDynamics<AD>(m, q, zero, zero);
    const Eigen::Vector2d g(tau[kSwayPitch].value(), tau[kSwayRoll].value());
    Eigen::Matrix2d J;
    J.row(0) = tau[kSwayPitch].derivatives().transpose();
    J.row(1) = tau[kSwayRoll].derivatives().transpose();
    const Eigen::Vector2d step = J.fullPivLu().solve(g);
    q_p -= step;
    if (step.norm() < 1e-13) break;
  }
  return q_p;
}

double mechanicalEnergy(const CraneModel& m, const JointVectorD& q, const JointVectorD& qd) {
  const BodyFrames<double> f = bodyFrames(m, q);
  double energy = 0;
  for (int i = 0; i < kBodies; ++i) {
    const RigidBody& b = m.bodies[i];
    const Eigen::Matrix<double, 6, kJoints> J = pointJacobian(m, q, i, b.com);
    const Eigen::Vector3d v = J.topRows<3>() * qd;
    const Eigen::Vector3d w_body = f.rotation[i].transpose() * (J.bottomRows<3>() * qd);
    const double height = pointInWorld(f, i, b.com).z();
    energy += 0.5 * b.mass * v.squaredNorm() + 0.5 * w_body.dot(b.inertia.cwiseProduct(w_body)) +
              b.mass * m.gravity * height;
  }
  return energy;
}

}  // namespace craneassist::crane
