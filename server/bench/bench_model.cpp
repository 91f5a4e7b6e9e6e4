#include "server/bench/bench_model.hpp"

#include <random>

#include "control/crane/discrete_dynamics.hpp"
#include "control/crane/dynamics.hpp"
#include "control/crane/inverse_kinematics.hpp"
#include "control/crane/kinematics.hpp"

namespace craneassist::bench {

using namespace craneassist::crane;

Report benchModel(const CraneModel& m) {
  // A moving, swinging crane: every term of the dynamics is active.
  StateVectorD x = StateVectorD::Zero();
  x.head<kJoints>() << 0.3, 0.6, -1.6, 0.5, 0.1, 0.12, -0.08;
  x.segment<kJoints>(kJoints) << 0.2, 0.1, -0.15, 0.1, 0.3, 0.05, 0.02;
  x.tail<kActuated>() << 0.1, 0.05, -0.05, 0.1, 0.2;
  InputVectorD u;
  u << 0.3, 0.1, -0.2, 0.15, 0.5;

  Report report;
  const double step_ns = nanosecondsPerCall([&] { doNotOptimize(discreteStep(m, x, u, 0.1)); }, 20000);
  report.add("model_step_ns", step_ns, "one controller-model step of 0.1 s (RK4, 4 dynamics evaluations)");
  const double jac_ns = nanosecondsPerCall([&] { doNotOptimize(linearisedStep(m, x, u, 0.1)); }, 2000, 15);
  report.add("model_jacobian_ns", jac_ns, "the same step with d/dx (19x19) and d/du (19x5), AutoDiff");
  const JointVectorD q = x.head<kJoints>(), qd = x.segment<kJoints>(kJoints);
  const ActuatedVectorD qdd = x.tail<kActuated>();
  report.add("model_passive_acceleration_ns",
             nanosecondsPerCall([&] { doNotOptimize(passiveAcceleration<double>(m, q, qd, qdd)); }, 50000),
             "pendulum accelerations from the Newton-Euler passive rows");
  report.add("model_mass_matrix_ns", nanosecondsPerCall([&] { doNotOptimize(massMatrix(m, q)); }, 20000),
             "full 7x7 joint-space mass matrix");
  // IK over a ring of reachable poses.
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> angle(-3.0, 3.0), radius(4.0, 8.5), height(0.8, 4.0);
  std::vector<GripperPose> poses;
  for (int i = 0; i < 64; ++i) {
    const double a = angle(rng), r = radius(rng);
    poses.push_back({r * std::cos(a), r * std::sin(a), height(rng), angle(rng)});
  }
  std::size_t next = 0;
  report.add("model_ik_us",
             nanosecondsPerCall([&] { doNotOptimize(solveInverseKinematics(m, poses[next++ % poses.size()], q).ok); },
                                64, 5) / 1000.0,
             "inverse kinematics of a 4D gripper pose (hanging at rest)");
  return report;
}

}  // namespace craneassist::bench
