#include "control/crane/discrete_dynamics.hpp"

#include <unsupported/Eigen/AutoDiff>

namespace craneassist::crane {

StateVectorD discreteStep(const CraneModel& m, const StateVectorD& x, const InputVectorD& u, double h) {
  return rk4Step<double>(m, x, u, h);
}

namespace {

constexpr int kVars = kStateSize + kInputSize;  // derivatives are taken w.r.t. [x; u]
using Sensitivity = Eigen::Matrix<double, kStateSize, kVars>;
using PassiveJacobian = Eigen::Matrix<double, kPassive, kStateSize>;

// qdd_P and its Jacobian w.r.t. the state, by forward-mode AutoDiff arranged around the
// structure of the passive rows  D_P(q) qdd_P = friction(qd) - D_M(q) qdd_A - h(q, qd):
//  - the bias is differentiated w.r.t. q and qd only (qdd_A held as values): without an
//    external force nothing depends on q[slew] itself (gravity is along the slewing
//    axis), leaving 6 + 7 = 13 directions, padded to 14 so that they vectorise in pairs;
//  - w.r.t. qdd_A the rows are linear: d qdd_P / d qdd_A = -D_P^-1 D_M, with D_M from
//    five unit-acceleration passes in plain doubles;
//  - D_P depends on the rotator and sway angles only: a 3-direction AutoDiff, scattered.
PassiveVectorD passiveWithJacobian(const CraneModel& m, const StateVectorD& x, PassiveJacobian& G) {
  constexpr int kDirections = 14;
  using Dir = Eigen::Matrix<double, kDirections, 1>;
  using AD = Eigen::AutoDiffScalar<Dir>;
  using AD3 = Eigen::AutoDiffScalar<Eigen::Vector3d>;
  // Direction of state index i (q[1..6] -> 0..5, qd[0..6] -> 6..12), or -1.
  const auto direction = [](int i) { return i >= 1 && i < 2 * kJoints ? i - 1 : -1; };
  const Dir zero = Dir::Zero();
  JointVector<AD> q, qd;
  ActuatedVector<AD> qdd;
  for (int i = 0; i < kJoints; ++i) {
    q[i] = i == kSlew ? AD(x[i], zero) : AD(x[i], kDirections, direction(i));
    qd[i] = AD(x[kJoints + i], kDirections, direction(kJoints + i));
  }
  for (int i = 0; i < kActuated; ++i) qdd[i] = AD(x[2 * kJoints + i], zero);
  const PassiveVector<AD> bias = passiveBias<AD>(m, q, qd, qdd, Vector3<AD>::Zero(), false);

  JointVector<AD3> q3;
  for (int i = 0; i < kJoints; ++i) q3[i] = AD3(x[i], Eigen::Vector3d::Zero());
  const int angle_index[3] = {kRotator, kSwayPitch, kSwayRoll};
  for (int k = 0; k < 3; ++k) q3[angle_index[k]].derivatives()[k] = 1;
  const Eigen::Matrix<AD3, kPassive, kPassive> D3 = passiveMassBlock<AD3>(m, q3);
  Eigen::Matrix<AD, kPassive, kPassive> D;
  Eigen::Matrix2d D_value;
  for (int r = 0; r < kPassive; ++r) {
    for (int c = 0; c < kPassive; ++c) {
      Dir d = zero;
      for (int k = 0; k < 3; ++k) d[direction(angle_index[k])] = D3(r, c).derivatives()[k];
      D(r, c) = AD(D3(r, c).value(), d);
      D_value(r, c) = D3(r, c).value();
    }
  }
  const PassiveVector<AD> acc = solvePassive<AD>(m, D, bias, qd);

  // D_M: the passive rows' response to unit actuated accelerations (no velocity, gravity).
  const JointVectorD q_value = x.head<kJoints>();
  const JointVectorD still = JointVectorD::Zero();
  Eigen::Matrix<double, kPassive, kActuated> D_M;
  for (int j = 0; j < kActuated; ++j) {
    const ActuatedVectorD unit = ActuatedVectorD::Unit(j);
    const auto pivot = detail::pivotMotion<double>(m, q_value, still, unit, false);
    D_M.col(j) = detail::pendulumRnea<double>(m, pivot, q_value, still, unit[kRotator], PassiveVectorD::Zero(),
                                              Eigen::Vector3d::Zero(), false);
  }
  G.setZero();
  PassiveVectorD value;
  for (int r = 0; r < kPassive; ++r) {
    value[r] = acc[r].value();
    for (int i = 0; i < 2 * kJoints; ++i) {
      if (direction(i) >= 0) G(r, i) = acc[r].derivatives()[direction(i)];
    }
  }
  G.rightCols<kActuated>() = -D_value.inverse() * D_M;
  return value;
}

// K = F S + dF/du: the state derivative's sensitivity for a stage whose state has the
// sensitivity S, written out for the structure of F (only the pendulum rows are dense).
Sensitivity stageSensitivity(const CraneModel& m, const PassiveJacobian& G, const Sensitivity& S) {
  Sensitivity K;
  K.middleRows<kJoints>(0) = S.middleRows<kJoints>(kJoints);                    // d q / dt = qd
  K.middleRows<kActuated>(kJoints) = S.middleRows<kActuated>(2 * kJoints);       // d qd_A / dt = qdd_A
  K.middleRows<kPassive>(kJoints + kActuated).noalias() = G * S;                 // d qd_P / dt = g(x)
  for (int i = 0; i < kActuated; ++i) {
    const double w = m.actuators[i].omega, d = m.actuators[i].damping;
    K.row(2 * kJoints + i) = -w * w * S.row(kJoints + i) - 2 * d * w * S.row(2 * kJoints + i);
    K(2 * kJoints + i, kStateSize + i) += w * w;
  }
  return K;
}

// The state derivative at x given qdd_P there.
StateVectorD derivativeWith(const CraneModel& m, const StateVectorD& x, const InputVectorD& u,
                            const PassiveVectorD& qdd_p) {
  StateVectorD dx;
  dx.segment<kJoints>(0) = x.segment<kJoints>(kJoints);
  dx.segment<kActuated>(kJoints) = x.segment<kActuated>(2 * kJoints);
  dx.segment<kPassive>(kJoints + kActuated) = qdd_p;
  dx.segment<kActuated>(2 * kJoints) = actuatorJerk<double>(m, u, x.segment<kActuated>(kJoints), x.segment<kActuated>(2 * kJoints));
  return dx;
}

}  // namespace

StepLinearisation linearisedStep(const CraneModel& m, const StateVectorD& x, const InputVectorD& u, double h) {
  // RK4 differentiated stage by stage (the chain rule through the four evaluations).
  Sensitivity I = Sensitivity::Zero();
  I.leftCols<kStateSize>().setIdentity();
  PassiveJacobian G;
  const double c[4] = {0.0, 0.5 * h, 0.5 * h, h};
  const double weight[4] = {h / 6, h / 3, h / 3, h / 6};
  StateVectorD k_prev = StateVectorD::Zero();
  Sensitivity K_prev = Sensitivity::Zero();
  StateVectorD x_next = x;
  Sensitivity S_next = I;
  for (int s = 0; s < 4; ++s) {
    const StateVectorD xs = x + c[s] * k_prev;
    const Sensitivity Ss = I + c[s] * K_prev;
    const PassiveVectorD qdd_p = passiveWithJacobian(m, xs, G);
    k_prev = derivativeWith(m, xs, u, qdd_p);
    K_prev = stageSensitivity(m, G, Ss);
    x_next += weight[s] * k_prev;
    S_next += weight[s] * K_prev;
  }
  StepLinearisation out;
  out.x_next = x_next;
  out.A = S_next.leftCols<kStateSize>();
  out.B = S_next.rightCols<kInputSize>();
  return out;
}

}  // namespace craneassist::crane
