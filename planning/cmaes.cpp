#include "planning/cmaes.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <numeric>
#include <stdexcept>
#include <string>


namespace craneassist::planning {

Cmaes::Cmaes(const Eigen::VectorXd& mean, const CmaesOptions& options)
    : n_(static_cast<int>(mean.size())), lambda_(options.population), options_(options), rng_(options.seed) {
  if (n_ < 1) throw std::invalid_argument("Cmaes: mean must have at least one dimension");
  if (!mean.allFinite()) throw std::invalid_argument("Cmaes: mean must be finite");
  if (lambda_ < 2) throw std::invalid_argument("Cmaes: population must be >= 2 (got " + std::to_string(lambda_) + ")");
  if (!(options.sigma > 0.0) || !std::isfinite(options.sigma)) {
    throw std::invalid_argument("Cmaes: sigma must be finite and > 0");
  }
  if (options.max_iterations < 1) throw std::invalid_argument("Cmaes: max_iterations must be >= 1");
  if (!(options.tol_fun >= 0.0)) throw std::invalid_argument("Cmaes: tol_fun must be >= 0");

  // Recombination: the best mu = lambda / 2 samples with weights ln((lambda + 1) / 2) - ln i.
  mu_ = lambda_ / 2;
  weights_.resize(mu_);
  for (int i = 0; i < mu_; ++i) weights_[i] = std::log((lambda_ + 1) / 2.0) - std::log(i + 1.0);
  weights_ /= weights_.sum();
  mu_eff_ = 1.0 / weights_.squaredNorm();

  const double n = n_;
  c_sigma_ = (mu_eff_ + 2.0) / (n + mu_eff_ + 5.0);
  d_sigma_ = 1.0 + 2.0 * std::max(0.0, std::sqrt((mu_eff_ - 1.0) / (n + 1.0)) - 1.0) + c_sigma_;
  c_c_ = (4.0 + mu_eff_ / n) / (n + 4.0 + 2.0 * mu_eff_ / n);
  c_1_ = 2.0 / ((n + 1.3) * (n + 1.3) + mu_eff_);
  c_mu_ = std::min(1.0 - c_1_, 2.0 * (mu_eff_ - 2.0 + 1.0 / mu_eff_) / ((n + 2.0) * (n + 2.0) + mu_eff_));
  chi_n_ = std::sqrt(n) * (1.0 - 1.0 / (4.0 * n) + 1.0 / (21.0 * n * n));

  mean_ = mean;
  sigma_ = options.sigma;
  covariance_ = Eigen::MatrixXd::Identity(n_, n_);
  basis_ = Eigen::MatrixXd::Identity(n_, n_);
  axis_ = Eigen::VectorXd::Ones(n_);
  inv_sqrt_ = Eigen::MatrixXd::Identity(n_, n_);
  path_sigma_ = Eigen::VectorXd::Zero(n_);
  path_c_ = Eigen::VectorXd::Zero(n_);

  samples_.assign(static_cast<std::size_t>(lambda_), Eigen::VectorXd::Zero(n_));
  steps_.assign(static_cast<std::size_t>(lambda_), Eigen::VectorXd::Zero(n_));
  order_.resize(static_cast<std::size_t>(lambda_));
  best_ = mean_;
  best_cost_ = std::numeric_limits<double>::infinity();
}

double Cmaes::uniformOpen() {
  // 53 random bits, offset by half a unit: strictly inside (0, 1).
  constexpr double kScale = 1.0 / 9007199254740992.0;  // 2^-53
  return (static_cast<double>(rng_() >> 11) + 0.5) * kScale;
}

double Cmaes::standardNormal() {
  // Box-Muller: two independent uniforms give two independent standard normals.
  if (has_spare_normal_) {
    has_spare_normal_ = false;
    return spare_normal_;
  }
  const double radius = std::sqrt(-2.0 * std::log(uniformOpen()));
  const double angle = 2.0 * std::numbers::pi * uniformOpen();
  spare_normal_ = radius * std::sin(angle);
  has_spare_normal_ = true;
  return radius * std::cos(angle);
}

const std::vector<Eigen::VectorXd>& Cmaes::ask() {
  Eigen::VectorXd z(n_);
  for (int k = 0; k < lambda_; ++k) {
    for (int i = 0; i < n_; ++i) z[i] = standardNormal();
    Eigen::VectorXd& y = steps_[static_cast<std::size_t>(k)];
    y.noalias() = basis_ * axis_.cwiseProduct(z);  // y ~ N(0, C)
    samples_[static_cast<std::size_t>(k)] = mean_ + sigma_ * y;
  }
  asked_ = true;
  return samples_;
}

void Cmaes::tell(const std::vector<double>& costs) {
  if (!asked_) throw std::logic_error("Cmaes::tell: no samples asked for since the last tell");
  if (costs.size() != static_cast<std::size_t>(lambda_)) {
    throw std::invalid_argument("Cmaes::tell: expected " + std::to_string(lambda_) + " costs, got " +
                                std::to_string(costs.size()));
  }
  asked_ = false;
  std::vector<double> cost(costs);
  for (double& c : cost) {
    if (std::isnan(c)) c = std::numeric_limits<double>::infinity();
  }
  std::iota(order_.begin(), order_.end(), 0);
  std::stable_sort(order_.begin(), order_.end(), [&](int a, int b) { return cost[a] < cost[b]; });
  const int first = order_.front();
  if (cost[first] < best_cost_) {
    best_cost_ = cost[first];
    best_ = samples_[static_cast<std::size_t>(first)];
  }

  // Mean: weighted recombination of the best mu steps (learning rate c_m = 1).
  Eigen::VectorXd y_w = Eigen::VectorXd::Zero(n_);
  for (int i = 0; i < mu_; ++i) y_w += weights_[i] * steps_[static_cast<std::size_t>(order_[i])];
  mean_ += sigma_ * y_w;
  ++iteration_;

  // Step-size path (in the whitened coordinates C^-1/2 y) and the covariance path; h_sigma
  // stalls the rank-one update while the step-size path is long (sigma still growing).
  path_sigma_ = (1.0 - c_sigma_) * path_sigma_ + std::sqrt(c_sigma_ * (2.0 - c_sigma_) * mu_eff_) * (inv_sqrt_ * y_w);
  const double path_norm = path_sigma_.norm();
  const double bias = std::sqrt(1.0 - std::pow(1.0 - c_sigma_, 2.0 * iteration_));
  const bool h_sigma = path_norm / bias < (1.4 + 2.0 / (n_ + 1.0)) * chi_n_;
  path_c_ = (1.0 - c_c_) * path_c_;
  if (h_sigma) path_c_ += std::sqrt(c_c_ * (2.0 - c_c_) * mu_eff_) * y_w;

  // Covariance: decay, rank-one update from the path, rank-mu update from the best steps.
  const double lost_variance = h_sigma ? 0.0 : c_1_ * c_c_ * (2.0 - c_c_);
  covariance_ *= 1.0 - c_1_ - c_mu_ + lost_variance;
  covariance_.noalias() += c_1_ * path_c_ * path_c_.transpose();
  for (int i = 0; i < mu_; ++i) {
    const Eigen::VectorXd& y = steps_[static_cast<std::size_t>(order_[i])];
    covariance_.noalias() += (c_mu_ * weights_[i]) * y * y.transpose();
  }

  // CSA: lengthen sigma when the path is longer than under random selection. The exponent
  // is capped at 1 (at most a factor e per generation) against blow-ups on flat costs.
  sigma_ *= std::exp(std::min(1.0, (c_sigma_ / d_sigma_) * (path_norm / chi_n_ - 1.0)));

  // The decomposition is O(n^3): renew it when enough has been learnt since the last one.
  const double gap = 1.0 / ((c_1_ + c_mu_) * n_ * 10.0);
  if (iteration_ - eigen_iteration_ >= std::max(1.0, gap)) updateEigenDecomposition();

  std::vector<double> sorted(cost.size());
  for (std::size_t k = 0; k < cost.size(); ++k) sorted[k] = cost[static_cast<std::size_t>(order_[k])];
  checkStop(sorted);
}

namespace {

// Cyclic Jacobi eigensolver for a symmetric matrix: rotates `a` in place towards diagonal
// (a <- J^T a J) and accumulates the rotations into `v` (v <- v J), so that v a v^T stays
// what it was and, on return, a is diagonal to round-off. Plain arithmetic only, hence
// bit-reproducible; started from a nearly diagonal matrix it converges quadratically,
// in about five sweeps at n = 30 (the last one only confirms).
void jacobiDiagonalise(Eigen::MatrixXd& a, Eigen::MatrixXd& v) {
  // An off-diagonal entry below this fraction of the geometric mean of its two diagonal
  // entries moves the eigenvalues by a relative amount of its square: negligible.
  constexpr double kNegligible = 1e-14;
  const Eigen::Index n = a.rows();
  for (int sweep = 0; sweep < 50; ++sweep) {
    bool rotated = false;
    for (Eigen::Index p = 0; p + 1 < n; ++p) {
      for (Eigen::Index q = p + 1; q < n; ++q) {
        const double apq = a(p, q);
        if (std::abs(apq) <= kNegligible * std::sqrt(std::abs(a(p, p) * a(q, q)))) continue;
        rotated = true;
        // tan of the angle that zeroes a(p, q): the smaller root of t^2 + 2 theta t - 1 = 0.
        const double theta = (a(q, q) - a(p, p)) / (2.0 * apq);
        const double t = (theta >= 0.0 ? 1.0 : -1.0) / (std::abs(theta) + std::sqrt(theta * theta + 1.0));
        const double c = 1.0 / std::sqrt(t * t + 1.0), s = t * c;
        // a <- J^T a J touches rows and columns p and q only; a stays symmetric, so the
        // columns are rotated and mirrored into the rows, and the 2 x 2 block is closed form.
        for (Eigen::Index k = 0; k < n; ++k) {
          if (k == p || k == q) continue;
          const double akp = a(k, p), akq = a(k, q);
          a(p, k) = a(k, p) = c * akp - s * akq;
          a(q, k) = a(k, q) = s * akp + c * akq;
        }
        a(p, p) -= t * apq;
        a(q, q) += t * apq;
        a(p, q) = a(q, p) = 0.0;
        for (Eigen::Index k = 0; k < n; ++k) {
          const double vkp = v(k, p), vkq = v(k, q);
          v(k, p) = c * vkp - s * vkq;
          v(k, q) = s * vkp + c * vkq;
        }
      }
    }
    if (!rotated) return;
  }
}

}  // namespace

void Cmaes::updateEigenDecomposition() {
  // C = B (B^T C B) B^T: in the previous eigenbasis C is nearly diagonal, so the Jacobi
  // sweeps start close to their answer; the new basis is B times their rotations.
  eigen_iteration_ = iteration_;
  covariance_ = 0.5 * (covariance_ + covariance_.transpose());
  Eigen::MatrixXd rotated = basis_.transpose() * covariance_ * basis_;
  rotated = 0.5 * (rotated + rotated.transpose());
  jacobiDiagonalise(rotated, basis_);
  const double floor = 1e-300;
  axis_ = rotated.diagonal().cwiseMax(floor).cwiseSqrt();
  inv_sqrt_ = basis_ * axis_.cwiseInverse().asDiagonal() * basis_.transpose();
}

void Cmaes::checkStop(const std::vector<double>& sorted_costs) {
  best_history_.push_back(sorted_costs.front());
  if (iteration_ >= options_.max_iterations) {
    stop_ = CmaesStop::kMaxIterations;
    return;
  }
  const std::size_t window = 10 + static_cast<std::size_t>(std::ceil(30.0 * n_ / lambda_));
  if (best_history_.size() >= window) {
    const auto recent = best_history_.end() - static_cast<std::ptrdiff_t>(window);
    const auto [lo, hi] = std::minmax_element(recent, best_history_.end());
    const double history_range = *hi - *lo;
    const double generation_range = sorted_costs.back() - sorted_costs.front();
    const bool finite = std::isfinite(history_range) && std::isfinite(generation_range);
    if (finite && std::max(history_range, generation_range) <= options_.tol_fun) {
      stop_ = CmaesStop::kTolFun;
      return;
    }
  }
  if (sigma_ * std::sqrt(covariance_.diagonal().maxCoeff()) < 1e-12 * options_.sigma) {
    stop_ = CmaesStop::kTolX;
    return;
  }
  const double max_axis = axis_.maxCoeff(), min_axis = axis_.minCoeff();
  if (max_axis * max_axis > 1e14 * min_axis * min_axis) stop_ = CmaesStop::kConditionNumber;
}

}  // namespace craneassist::planning
