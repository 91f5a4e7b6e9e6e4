#include "control/crane/dynamics.hpp"

#include <cmath>
#include <numbers>
#include <vector>

#include <gtest/gtest.h>
#include <unsupported/Eigen/AutoDiff>

#include "control/crane/discrete_dynamics.hpp"
#include "control/crane/test/test_model.hpp"

namespace craneassist::crane {
namespace {

using test::defaultCrane;

CraneModel frictionless() {
  CraneModel m = defaultCrane();
  for (auto& p : m.passive) p.friction = 0;
  return m;
}

JointVectorD workingPose() {
  JointVectorD q = JointVectorD::Zero();
  q[kSlew] = 0.4;
  q[kBoom] = 0.6;
  q[kArm] = -1.6;
  q[kTelescope] = 0.5;
  q[kRotator] = 0.2;
  return q;
}

TEST(Dynamics, MassMatrixEqualsTheHessianOfKineticEnergyFromBodyVelocities) {
  // Kinetic energy is quadratic in qd, so D_ij = T(e_i + e_j) - T(e_i) - T(e_j) exactly;
  // T comes from Jacobians and body inertias, independently of the Newton-Euler code.
  const CraneModel& m = defaultCrane();
  std::mt19937 rng(3);
  for (int trial = 0; trial < 20; ++trial) {
    const JointVectorD q = test::randomConfiguration(m, rng);
    const double potential = mechanicalEnergy(m, q, JointVectorD::Zero());
    const auto kinetic = [&](const JointVectorD& qd) { return mechanicalEnergy(m, q, qd) - potential; };
    const Eigen::Matrix<double, kJoints, kJoints> D = massMatrix(m, q);
    for (int i = 0; i < kJoints; ++i) {
      for (int j = 0; j < kJoints; ++j) {
        const JointVectorD ei = JointVectorD::Unit(i), ej = JointVectorD::Unit(j);
        const double expected = i == j ? 2 * kinetic(ei) : kinetic(ei + ej) - kinetic(ei) - kinetic(ej);
        EXPECT_NEAR(D(i, j), expected, 1e-8 * std::max(1.0, std::abs(expected))) << i << "," << j;
      }
    }
    using Solver = Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, kJoints, kJoints>>;
    EXPECT_GT(Solver(D).eigenvalues().minCoeff(), 0);
  }
}

TEST(Dynamics, GravityTorquesAreTheGradientOfPotentialEnergy) {
  const CraneModel& m = defaultCrane();
  std::mt19937 rng(5);
  const JointVectorD zero = JointVectorD::Zero();
  for (int trial = 0; trial < 20; ++trial) {
    const JointVectorD q = test::randomConfiguration(m, rng);
    const JointVectorD g = inverseDynamics<double>(m, q, zero, zero);
    for (int j = 0; j < kJoints; ++j) {
      const double h = 1e-6;
      const double dV = (mechanicalEnergy(m, q + h * JointVectorD::Unit(j), zero) -
                         mechanicalEnergy(m, q - h * JointVectorD::Unit(j), zero)) / (2 * h);
      EXPECT_NEAR(g[j], dV, 1e-5 * std::max(1.0, std::abs(dV))) << "joint " << j;
    }
  }
}

TEST(Dynamics, AutoDiffDerivativesOfPassiveAccelerationEqualFiniteDifferences) {
  const CraneModel& m = defaultCrane();
  using AD = Eigen::AutoDiffScalar<Eigen::Matrix<double, 19, 1>>;
  std::mt19937 rng(11);
  for (int trial = 0; trial < 20; ++trial) {
    const JointVectorD q = test::randomConfiguration(m, rng), qd = test::randomVelocity(rng);
    ActuatedVectorD qdd = test::randomVelocity(rng).head<kActuated>();
    JointVector<AD> qa, qda;
    ActuatedVector<AD> qdda;
    for (int i = 0; i < kJoints; ++i) {
      qa[i] = AD(q[i], 19, i);
      qda[i] = AD(qd[i], 19, kJoints + i);
    }
    for (int i = 0; i < kActuated; ++i) qdda[i] = AD(qdd[i], 19, 2 * kJoints + i);
    const PassiveVector<AD> acc = passiveAcceleration<AD>(m, qa, qda, qdda);
    Eigen::Matrix<double, 19, 1> x;
    x << q, qd, qdd;
    const auto f = [&](const Eigen::Matrix<double, 19, 1>& v) {
      return passiveAcceleration<double>(m, v.segment<7>(0), v.segment<7>(7), v.segment<5>(14));
    };
    for (int k = 0; k < 19; ++k) {
      const double h = 1e-6;
      const Eigen::Matrix<double, 19, 1> e = Eigen::Matrix<double, 19, 1>::Unit(k);
      const PassiveVectorD fd = (f(x + h * e) - f(x - h * e)) / (2 * h);
      for (int r = 0; r < kPassive; ++r) {
        const double ad = acc[r].derivatives()[k];
        EXPECT_NEAR(ad, fd[r], 1e-6 * std::max(1.0, std::abs(fd[r]))) << "row " << r << " var " << k;
      }
    }
  }
}

TEST(Dynamics, HangingGripperIsAtRestAtItsEquilibrium) {
  const CraneModel& m = defaultCrane();
  std::mt19937 rng(13);
  for (int trial = 0; trial < 20; ++trial) {
    JointVectorD q = test::randomConfiguration(m, rng);
    q.tail<kPassive>() = passiveEquilibrium(m, q.head<kActuated>());
    const PassiveVectorD acc = passiveAcceleration<double>(m, q, JointVectorD::Zero(), ActuatedVectorD::Zero());
    EXPECT_LT(acc.norm(), 1e-10);
  }
}

// Swing with the actuators held (u = 0, actuated joints still) and return q_P over time.
std::vector<PassiveVectorD> swing(const CraneModel& m, const JointVectorD& q0, double duration, double h) {
  StateVectorD x = StateVectorD::Zero();
  x.head<kJoints>() = q0;
  std::vector<PassiveVectorD> out;
  for (int k = 0; k * h < duration; ++k) {
    out.push_back(x.segment<kPassive>(kActuated));
    x = discreteStep(m, x, InputVectorD::Zero(), h);
  }
  return out;
}

double measuredPeriod(const std::vector<PassiveVectorD>& samples, int axis, double h) {
  // Linear interpolation of the upward zero crossings.
  std::vector<double> crossings;
  for (size_t k = 1; k < samples.size(); ++k) {
    const double a = samples[k - 1][axis], b = samples[k][axis];
    if (a < 0 && b >= 0) crossings.push_back((k - 1 + a / (a - b)) * h);
  }
  return (crossings.back() - crossings.front()) / (crossings.size() - 1);
}

// Compound pendulum about a horizontal axis through the universal joint: the bodies that
// swing about that axis, with their COM distances below the pivot (COMs on the link axis).
double linearisedPeriod(const CraneModel& m, bool pitch_axis) {
  struct Part { const RigidBody& body; double depth; double inertia; };
  const RigidBody& cross = m.bodies[kCrossBody];
  const RigidBody& link = m.bodies[kLinkBody];
  const RigidBody& grip = m.bodies[kGripperBody];
  std::vector<Part> parts = {
      {link, -link.com.z(), pitch_axis ? link.inertia.y() : link.inertia.x()},
      {grip, m.rotator_offset - grip.com.z(), pitch_axis ? grip.inertia.y() : grip.inertia.x()}};
  if (pitch_axis) parts.push_back({cross, -cross.com.z(), cross.inertia.y()});
  double inertia_pivot = 0, mgl = 0;
  for (const Part& p : parts) {
    inertia_pivot += p.inertia + p.body.mass * p.depth * p.depth;
    mgl += p.body.mass * m.gravity * p.depth;
  }
  return 2 * std::numbers::pi * std::sqrt(inertia_pivot / mgl);
}

TEST(Pendulum, SmallOscillationPeriodMatchesLinearisedModel) {
  // Gripper hanging at rest, crane still: a 2-degree release swings with the period
  // 2 pi sqrt(I_pivot / (m g l)) of the configured bodies, within 1 %, on each axis; the
  // default crane's is within 10 % of the paper's 2 s.
  const CraneModel m = frictionless();
  const double h = 0.002, amplitude = 2.0 * std::numbers::pi / 180;
  for (int axis : {0, 1}) {
    JointVectorD q = workingPose();
    q[kRotator] = 0;  // gripper axes aligned with the sway axes, as the formula assumes
    q[kActuated + axis] = amplitude;
    const auto samples = swing(m, q, 12.0, h);
    const double expected = linearisedPeriod(m, axis == 0);
    const double measured = measuredPeriod(samples, axis, h);
    EXPECT_NEAR(measured, expected, 0.01 * expected) << "axis " << axis;
    EXPECT_NEAR(measured, 2.0, 0.2) << "axis " << axis;
  }
}

TEST(Pendulum, FrictionlessSwingConservesMechanicalEnergyOverTwentySeconds) {
  const CraneModel m = frictionless();
  JointVectorD q = workingPose();
  const double rest_energy = mechanicalEnergy(m, q, JointVectorD::Zero());
  q[kSwayPitch] = 0.3;
  q[kSwayRoll] = -0.25;
  const double h = 0.002;
  StateVectorD x = StateVectorD::Zero();
  x.head<kJoints>() = q;
  const double e0 = mechanicalEnergy(m, q, JointVectorD::Zero());
  const double swing_energy = e0 - rest_energy;
  double worst = 0;
  for (int k = 0; k * h < 20.0; ++k) {
    x = discreteStep(m, x, InputVectorD::Zero(), h);
    const double e = mechanicalEnergy(m, x.head<kJoints>(), x.segment<kJoints>(kJoints));
    worst = std::max(worst, std::abs(e - e0));
  }
  EXPECT_LT(worst, 1e-3 * swing_energy) << "swing energy " << swing_energy << " J";
}

TEST(Pendulum, SlewingAccelerationSwingsTheGripperOutwardAgainstTheMotion) {
  // Starting a slew to the left (+z rotation) pushes the hanging gripper back (-y
  // sideways in the crane frame at slew 0) and outwards by the centrifugal effect.
  const CraneModel& m = defaultCrane();
  JointVectorD q = workingPose();
  q[kSlew] = 0;
  q.tail<kPassive>() = passiveEquilibrium(m, q.head<kActuated>());
  ActuatedVectorD qdd = ActuatedVectorD::Zero();
  qdd[kSlew] = 0.5;
  const PassiveVectorD acc = passiveAcceleration<double>(m, q, JointVectorD::Zero(), qdd);
  EXPECT_LT(acc[1], 0.0);  // sway_roll: towards -y, lagging behind the tip moving to +y
  JointVectorD qd = JointVectorD::Zero();
  qd[kSlew] = 0.5;
  const PassiveVectorD acc_spin = passiveAcceleration<double>(m, q, qd, ActuatedVectorD::Zero());
  EXPECT_LT(acc_spin[0], 0.0);  // sway_pitch < 0 swings the gripper outward (+x)
}

}  // namespace
}  // namespace craneassist::crane

