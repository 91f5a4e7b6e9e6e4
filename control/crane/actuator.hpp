// The hydraulic actuator of each actuated joint: a second-order velocity model
//   qddd_A = omega^2 (u - qd_A) - 2 d omega qdd_A
// (u the commanded velocity), and the valve map between u and the normalised valve or
// joystick command c in [-1, 1] (deadband, saturation, direction-dependent gain).
#pragma once

#include "control/crane/parameters.hpp"
#include "control/crane/types.hpp"

namespace craneassist::crane {

template <class Scalar>
ActuatedVector<Scalar> actuatorJerk(const CraneModel& m, const ActuatedVector<Scalar>& u,
                                    const ActuatedVector<Scalar>& qd_actuated,
                                    const ActuatedVector<Scalar>& qdd_actuated, double omega_scale = 1.0,
                                    double damping_scale = 1.0) {
  ActuatedVector<Scalar> jerk;
  for (int i = 0; i < kActuated; ++i) {
    const double w = m.actuators[i].omega * omega_scale;
    const double d = m.actuators[i].damping * damping_scale;
    jerk[i] = Scalar(w * w) * (u[i] - qd_actuated[i]) - Scalar(2 * d * w) * qdd_actuated[i];
  }
  return jerk;
}

// Normalised command -> commanded velocity. |c| is clamped to 1 (saturation); inside the
// deadband the valve does not open. gain_scale scales both full-scale velocities and
// extra_deadband widens the deadband (both for the plant's deliberate mismatch).
double valveToVelocity(const ValveCurve& valve, double command, double gain_scale = 1.0,
                       double extra_deadband = 0.0);

// Commanded velocity -> normalised command: the inverse of valveToVelocity on its range.
// Velocities beyond the direction's full scale saturate at |c| = 1; u = 0 gives c = 0.
double velocityToValve(const ValveCurve& valve, double velocity);

}  // namespace craneassist::crane
