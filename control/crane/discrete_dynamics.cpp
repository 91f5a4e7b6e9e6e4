#include "control/crane/discrete_dynamics.hpp"

#include <unsupported/Eigen/AutoDiff>

namespace craneassist::crane {

StateVectorD discreteStep(const CraneModel& m, const StateVectorD& x, const InputVectorD& u, double h) {
  return rk4Step<double>(m, x, u, h);
}

StepLinearisation linearisedStep(const CraneModel& m, const StateVectorD& x, const InputVectorD& u, double h) {
  using Derivatives = Eigen::Matrix<double, kStateSize + kInputSize, 1>;
  using AD = Eigen::AutoDiffScalar<Derivatives>;
  StateVector<AD> xa;
  InputVector<AD> ua;
  for (int i = 0; i < kStateSize; ++i) xa[i] = AD(x[i], kStateSize + kInputSize, i);
  for (int i = 0; i < kInputSize; ++i) ua[i] = AD(u[i], kStateSize + kInputSize, kStateSize + i);
  const StateVector<AD> next = rk4Step<AD>(m, xa, ua, h);
  StepLinearisation out;
  for (int i = 0; i < kStateSize; ++i) {
    out.x_next[i] = next[i].value();
    out.A.row(i) = next[i].derivatives().head<kStateSize>().transpose();
    out.B.row(i) = next[i].derivatives().tail<kInputSize>().transpose();
  }
  return out;
}

}  // namespace craneassist::crane