namespace craneassist::crane {
namespace {

TEST(Dynamics, FastPendulumRowsAgreeWithTheFullChainNewtonEuler) {
  // passiveAcceleration uses only the pendulum subtree; the full 7-body recursion must see
  // exactly the friction torques (and the pull) in its passive rows for that acceleration.
  const CraneModel& m = test::defaultCrane();
  std::mt19937 rng(41);
  for (int trial = 0; trial < 50; ++trial) {
    const JointVectorD q = test::randomConfiguration(m, rng), qd = test::randomVelocity(rng);
    const ActuatedVectorD qdd_a = test::randomVelocity(rng).head<kActuated>();
    const Eigen::Vector3d pull(120.0 * trial - 3000, 40, -200);
    JointVectorD qdd;
    qdd << qdd_a, passiveAcceleration<double>(m, q, qd, qdd_a, pull);
    const JointVectorD tau = inverseDynamics<double>(m, q, qd, qdd, pull);
    EXPECT_NEAR(tau[kSwayPitch], -m.passive[0].friction * (qd[kSwayPitch] + qd[kBoom] + qd[kArm]), 1e-8);
    EXPECT_NEAR(tau[kSwayRoll], -m.passive[1].friction * qd[kSwayRoll], 1e-8);
  }
}

}  // namespace
}  // namespace craneassist::crane
