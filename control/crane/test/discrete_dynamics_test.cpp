#include "control/crane/discrete_dynamics.hpp"

#include <gtest/gtest.h>

#include "control/crane/test/test_model.hpp"

namespace craneassist::crane {
namespace {

using test::defaultCrane;

TEST(DiscreteDynamics, AutoDiffStepJacobiansEqualFiniteDifferencesOfTheDoubleStep) {
  const CraneModel& m = defaultCrane();
  std::mt19937 rng(31);
  for (int trial = 0; trial < 10; ++trial) {
    StateVectorD x;
    x << test::randomConfiguration(m, rng), test::randomVelocity(rng, 0.3),
        test::randomVelocity(rng, 0.3).head<kActuated>();
    const InputVectorD u = test::randomVelocity(rng, 0.3).head<kInputSize>();
    const StepLinearisation lin = linearisedStep(m, x, u, 0.1);
    EXPECT_LT((lin.x_next - discreteStep(m, x, u, 0.1)).norm(), 1e-12);
    const double h = 1e-6;
    for (int k = 0; k < kStateSize + kInputSize; ++k) {
      StateVectorD xp = x, xm = x;
      InputVectorD up = u, um = u;
      if (k < kStateSize) {
        xp[k] += h;
        xm[k] -= h;
      } else {
        up[k - kStateSize] += h;
        um[k - kStateSize] -= h;
      }
      const StateVectorD fd = (discreteStep(m, xp, up, 0.1) - discreteStep(m, xm, um, 0.1)) / (2 * h);
      const StateVectorD ad = k < kStateSize ? StateVectorD(lin.A.col(k)) : StateVectorD(lin.B.col(k - kStateSize));
      EXPECT_LE((ad - fd).norm(), 1e-6 * std::max(1.0, fd.norm())) << "variable " << k;
    }
  }
}

TEST(DiscreteDynamics, ActuatorStepResponseSettlesOnTheCommandedVelocity) {
  // Second-order velocity model: a constant command is reached with zero steady-state error.
  const CraneModel& m = defaultCrane();
  StateVectorD x = StateVectorD::Zero();
  x[kBoom] = 0.5;
  x[kArm] = -1.5;
  InputVectorD u = InputVectorD::Zero();
  u[kTelescope] = 0.2;
  for (int k = 0; k < 30; ++k) x = discreteStep(m, x, u, 0.1);
  EXPECT_NEAR(x[kJoints + kTelescope], 0.2, 1e-4);
  EXPECT_NEAR(x[2 * kJoints + kTelescope], 0.0, 1e-3);
}

}  // namespace
}  // namespace craneassist::crane
