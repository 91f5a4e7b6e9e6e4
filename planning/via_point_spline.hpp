// VP-STO's trajectory parametrisation (Jankowski et al.): in normalised time s in [0, 1]
// the trajectory of every joint is the minimum-acceleration (clamped C2 cubic) spline
// through q_start, n_via equally spaced interior via-points and q_goal, with zero velocity
// at both ends. That spline is linear in its knot values, so at n_eval evaluation points
//   q(s_k) = Phi w,   dq/ds(s_k) = Phi' w,   d2q/ds2(s_k) = Phi'' w,
//   w = [q_start; via_1; ...; via_n; q_goal]   (one column of w per joint),
// with the same three matrices for every joint. For a duration T, time t = s T:
// velocity = Phi' w / T, acceleration = Phi'' w / T^2.
//
// Knots: s_i = i / (n_via + 1), i = 0 .. n_via + 1. Evaluation points: s_k = k / (n_eval - 1),
// k = 0 .. n_eval - 1 (both ends included).
#pragma once

#include <vector>

#include <Eigen/Core>

#include "planning/cubic_spline.hpp"

namespace craneassist::planning {

class ViaPointBasis {
 public:
  // n_via >= 0 interior via-points, n_eval >= 2 evaluation points; std::invalid_argument
  // otherwise.
  ViaPointBasis(int n_via, int n_eval);

  int viaCount() const { return n_via_; }
  int evaluationCount() const { return static_cast<int>(eval_s_.size()); }
  const Eigen::VectorXd& evaluationPoints() const { return eval_s_; }  // s_k
  const Eigen::VectorXd& knotPoints() const { return knot_s_; }        // s_i, n_via + 2

  const Eigen::MatrixXd& position() const { return phi_; }        // n_eval x (n_via + 2)
  const Eigen::MatrixXd& velocity() const { return dphi_; }       // d/ds
  const Eigen::MatrixXd& acceleration() const { return ddphi_; }  // d2/ds2

  // The interior via-points that minimise the sampled squared acceleration
  // |Phi'' w|^2 / n_eval for fixed start and goal: the mean of VP-STO's prior. They lie on
  // the straight joint-space segment from start to goal,
  //   via_i = start + lambda_i (goal - start),
  // with lambda_i close to the rest-to-rest minimum-acceleration profile 3 s^2 - 2 s^3.
  std::vector<JointVector5> minimumAccelerationVia(const JointVector5& start, const JointVector5& goal) const;
  // The lambda_i above (n_via).
  const Eigen::VectorXd& minimumAccelerationFractions() const { return mean_fraction_; }

  // Lower Cholesky factor L (S = L L^T) of the prior covariance of the interior via-points
  // given fixed start and goal, S = (P_vv)^-1 where P = Phi''^T Phi'' / n_eval and P_vv
  // is its block of interior via-points. Samples p = mu + L x with x whitened (one column
  // of x per joint). n_via x n_via (0 x 0 without via-points).
  Eigen::MatrixXd viaPriorCholesky() const { return prior_cholesky_; }

  // The time-domain spline for duration T (> 0): knots at s_i T, zero end velocities. At
  // t = s_k T it equals Phi w, Phi' w / T, Phi'' w / T^2. `via` must hold n_via points.
  CubicSpline toSpline(const JointVector5& start, const std::vector<JointVector5>& via, const JointVector5& goal,
                       double duration) const;

  // Knot matrix w ((n_via + 2) x kDof, one column per joint) from start, via-points, goal.
  Eigen::MatrixXd weights(const JointVector5& start, const std::vector<JointVector5>& via,
                          const JointVector5& goal) const;

 private:
  int n_via_;
  Eigen::VectorXd knot_s_;
  Eigen::VectorXd eval_s_;
  Eigen::MatrixXd phi_, dphi_, ddphi_;
  Eigen::VectorXd mean_fraction_;
  Eigen::MatrixXd prior_cholesky_;
};

// Smallest duration T such that |v| <= v_max and |a| <= a_max at every evaluation point
// for every joint, given the derivatives with respect to s (n_eval x kDof each) of a
// trajectory with zero boundary velocities (v = v_s / T, a = a_s / T^2):
//   T = max over points and joints of max(|v_s| / v_max, sqrt(|a_s| / a_max)).
// 0 for a trajectory that does not move. Limits must be > 0; std::invalid_argument on
// mismatched sizes or non-positive limits.
double minimumDuration(const Eigen::MatrixXd& velocity_s, const Eigen::MatrixXd& acceleration_s,
                       const JointVector5& v_max, const JointVector5& a_max);

// Time-optimal rest-to-rest duration of the straight joint-space move from a to b when all
// joints follow one normalised profile sigma(t) (q = a + (b - a) sigma, sigma: 0 -> 1)
// under per-joint |qd_j| <= v_max_j and |qdd_j| <= a_max_j: sigma is limited to
// V = min_j v_max_j / |b_j - a_j| and A = min_j a_max_j / |b_j - a_j|, and its optimum is
// bang-coast-bang: T = 2 sqrt(1 / A) if V^2 >= A (triangle, the cruise speed is never
// reached), else T = 1 / V + V / A (trapezoid). Joints that do not move do not constrain.
// No trajectory along that segment under those limits is faster: the analytic lower bound
// the planner's tests compare against.
double straightLineMinimumDuration(const JointVector5& a, const JointVector5& b, const JointVector5& v_max,
                                   const JointVector5& a_max);

}  // namespace craneassist::planning
