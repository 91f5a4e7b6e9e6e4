// The optimal control problem of the collision-free sway-damping MPC (DESIGN.md, the
// paper's eq. 6) as a sparse NLP in the multiple-shooting form, with everything an
// interior-point solver asks for: bounds, objective and gradient, constraints and their
// sparse Jacobian, and a sparse Gauss-Newton Hessian. No solver types appear here
// (Ipopt lives in mpc_controller.cpp only).
//
// Decision vector w, stage-major: for k = 0..N-1 the block [x_k (19), tau_k, u_k (5),
// taudot_k], then [x_N, tau_N]. x_0 and tau_0 are fixed by equal bounds (the solver
// treats them as parameters).
// Constraints, k = 0..N-1: x_{k+1} - f(x_k, u_k) = 0 (RK4 over Ts, the controller model of
// control/crane/discrete_dynamics.hpp), tau_{k+1} - tau_k - Ts taudot_k = 0; and for
// k = 1..N the pump flow Q(q_A,k, qd_A,k) <= Q_max (|.| smoothed, pumpFlowSmooth).
// Bounds: joint positions and accelerations of the actuated joints (k >= 1, widened to the
// measured state where it lies outside, so the problem is always feasible), commanded
// velocities within the valve's range, 0 <= taudot <= taudot_max.
// Objective, stages k = 1..N on the state and k = 0..N-1 on the inputs:
//   w_track |q_A - q_A,d(tau)|^2 + w_damp |qd_P|^2 + w_vel |qd_A|^2 + w_accl |qdd_A|^2
//   + w_prog (taudot - 1)^2 + w_input |u - qd_A|^2 + sum_links B(sd_i(q)) [+ B_u(su_i(q))],
// B(s) = mu/2 (s - eps)^2 for s < eps, else 0: a quadratic barrier with margin eps, as the
// paper follows Gaertner et al. 2021. With mu = 10/eps its slope at
// contact, mu eps, is 10 whatever the margin. It is finite everywhere, so the NLP always
// has a solution, also from inside an obstacle.
// Where the field knows what has been seen (policy not_known_free) and mpc.json asks for
// it, sd_i reads the occupied field alone and su_i, the same soft-min on the distance to
// unobserved space, carries a barrier of its own: B_u(s) = mu_u/2 (s - eps_u)^2, with a
// smaller margin and a steeper slope (MpcConfig::unobserved).
// sd_i = min over link i's spheres of EDF(centre) - radius (the paper's conservative
// choice), taken as a soft-min (log-sum-exp with sharpness beta, never above the hard
// minimum and at most ln(n)/beta below it) so that the closest sphere can change without
// a kink; its gradient is the weighted sum of the spheres' field gradients through their
// point Jacobians.
// Hessian: Gauss-Newton on every least-squares term (exact for the quadratic terms, the
// reference's first derivative in the tracking term) plus mu grad(sd) grad(sd)^T for an
// active barrier; dynamics and pump-flow curvature are left out (no second derivatives
// at all: see the README for what was measured against the alternatives).
#pragma once

#include <array>
#include <memory>
#include <vector>

#include <Eigen/Core>

#include "control/crane/collision_spheres.hpp"
#include "control/crane/discrete_dynamics.hpp"
#include "control/crane/parameters.hpp"
#include "control/mpc/mpc_config.hpp"
#include "planning/cubic_spline.hpp"

namespace craneassist::perception {
class DistanceFieldSnapshot;
}

namespace craneassist::mpc {

inline constexpr int kNx = crane::kStateSize;  // 19
inline constexpr int kNu = crane::kInputSize;  // 5
inline constexpr int kTauOffset = kNx;         // tau_k within the stage block
inline constexpr int kInputOffset = kNx + 1;   // u_k within the stage block
inline constexpr int kRateOffset = kNx + 1 + kNu;  // taudot_k
inline constexpr int kStageSize = kNx + 1 + kNu + 1;  // 26

// What the MPC follows: the global plan's spline in its own time tau, or (no spline) a
// fixed hold configuration of the actuated joints.
struct Reference {
  std::shared_ptr<const planning::CubicSpline> spline;
  crane::ActuatedVectorD hold = crane::ActuatedVectorD::Zero();

  bool follows() const { return spline && !spline->empty(); }
  double duration() const { return follows() ? spline->duration() : 0.0; }
  // q_A,d(tau) and d q_A,d / d tau (zero past the end and for a hold).
  void evaluate(double tau, crane::ActuatedVectorD& position, crane::ActuatedVectorD& rate) const;
};

// One problem instance: everything that changes from cycle to cycle.
struct OcpData {
  crane::StateVectorD x_init = crane::StateVectorD::Zero();
  double tau_init = 0;
  Reference reference;
  std::shared_ptr<const perception::DistanceFieldSnapshot> field;  // null: no collision terms
  bool collision = true;
  double track_scale = 1;  // multiplies w_track for this instance (a hold that favours damping)
};

class OcpEvaluator {
 public:
  OcpEvaluator(const crane::CraneModel& model, const MpcConfig& config);

