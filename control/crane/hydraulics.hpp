// Cylinder kinematics and the pump flow of DESIGN.md:
//   Q = sum_l A_l(sign(dd_l)) |dd_l|,  Q <= Q_max
// d_l(q_A) is the stroke (cylinder length, or rack/motor displacement) of joint l's
// actuator, dd_l its rate, A_l the effective area of the side that takes the pump's oil
// (piston side when extending, rod side when retracting).
#pragma once

#include <cmath>

#include "control/crane/parameters.hpp"
#include "control/crane/types.hpp"

namespace craneassist::crane {

// Stroke of joint l's actuator at joint value q_l (m; rad for motors).
template <class Scalar>
Scalar cylinderStroke(const CraneModel& m, int l, const Scalar& q_l) {
  using std::cos;
  using std::sin;
  using std::sqrt;
  const Cylinder& c = m.cylinders[l];
  if (c.kind == Cylinder::Kind::kLinear) return Scalar(c.ratio) * q_l;
  // Hinge: the rod pin turns with the child body about the pitch joint; both pins lie
  // in the crane's vertical plane, (x, z) of the parent body's frame.
  const double joint_x = l == kBoom ? m.boom_pivot.x() : m.boom_length;
  const double joint_z = l == kBoom ? m.boom_pivot.z() : 0.0;
  const Scalar co = cos(q_l), si = sin(q_l);
  const Scalar px = Scalar(joint_x) + co * c.rod_pin.x() - si * c.rod_pin.y() - Scalar(c.base_pin.x());
  const Scalar pz = Scalar(joint_z) + si * c.rod_pin.x() + co * c.rod_pin.y() - Scalar(c.base_pin.y());
  return sqrt(px * px + pz * pz);
}

// d d_l / d q_l: the diagonal cylinder Jacobian J_C (each actuator moves one joint).
template <class Scalar>
Scalar cylinderLever(const CraneModel& m, int l, const Scalar& q_l) {
  using std::cos;
  using std::sin;
  const Cylinder& c = m.cylinders[l];
  if (c.kind == Cylinder::Kind::kLinear) return Scalar(c.ratio);
  const double joint_x = l == kBoom ? m.boom_pivot.x() : m.boom_length;
  const double joint_z = l == kBoom ? m.boom_pivot.z() : 0.0;
  const Scalar co = cos(q_l), si = sin(q_l);
  const Scalar px = Scalar(joint_x) + co * c.rod_pin.x() - si * c.rod_pin.y() - Scalar(c.base_pin.x());
  const Scalar pz = Scalar(joint_z) + si * c.rod_pin.x() + co * c.rod_pin.y() - Scalar(c.base_pin.y());
  const Scalar dpx = -si * c.rod_pin.x() - co * c.rod_pin.y();
  const Scalar dpz = co * c.rod_pin.x() - si * c.rod_pin.y();
  return (px * dpx + pz * dpz) / cylinderStroke(m, l, q_l);
}

// Exact pump flow (m^3/s) for joint velocities qd_A at q_A.
template <class Scalar>
Scalar pumpFlow(const CraneModel& m, const ActuatedVector<Scalar>& q_actuated,
                const ActuatedVector<Scalar>& qd_actuated) {
  Scalar flow(0);
  for (int l = 0; l < kActuated; ++l) {
    const Scalar rate = cylinderLever(m, l, q_actuated[l]) * qd_actuated[l];
    const Cylinder& c = m.cylinders[l];
    const Scalar area = rate >= Scalar(0) ? Scalar(c.area_extend) : Scalar(-c.area_retract);
    flow = flow + area * rate;
  }
  return flow;
}

// Smooth pump flow for derivative-based optimisation: A+ max(x,0) + A- max(-x,0) written as
// (A+ + A-)/2 |x| + (A+ - A-)/2 x with |x| ~ sqrt(x^2 + eps^2) - eps. It never exceeds the
// exact flow and differs from it by at most (A+ + A-)/2 * eps per cylinder.
template <class Scalar>
Scalar pumpFlowSmooth(const CraneModel& m, const ActuatedVector<Scalar>& q_actuated,
                      const ActuatedVector<Scalar>& qd_actuated, double eps_rate = 1e-4) {
  using std::sqrt;
  Scalar flow(0);
  for (int l = 0; l < kActuated; ++l) {
    const Scalar rate = cylinderLever(m, l, q_actuated[l]) * qd_actuated[l];
    const Cylinder& c = m.cylinders[l];
    const Scalar abs_rate = sqrt(rate * rate + Scalar(eps_rate * eps_rate)) - Scalar(eps_rate);
    flow = flow + Scalar(0.5 * (c.area_extend + c.area_retract)) * abs_rate +
           Scalar(0.5 * (c.area_extend - c.area_retract)) * rate;
  }
  return flow;
}

}  // namespace craneassist::crane
