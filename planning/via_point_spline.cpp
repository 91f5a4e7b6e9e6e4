#include "planning/via_point_spline.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include <Eigen/Cholesky>

namespace craneassist::planning {

ViaPointBasis::ViaPointBasis(int n_via, int n_eval) : n_via_(n_via) {
  if (n_via < 0) throw std::invalid_argument("ViaPointBasis: n_via must be >= 0 (got " + std::to_string(n_via) + ")");
  // With at least one evaluation point per knot interval (both ends included) the sampled
  // accelerations determine the piecewise linear acceleration, so the prior is proper.
  if (n_eval < n_via + 2) {
    throw std::invalid_argument("ViaPointBasis: n_eval must be >= n_via + 2 = " + std::to_string(n_via + 2) +
                                " (got " + std::to_string(n_eval) + ")");
  }
  const int n_knots = n_via + 2;
  knot_s_.resize(n_knots);
  for (int i = 0; i < n_knots; ++i) knot_s_[i] = static_cast<double>(i) / (n_knots - 1);
  eval_s_.resize(n_eval);
  for (int k = 0; k < n_eval; ++k) eval_s_[k] = static_cast<double>(k) / (n_eval - 1);

  // Column c of each matrix: the clamped spline (zero end slopes) through the c-th unit
  // knot vector, sampled. Every joint of the helper spline carries the same scalar data.
  phi_.resize(n_eval, n_knots);
  dphi_.resize(n_eval, n_knots);
  ddphi_.resize(n_eval, n_knots);
  const std::vector<double> times(knot_s_.data(), knot_s_.data() + n_knots);
  for (int c = 0; c < n_knots; ++c) {
    std::vector<JointVector5> knots(n_knots, JointVector5::Zero());
    knots[c].setOnes();
    const CubicSpline unit = CubicSpline::interpolate(times, knots, JointVector5::Zero(), JointVector5::Zero());
    for (int k = 0; k < n_eval; ++k) {
      const SplineSample sample = unit.evaluate(eval_s_[k]);
      phi_(k, c) = sample.position[0];
      dphi_(k, c) = sample.velocity[0];
      ddphi_(k, c) = sample.acceleration[0];
    }
  }

  // Gaussian prior over w with precision P = Phi''^T Phi'' / n_eval. Conditioned on the
  // fixed ends, the interior via-points have precision P_vv and mean
  //   -P_vv^-1 (P_v0 start + P_vg goal) = start + lambda (goal - start),  lambda = -P_vv^-1 P_vg,
  // because constants have zero acceleration (P 1 = 0, so P_v0 = -P_vv 1 - P_vg).
  mean_fraction_.resize(n_via);
  prior_cholesky_.resize(n_via, n_via);
  if (n_via == 0) return;
  const Eigen::MatrixXd precision = ddphi_.transpose() * ddphi_ / static_cast<double>(n_eval);
  const Eigen::MatrixXd p_vv = precision.block(1, 1, n_via, n_via);
  const Eigen::LLT<Eigen::MatrixXd> llt(p_vv);
  if (llt.info() != Eigen::Success) throw std::invalid_argument("ViaPointBasis: the via-point prior is singular");
  mean_fraction_ = -llt.solve(precision.block(1, n_knots - 1, n_via, 1));
  const Eigen::MatrixXd covariance = llt.solve(Eigen::MatrixXd::Identity(n_via, n_via));
  const Eigen::MatrixXd symmetric = 0.5 * (covariance + covariance.transpose());
  prior_cholesky_ = symmetric.llt().matrixL();
}

std::vector<JointVector5> ViaPointBasis::minimumAccelerationVia(const JointVector5& start,
                                                                const JointVector5& goal) const {
  std::vector<JointVector5> via(static_cast<std::size_t>(n_via_));
  for (int i = 0; i < n_via_; ++i) via[static_cast<std::size_t>(i)] = start + mean_fraction_[i] * (goal - start);
  return via;
}

Eigen::MatrixXd ViaPointBasis::weights(const JointVector5& start, const std::vector<JointVector5>& via,
                                       const JointVector5& goal) const {
  if (via.size() != static_cast<std::size_t>(n_via_)) {
    throw std::invalid_argument("ViaPointBasis: via: expected " + std::to_string(n_via_) + " via-points, got " +
                                std::to_string(via.size()));
  }
  Eigen::MatrixXd w(n_via_ + 2, kDof);
  w.row(0) = start.transpose();
  for (int i = 0; i < n_via_; ++i) w.row(i + 1) = via[static_cast<std::size_t>(i)].transpose();
  w.row(n_via_ + 1) = goal.transpose();
  return w;
}

CubicSpline ViaPointBasis::toSpline(const JointVector5& start, const std::vector<JointVector5>& via,
                                    const JointVector5& goal, double duration) const {
  if (!(duration > 0.0) || !std::isfinite(duration)) {
    throw std::invalid_argument("ViaPointBasis::toSpline: duration must be finite and > 0 (got " +
                                std::to_string(duration) + ")");
  }
  if (via.size() != static_cast<std::size_t>(n_via_)) {
    throw std::invalid_argument("ViaPointBasis::toSpline: via: expected " + std::to_string(n_via_) +
                                " via-points, got " + std::to_string(via.size()));
  }
  const int n_knots = n_via_ + 2;
  std::vector<double> times(static_cast<std::size_t>(n_knots));
  std::vector<JointVector5> knots;
  knots.reserve(static_cast<std::size_t>(n_knots));
  for (int i = 0; i < n_knots; ++i) times[static_cast<std::size_t>(i)] = knot_s_[i] * duration;
  times.back() = duration;  // exact, whatever the rounding of 1.0 * duration
  knots.push_back(start);
  knots.insert(knots.end(), via.begin(), via.end());
  knots.push_back(goal);
  return CubicSpline::interpolate(times, knots, JointVector5::Zero(), JointVector5::Zero());
}

namespace {
void checkLimits(const JointVector5& limit, const char* name) {
  for (int j = 0; j < kDof; ++j) {
    if (!(limit[j] > 0.0)) {
      throw std::invalid_argument(std::string(name) + "[" + std::to_string(j) + "] must be > 0 (got " +
                                  std::to_string(limit[j]) + ")");
    }
  }
}
}  // namespace

double minimumDuration(const Eigen::MatrixXd& velocity_s, const Eigen::MatrixXd& acceleration_s,
                       const JointVector5& v_max, const JointVector5& a_max) {
  if (velocity_s.cols() != kDof || acceleration_s.cols() != kDof || velocity_s.rows() != acceleration_s.rows()) {
    throw std::invalid_argument("minimumDuration: velocity_s and acceleration_s must both be n_eval x " +
                                std::to_string(kDof));
  }
  checkLimits(v_max, "minimumDuration: v_max");
  checkLimits(a_max, "minimumDuration: a_max");
  double duration = 0.0;
  for (Eigen::Index k = 0; k < velocity_s.rows(); ++k) {
    for (int j = 0; j < kDof; ++j) {
      duration = std::max(duration, std::abs(velocity_s(k, j)) / v_max[j]);
      duration = std::max(duration, std::sqrt(std::abs(acceleration_s(k, j)) / a_max[j]));
    }
  }
  return duration;
}

double straightLineMinimumDuration(const JointVector5& a, const JointVector5& b, const JointVector5& v_max,
                                   const JointVector5& a_max) {
  checkLimits(v_max, "straightLineMinimumDuration: v_max");
  checkLimits(a_max, "straightLineMinimumDuration: a_max");
  // Limits on the normalised profile sigma (0 -> 1): the tightest joint wins.
  double v_sigma = std::numeric_limits<double>::infinity();
  double a_sigma = std::numeric_limits<double>::infinity();
  for (int j = 0; j < kDof; ++j) {
    const double distance = std::abs(b[j] - a[j]);
    if (distance == 0.0) continue;
    v_sigma = std::min(v_sigma, v_max[j] / distance);
    a_sigma = std::min(a_sigma, a_max[j] / distance);
  }
  if (!std::isfinite(a_sigma)) return 0.0;  // nothing moves
  // Accelerating at a_sigma to the midpoint reaches sqrt(a_sigma) (half the distance 1/2
  // takes v^2 / (2 a) = 1/2): if that is within v_sigma, the profile is a triangle.
  if (v_sigma * v_sigma >= a_sigma) return 2.0 / std::sqrt(a_sigma);
  return 1.0 / v_sigma + v_sigma / a_sigma;
}

}  // namespace craneassist::planning
