// The collision-free sway-damping MPC: one solve of the OCP (ocp.hpp) per control cycle
// with Ipopt, warm started from the previous solution shifted by one step (primal and
// dual), stopped by a wall-clock budget from Ipopt's intermediate callback so that the
// multipliers survive for the next warm start.
//
// Not thread-safe: one controller per control loop. Ipopt's headers stay in the .cpp.
#pragma once

#include <array>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "control/crane/collision_spheres.hpp"
#include "control/crane/discrete_dynamics.hpp"
#include "control/crane/parameters.hpp"
#include "control/mpc/mpc_config.hpp"
#include "control/mpc/ocp.hpp"

namespace craneassist::mpc {

struct MpcInput {
  crane::StateVectorD x = crane::StateVectorD::Zero();  // measured q, qd; estimated qdd_A
  double tau = 0;             // progress on the reference, s
  Reference reference;
  std::shared_ptr<const perception::DistanceFieldSnapshot> field;  // null: no collision terms
  bool collision = true;
  bool progress = true;       // false: the reference is frozen at q_A,d(tau) (hold); reported rates are 0
  double track_scale = 1;     // multiplies the tracking weight for this solve (> 0)
};

enum class SolveStatus {
  kConverged,       // Ipopt's tolerance met
  kAcceptable,      // Ipopt's acceptable level met
  kBudget,          // stopped by the time budget; the last iterate is used
  kIterationLimit,  // max_iter reached; the last iterate is used
  kFailed,          // no usable iterate (numerical failure, non-finite values)
};
const char* toString(SolveStatus s);

// The horizon as the controller model predicts it from the measured state under the
// solution's inputs (a forward simulation, so it is dynamically consistent even when
// the solver stopped early), with points for drawing it.
struct Prediction {
  std::vector<crane::StateVectorD> states;   // N + 1
  std::vector<crane::InputVectorD> inputs;   // N
  std::vector<double> tau;                   // N + 1
  std::vector<double> progress_rate;         // N
  // Per stage: boom pivot, arm pivot, telescope tip, grapple centre (world, m).
  std::vector<std::array<Eigen::Vector3d, 4>> skeleton;
};

struct MpcSolution {
  SolveStatus status = SolveStatus::kFailed;
  bool usable = false;
  crane::InputVectorD u0 = crane::InputVectorD::Zero();  // commanded velocities for this cycle
  double progress_rate = 0;                              // taudot_0
  Prediction horizon;
  std::array<double, crane::kLinks> min_clearance{};     // over the predicted horizon, on the field (+inf without one)
  int iterations = 0;
  double solve_ms = 0;   // wall time of the whole solve() call
  // CPU time the calling thread got during solve(), and how often it was preempted
  // (involuntary context switches): solve_ms - cpu_ms is time the thread waited to run.
  double cpu_ms = 0;
  long preemptions = 0;
  double cost = 0;
  bool start_repaired = false;  // the warm start crossed an obstacle and was replaced by a braking one
  bool braked = false;          // the solution's horizon ran into contact: its braking version was used
  std::string message;   // Ipopt's return status in words
};

class MpcController {
 public:
  MpcController(const crane::CraneModel& model, const MpcConfig& config);
  ~MpcController();
  MpcController(const MpcController&) = delete;
  MpcController& operator=(const MpcController&) = delete;

  MpcSolution solve(const MpcInput& input);
  // Forget the previous solution: the next solve starts cold.
  void resetWarmStart();
  const MpcConfig& config() const { return config_; }
  const OcpEvaluator::Timing& evaluationTiming() const;

 private:
  struct Impl;
  MpcConfig config_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace craneassist::mpc
