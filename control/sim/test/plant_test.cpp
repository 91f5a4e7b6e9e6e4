#include "control/sim/plant.hpp"

#include <cmath>

#include <gtest/gtest.h>

#include "control/crane/test/test_model.hpp"

#include "control/crane/actuator.hpp"
#include "control/crane/dynamics.hpp"
#include "control/crane/hydraulics.hpp"

namespace craneassist::sim {
namespace {

using namespace craneassist::crane;

using crane::test::defaultCrane;

JointVectorD restingPose(const CraneModel& m) {
  JointVectorD q = JointVectorD::Zero();
  q << 0.0, 0.6, -1.6, 0.5, 0.0, 0.0, 0.0;
  q.tail<kPassive>() = passiveEquilibrium(m, q.head<kActuated>());
  return q;
}

TEST(Plant, NeutralValvesHoldTheCraneAtRest) {
  const CraneModel& m = defaultCrane();
  Plant plant(m, restingPose(m));
  for (int k = 0; k < 50; ++k) {
    plant.commandValves(ActuatedVectorD::Zero());
    plant.advance(0.1);
  }
  EXPECT_NEAR(plant.time(), 5.0, 1e-9);
  EXPECT_LT((plant.q() - restingPose(m)).norm(), 1e-9);
  EXPECT_LT(plant.qd().norm(), 1e-9);
}

TEST(Plant, ValveCommandReachesTheJointAfterTheConfiguredLatency) {
  const CraneModel& m = defaultCrane();
  Plant plant(m, restingPose(m));
  ActuatedVectorD valves = ActuatedVectorD::Zero();
  valves[kSlew] = 1.0;
  plant.commandValves(valves);
  const double latency = m.plant.command_latency;
  plant.advance(latency - 2 * plant.step());
  EXPECT_EQ(plant.qd()[kSlew], 0.0);  // nothing moved before the dead time
  plant.advance(3.0);
  // Steady state: the plant's (mismatched) full-scale velocity.
  EXPECT_NEAR(plant.qd()[kSlew], m.actuators[kSlew].valve.full_velocity_positive * m.plant.valve_gain_scale, 1e-3);
}

TEST(Plant, ExtraDeadbandOfThePlantSwallowsCommandsAtTheNominalDeadbandEdge) {
  const CraneModel& m = defaultCrane();
  Plant plant(m, restingPose(m));
  ActuatedVectorD valves = ActuatedVectorD::Zero();
  valves[kTelescope] = m.actuators[kTelescope].valve.deadband + 0.5 * m.plant.extra_deadband;
  plant.commandValves(valves);
  plant.advance(2.0);
  EXPECT_EQ(plant.qd()[kTelescope], 0.0);
}

TEST(Plant, PumpSaturationScalesAllCylindersInProportion) {
  const CraneModel& m = defaultCrane();
  ASSERT_TRUE(m.plant.pump_saturation);
  Plant plant(m, restingPose(m));
  plant.commandValves(ActuatedVectorD::Constant(1.0));  // every function at full speed
  plant.advance(1.5);
  EXPECT_GT(plant.demandedFlow(), m.pump_max_flow);
  EXPECT_LE(plant.pumpFlow(), m.pump_max_flow * 1.02);
  // The same scale on every joint: velocity ratios equal the ratios of full-scale speeds.
  const double ratio_boom = plant.qd()[kBoom] / (m.actuators[kBoom].valve.full_velocity_positive * m.plant.valve_gain_scale);
  const double ratio_tele =
      plant.qd()[kTelescope] / (m.actuators[kTelescope].valve.full_velocity_positive * m.plant.valve_gain_scale);
  EXPECT_LT(ratio_boom, 0.9);
  EXPECT_NEAR(ratio_boom, ratio_tele, 0.03);
}

TEST(Plant, ForcePulseOnTheGripperMakesItSwingAndOnlyTheSway) {
  const CraneModel& m = defaultCrane();
  const JointVectorD q0 = restingPose(m);
  Plant plant(m, q0);
  plant.setForceOnGripper({300, 0, 0});
  plant.advance(0.3);
  plant.setForceOnGripper(Eigen::Vector3d::Zero());
  plant.advance(0.2);
  // A pull along +x swings the gripper outwards: sway_pitch goes negative.
  EXPECT_LT(plant.q()[kSwayPitch], -0.01);
  EXPECT_NEAR(plant.q()[kSwayRoll], 0.0, 1e-9);
  EXPECT_LT((plant.q().head<kActuated>() - q0.head<kActuated>()).norm(), 1e-12);
}

TEST(Plant, MeasurementNoiseHasTheConfiguredSpread) {
  const CraneModel& m = defaultCrane();
  Plant plant(m, restingPose(m), 42);
  double sum2 = 0;
  const int n = 4000;
  for (int k = 0; k < n; ++k) {
    const double e = plant.measure().q[kBoom] - plant.q()[kBoom];
    sum2 += e * e;
  }
  EXPECT_NEAR(std::sqrt(sum2 / n), m.plant.position_noise, 0.1 * m.plant.position_noise);
}

TEST(Plant, CylinderEndStopHoldsTheJointAtItsLimit) {
  const CraneModel& m = defaultCrane();
  Plant plant(m, restingPose(m));
  ActuatedVectorD valves = ActuatedVectorD::Zero();
  valves[kTelescope] = -1.0;  // retract to the end of the stroke (0.5 m at 0.5 m/s)
  plant.commandValves(valves);
  plant.advance(4.0);
  EXPECT_DOUBLE_EQ(plant.q()[kTelescope], m.limits[kTelescope].min);
  EXPECT_EQ(plant.qd()[kTelescope], 0.0);
}

}  // namespace
}  // namespace craneassist::sim
