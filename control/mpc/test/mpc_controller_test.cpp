// The MPC in closed loop with its own model as the plant: sway damping, collision
// avoidance with the progress variable, the pump's flow limit, warm start and budget.
#include "control/mpc/mpc_controller.hpp"

#include <gtest/gtest.h>

#include "control/crane/dynamics.hpp"
#include "control/crane/hydraulics.hpp"
#include "control/crane/kinematics.hpp"
#include "control/mpc/test/mpc_test_support.hpp"

namespace craneassist::mpc {
namespace {

using namespace craneassist::crane;
using crane::test::defaultCrane;
using mpc::test::defaultConfig;
using mpc::test::fieldOf;

StateVectorD atRest(const JointVectorD& q) {
  StateVectorD x = StateVectorD::Zero();
  x.head<kJoints>() = q;
  return x;
}

// The smallest true clearance of any collision sphere to the scene.
double trueClearance(const CraneModel& m, const perception::Scene& scene, const JointVectorD& q) {
  const SphereSet<double> spheres = collisionSpheres(m, q);
  double best = 1e9;
  for (int link = 0; link < kLinks; ++link) {
    for (int j = 0; j < spheres.count[link]; ++j) {
      best = std::min(best, perception::distanceToScene(scene, spheres.center[link][j], 0).distance -
                                spheres.radius[link][j]);
    }
  }
  return best;
}

JointVectorD working() {
  JointVectorD q;
  q << 0.0, 0.5, -1.4, 0.6, 0.0, 0.0, 0.0;
  return q;
}

TEST(MpcController, HoldsStillWhenAlreadyAtRestOnTheReference) {
  MpcController mpc(defaultCrane(), defaultConfig());
  MpcInput in;
  in.x = atRest(working());
  in.reference.hold = working().head<kActuated>();
  const MpcSolution s = mpc.solve(in);
  ASSERT_TRUE(s.usable) << s.message;
  EXPECT_LT(s.u0.cwiseAbs().maxCoeff(), 1e-3);
  EXPECT_EQ(s.horizon.states.size(), static_cast<std::size_t>(defaultConfig().steps + 1));
}

TEST(MpcController, DampsASwingingGripperFarFasterThanJointFriction) {
  const CraneModel& m = defaultCrane();
  MpcController mpc(m, defaultConfig());
  StateVectorD x = atRest(working());
  x[kSwayPitch] = 0.15;
  x[kSwayRoll] = -0.10;
  StateVectorD free_x = x;
  MpcInput in;
  in.reference.hold = working().head<kActuated>();
  double settled_at = -1;
  for (int cycle = 0; cycle < 80; ++cycle) {
    in.x = x;
    const MpcSolution s = mpc.solve(in);
    ASSERT_TRUE(s.usable) << "cycle " << cycle << ": " << s.message;
    x = discreteStep(m, x, s.u0, 0.1);
    free_x = discreteStep(m, free_x, InputVectorD::Zero(), 0.1);
    const double sway = x.segment<kPassive>(kActuated).cwiseAbs().maxCoeff();
    if (sway > 0.02) settled_at = -1;
    else if (settled_at < 0) settled_at = 0.1 * (cycle + 1);
  }
  ASSERT_GT(settled_at, 0) << "never settled";
  EXPECT_LT(settled_at, 3.0);
  EXPECT_GT(free_x.segment<kPassive>(kActuated).cwiseAbs().maxCoeff(), 0.05) << "friction alone damps as fast";
}

TEST(MpcController, StopsOnTheReferenceInFrontOfABoxInsteadOfRunningIntoIt) {
  const CraneModel& m = defaultCrane();
  MpcController mpc(m, defaultConfig());
  const JointVectorD q0 = working();
  JointVectorD q1 = q0;
  q1[kSlew] = 1.0;
  // A wall across the slewing path of the gripper, half way.
  JointVectorD mid = q0;
  mid[kSlew] = 0.5;
  const Eigen::Vector3d p = tcpPosition(m, mid);
  perception::Scene scene;
  scene.ground_z = -5;
  const double yaw = 0.5;
  scene.boxes.push_back({Eigen::Vector3d(p.x(), p.y(), 2.0), Eigen::Vector3d(3.0, 0.4, 8.0), yaw, 0.0});
  MpcInput in;
  in.field = fieldOf(scene);
  std::vector<double> times = {0.0, 5.0};
  planning::CubicSpline::Coefficients c = planning::CubicSpline::Coefficients::Zero();
  c.col(0) = q0.head<kActuated>();
  c(kSlew, 2) = 3.0 * 1.0 / 25.0;
  c(kSlew, 3) = -2.0 * 1.0 / 125.0;
  in.reference.spline = std::make_shared<planning::CubicSpline>(planning::CubicSpline::fromPieces(times, {c}));
  StateVectorD x = atRest(q0);
  double tau = 0, last_rate = 1, min_clearance = 1e9, solve_ms_max = 0;
  for (int cycle = 0; cycle < 100; ++cycle) {
    in.x = x;
    in.tau = tau;
    const MpcSolution s = mpc.solve(in);
    ASSERT_TRUE(s.usable) << s.message;
    x = discreteStep(m, x, s.u0, 0.1);
    tau += 0.1 * s.progress_rate;
    last_rate = s.progress_rate;
    min_clearance = std::min(min_clearance, trueClearance(m, scene, x.head<kJoints>()));
    solve_ms_max = std::max(solve_ms_max, s.solve_ms);
  }
  EXPECT_GT(min_clearance, 0.0);
  EXPECT_LT(tau, 4.0) << "ran the whole reference through the wall";
  const auto& tm = mpc.evaluationTiming();
  std::printf("values %.1f ms in %d, derivatives %.1f ms in %d\n", tm.values_ms, tm.value_evaluations, tm.derivatives_ms, tm.derivative_evaluations);
  std::printf("closest approach %.3f m, tau %.2f s, solve max %.1f ms\n", min_clearance, tau, solve_ms_max);
  EXPECT_LT(last_rate, 0.1);
  EXPECT_LT(x.segment<kActuated>(kJoints).cwiseAbs().maxCoeff(), 0.02) << "not at rest";
}

TEST(MpcController, KeepsThePumpFlowWithinItsLimitWhenTheReferenceAsksForMore) {
  const CraneModel& m = defaultCrane();
  MpcController mpc(m, defaultConfig());
  const JointVectorD q0 = working();
  // Every joint to the far side at once in 2 s: far beyond the pump.
  ActuatedVectorD d(1.5, 0.6, 0.8, 1.2, 2.0);
  std::vector<double> times = {0.0, 2.0};
  planning::CubicSpline::Coefficients c = planning::CubicSpline::Coefficients::Zero();
  c.col(0) = q0.head<kActuated>();
  c.col(2) = 3.0 * d / 4.0;
  c.col(3) = -2.0 * d / 8.0;
  MpcInput in;
  in.reference.spline = std::make_shared<planning::CubicSpline>(planning::CubicSpline::fromPieces(times, {c}));
  StateVectorD x = atRest(q0);
  double tau = 0, worst = 0;
  for (int cycle = 0; cycle < 40; ++cycle) {
    in.x = x;
    in.tau = tau;
    const MpcSolution s = mpc.solve(in);
    ASSERT_TRUE(s.usable) << s.message;
    x = discreteStep(m, x, s.u0, 0.1);
    tau += 0.1 * s.progress_rate;
    worst = std::max(worst, pumpFlow<double>(m, x.head<kActuated>(), x.segment<kActuated>(kJoints)));
  }
  EXPECT_LT(worst, 1.03 * m.pump_max_flow);
  EXPECT_GT(worst, 0.8 * m.pump_max_flow) << "the test did not reach the limit";
}

TEST(MpcController, AnExhaustedBudgetStillGivesAUsableCommand) {
  MpcConfig c = defaultConfig();
  c.budget_ms = 0.01;
  MpcController mpc(defaultCrane(), c);
  MpcInput in;
  StateVectorD x = atRest(working());
  x[kSwayPitch] = 0.1;
  in.x = x;
  in.reference.hold = working().head<kActuated>();
  const MpcSolution s = mpc.solve(in);
  EXPECT_EQ(s.status, SolveStatus::kBudget);
  EXPECT_TRUE(s.usable);
  EXPECT_EQ(s.iterations, 0);
}

}  // namespace
}  // namespace craneassist::mpc
