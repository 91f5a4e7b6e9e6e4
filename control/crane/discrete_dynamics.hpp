// The controller's model of the crane as a state-space system (DESIGN.md):
//   x = [q (7), qd (7), qdd_A (5)],  u = commanded actuated velocities (5)
//   d/dt q = qd,  d/dt qd = [qdd_A; qdd_P(q, qd, qdd_A)],  d/dt qdd_A = actuator jerk
// and its discretisation by classic Runge-Kutta 4 (fourth order, explicit, no tuning; at
// Ts = 0.1 s the fastest actuator pole (omega Ts = 1.2) stays well inside RK4's stability
// region, and the pendulum's 2 s period is sampled 20 times).
#pragma once

#include <Eigen/Core>

#include "control/crane/actuator.hpp"
#include "control/crane/dynamics.hpp"
#include "control/crane/parameters.hpp"

namespace craneassist::crane {

inline constexpr int kStateSize = 2 * kJoints + kActuated;  // 19
inline constexpr int kInputSize = kActuated;                // 5

template <class Scalar>
using StateVector = Eigen::Matrix<Scalar, kStateSize, 1>;
template <class Scalar>
using InputVector = Eigen::Matrix<Scalar, kInputSize, 1>;
using StateVectorD = StateVector<double>;
using InputVectorD = InputVector<double>;

// Scales of the actuator constants (1 for the controller's model; the plant uses its
// mismatch) and an external force on the gripper's COM.
struct ModelVariant {
  double omega_scale = 1;
  double damping_scale = 1;
};

template <class Scalar>
StateVector<Scalar> stateDerivative(const CraneModel& m, const StateVector<Scalar>& x, const InputVector<Scalar>& u,
                                    const Vector3<Scalar>& force_on_gripper = Vector3<Scalar>::Zero(),
                                    const ModelVariant& variant = {}) {
  const JointVector<Scalar> q = x.template segment<kJoints>(0);
  const JointVector<Scalar> qd = x.template segment<kJoints>(kJoints);
  const ActuatedVector<Scalar> qdd_a = x.template segment<kActuated>(2 * kJoints);
  StateVector<Scalar> dx;
  dx.template segment<kJoints>(0) = qd;
  dx.template segment<kActuated>(kJoints) = qdd_a;
  dx.template segment<kPassive>(kJoints + kActuated) = passiveAcceleration<Scalar>(m, q, qd, qdd_a, force_on_gripper);
  dx.template segment<kActuated>(2 * kJoints) =
      actuatorJerk<Scalar>(m, u, qd.template head<kActuated>(), qdd_a, variant.omega_scale, variant.damping_scale);
  return dx;
}

template <class Scalar>
StateVector<Scalar> rk4Step(const CraneModel& m, const StateVector<Scalar>& x, const InputVector<Scalar>& u, double h,
                            const Vector3<Scalar>& force_on_gripper = Vector3<Scalar>::Zero(),
                            const ModelVariant& variant = {}) {
  const Scalar hs(h), half(0.5 * h);
  const StateVector<Scalar> k1 = stateDerivative<Scalar>(m, x, u, force_on_gripper, variant);
  const StateVector<Scalar> k2 = stateDerivative<Scalar>(m, StateVector<Scalar>(x + half * k1), u, force_on_gripper, variant);
  const StateVector<Scalar> k3 = stateDerivative<Scalar>(m, StateVector<Scalar>(x + half * k2), u, force_on_gripper, variant);
  const StateVector<Scalar> k4 = stateDerivative<Scalar>(m, StateVector<Scalar>(x + hs * k3), u, force_on_gripper, variant);
  return x + Scalar(h / 6.0) * (k1 + Scalar(2) * k2 + Scalar(2) * k3 + k4);
}

// One controller-model step of length h and its Jacobians, by forward-mode AutoDiff with
// a fixed-size derivative vector over [x; u].
struct StepLinearisation {
  StateVectorD x_next;
  Eigen::Matrix<double, kStateSize, kStateSize> A;  // d x_next / d x
  Eigen::Matrix<double, kStateSize, kInputSize> B;  // d x_next / d u
};
StepLinearisation linearisedStep(const CraneModel& m, const StateVectorD& x, const InputVectorD& u, double h);

StateVectorD discreteStep(const CraneModel& m, const StateVectorD& x, const InputVectorD& u, double h);

}  // namespace craneassist::crane
