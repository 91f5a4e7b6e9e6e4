#include "control/crane/hydraulics.hpp"

#include <cmath>

#include <gtest/gtest.h>

#include "control/crane/actuator.hpp"
#include "control/crane/kinematics.hpp"
#include "control/crane/test/test_model.hpp"

namespace craneassist::crane {
namespace {

using test::defaultCrane;

ActuatedVectorD onlyJoint(int joint, double velocity) {
  ActuatedVectorD v = ActuatedVectorD::Zero();
  v[joint] = velocity;
  return v;
}

TEST(PumpFlow, TelescopeCylinderFlowIsItsAreaTimesSpeedInEachDirection) {
  const CraneModel& m = defaultCrane();
  const ActuatedVectorD q = ActuatedVectorD::Constant(0.3);
  const Cylinder& c = m.cylinders[kTelescope];
  EXPECT_NEAR(pumpFlow<double>(m, q, onlyJoint(kTelescope, 0.3)), c.area_extend * 0.3 * c.ratio, 1e-15);
  EXPECT_NEAR(pumpFlow<double>(m, q, onlyJoint(kTelescope, -0.3)), c.area_retract * 0.3 * c.ratio, 1e-15);
}

// The boom cylinder's length from its pins placed by forward kinematics (independent of
// the hydraulics code), differentiated numerically.
double boomCylinderLength(const CraneModel& m, double boom_angle) {
  JointVectorD q = JointVectorD::Zero();
  q[kBoom] = boom_angle;
  const BodyFrames<double> f = bodyFrames(m, q);
  const Cylinder& c = m.cylinders[kBoom];
  const Eigen::Vector3d rod = pointInWorld(f, kBoomBody, Eigen::Vector3d(c.rod_pin.x(), 0, c.rod_pin.y()));
  const Eigen::Vector3d base(c.base_pin.x(), 0, c.base_pin.y());
  return (rod - base).norm();
}

TEST(PumpFlow, BoomCylinderFlowIsItsAreaTimesPinSeparationRate) {
  const CraneModel& m = defaultCrane();
  const Cylinder& c = m.cylinders[kBoom];
  for (double angle : {-0.2, 0.3, 0.9, 1.3}) {
    const double h = 1e-6;
    const double rate_per_rad = (boomCylinderLength(m, angle + h) - boomCylinderLength(m, angle - h)) / (2 * h);
    EXPECT_NEAR(cylinderStroke(m, kBoom, angle), boomCylinderLength(m, angle), 1e-12);
    ActuatedVectorD q = ActuatedVectorD::Zero();
    q[kBoom] = angle;
    const double speed = 0.2;
    // Raising the boom extends the cylinder: the piston side takes the flow.
    EXPECT_GT(rate_per_rad, 0);
    EXPECT_NEAR(pumpFlow<double>(m, q, onlyJoint(kBoom, speed)), c.area_extend * rate_per_rad * speed, 1e-9);
    EXPECT_NEAR(pumpFlow<double>(m, q, onlyJoint(kBoom, -speed)), c.area_retract * rate_per_rad * speed, 1e-9);
  }
}

TEST(PumpFlow, SmoothFlowNeverExceedsExactFlowAndStaysWithinItsBound) {
  const CraneModel& m = defaultCrane();
  std::mt19937 rng(17);
  const double eps = 1e-4;
  double area_sum = 0;
  for (const Cylinder& c : m.cylinders) area_sum += 0.5 * (c.area_extend + c.area_retract);
  for (int trial = 0; trial < 200; ++trial) {
    const ActuatedVectorD q = test::randomConfiguration(m, rng).head<kActuated>();
    const ActuatedVectorD qd = test::randomVelocity(rng, 0.3).head<kActuated>();
    const double exact = pumpFlow<double>(m, q, qd), smooth = pumpFlowSmooth<double>(m, q, qd, eps);
    EXPECT_LE(smooth, exact + 1e-15);
    EXPECT_GE(smooth, exact - area_sum * eps - 1e-15);
  }
}

TEST(ValveMap, DeadbandSaturationAndDirectionDependentGain) {
  const ValveCurve& v = defaultCrane().actuators[kBoom].valve;
  EXPECT_EQ(valveToVelocity(v, 0.5 * v.deadband), 0.0);
  EXPECT_EQ(valveToVelocity(v, -0.5 * v.deadband), 0.0);
  EXPECT_DOUBLE_EQ(valveToVelocity(v, 1.0), v.full_velocity_positive);
  EXPECT_DOUBLE_EQ(valveToVelocity(v, -1.0), -v.full_velocity_negative);
  EXPECT_DOUBLE_EQ(valveToVelocity(v, 3.0), v.full_velocity_positive);  // saturates
  EXPECT_EQ(velocityToValve(v, 0.0), 0.0);
  EXPECT_DOUBLE_EQ(velocityToValve(v, 10.0), 1.0);
  EXPECT_DOUBLE_EQ(velocityToValve(v, -10.0), -1.0);
}

TEST(ValveMap, VelocityToCommandInvertsCommandToVelocityOnItsRange) {
  const CraneModel& m = defaultCrane();
  for (const Actuator& a : m.actuators) {
    double previous = -1e9;
    for (int k = -100; k <= 100; ++k) {
      const double u = k / 100.0 * (k > 0 ? a.valve.full_velocity_positive : a.valve.full_velocity_negative);
      const double c = velocityToValve(a.valve, u);
      EXPECT_NEAR(valveToVelocity(a.valve, c), u, 1e-12);
      EXPECT_GT(c, previous);  // strictly monotone
      previous = c;
    }
  }
}

}  // namespace
}  // namespace craneassist::crane