  int steps() const { return n_steps_; }
  int variables() const { return kStageSize * n_steps_ + kNx + 1; }
  int constraints() const { return (kNx + 1) * n_steps_ + n_steps_; }
  int jacobianNonZeros() const;
  int hessianNonZeros() const;
  static int stage(int k) { return kStageSize * k; }  // offset of x_k in w
  int dynamicsRow(int k) const { return (kNx + 1) * k; }
  int pumpRow(int k) const { return (kNx + 1) * n_steps_ + (k - 1); }  // k = 1..N

  void setData(const OcpData& data);
  const OcpData& data() const { return data_; }

  void bounds(double* w_lower, double* w_upper, double* g_lower, double* g_upper) const;
  double objective(const double* w);
  void gradient(const double* w, double* grad);
  void constraintValues(const double* w, double* g);
  void jacobianStructure(int* rows, int* cols) const;
  void jacobianValues(const double* w, double* values);
  void hessianStructure(int* rows, int* cols) const;
  void hessianValues(const double* w, double objective_factor, double* values);

  // Per-link signed distance of configuration q on the current field (+inf without one).
  std::array<double, crane::kLinks> linkDistances(const crane::JointVectorD& q) const;

  // Counters since construction (for the benchmark's account of where time goes).
  struct Timing {
    double values_ms = 0, derivatives_ms = 0;
    int value_evaluations = 0, derivative_evaluations = 0;
  };
  const Timing& timing() const { return timing_; }

 private:
  // The spheres that carry a link's soft-min distance: index, weight, field gradient.
  struct SphereWeights {
    int count = 0;
    std::array<int, crane::kMaxSpheresPerLink> index{};
    std::array<double, crane::kMaxSpheresPerLink> weight{};
    std::array<Eigen::Vector3d, crane::kMaxSpheresPerLink> gradient;
  };
  struct StageTerms {
    // Values.
    crane::StateVectorD x_next;                    // f(x_k, u_k), k < N
    double cost = 0;                               // state terms of stage k (k >= 1)
    double pump_flow = 0;                          // k >= 1
    crane::ActuatedVectorD error = crane::ActuatedVectorD::Zero();  // q_A - q_A,d(tau)
    crane::ActuatedVectorD reference_rate = crane::ActuatedVectorD::Zero();
    std::array<double, crane::kLinks> sd{};
    std::array<SphereWeights, crane::kLinks> weights;  // the soft-min's spheres and weights
    std::array<double, crane::kLinks> sd_unobserved{};  // the same on the unobserved field
    std::array<SphereWeights, crane::kLinks> weights_unobserved;
    // Derivatives.
    Eigen::Matrix<double, kNx, kNx> A;
    Eigen::Matrix<double, kNx, kNu> B;
    Eigen::Matrix<double, 1, 2 * crane::kActuated> pump_gradient;
    std::array<crane::JointVectorD, crane::kLinks> sd_gradient;  // d sd / d q, active links only
    std::array<crane::JointVectorD, crane::kLinks> sd_unobserved_gradient;  // likewise
  };
  // Whether this instance has the unobserved barrier of its own (and the paper's barrier
  // then reads the occupied field alone).
  bool unobservedTerm() const;
  // Which of the snapshot's fields a soft-min reads.
  enum class Source { kEffective, kOccupied, kUnobserved };
  // sd = soft-min over `link`'s spheres of field(centre) - radius, and its spheres' weights.
  double softMinDistance(const crane::SphereSet<double>& spheres, int link, Source source, SphereWeights& weights) const;
  crane::JointVectorD softMinGradient(const crane::JointVectorD& q, int link, const SphereWeights& weights) const;

  void evaluateValues(const double* w);
  void evaluateDerivatives(const double* w);
  bool sameAs(const double* w, const std::vector<double>& cached) const;

  const crane::CraneModel& model_;
  MpcConfig config_;
  int n_steps_;
  OcpData data_;
  std::vector<StageTerms> stages_;
  std::vector<std::pair<int, int>> dynamics_pattern_;  // (row in x_next, column in [x, u])
  std::vector<double> values_at_, derivatives_at_;  // w at which the caches hold
  bool values_valid_ = false, derivatives_valid_ = false;
  double rate_cost_ = 0;
  Timing timing_;
};

}  // namespace craneassist::mpc
