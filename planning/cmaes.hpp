// CMA-ES, the (mu/mu_w, lambda) evolution strategy with covariance matrix adaptation
// (Hansen, "The CMA Evolution Strategy: A Tutorial", 2016): weighted recombination of the
// best half, rank-one (evolution path) and rank-mu covariance updates, cumulative
// step-size adaptation (CSA). Ask/tell, so the caller evaluates (and may parallelise) the
// costs.
//
// Reproducible: a std::mt19937_64 seeded with `seed` (its output sequence is fixed by the
// standard) feeds our own uniform-to-normal transform (Box-Muller), not
// std::normal_distribution, whose algorithm differs between standard libraries. Ties in
// the ranking are broken by sample index. Same seed and same costs -> same samples.
//
// The search space is expected to be whitened by the caller (the initial covariance is
// the identity, the initial step size `sigma`).
#pragma once

#include <cstdint>
#include <random>
#include <vector>

#include <Eigen/Core>

namespace craneassist::planning {

struct CmaesOptions {
  int population = 50;  // lambda, >= 2 (Hansen's default for n dims: 4 + floor(3 ln n))
  double sigma = 1.0;   // initial step size, > 0
  std::uint64_t seed = 1;
  int max_iterations = 1000;
  // Converged when the best costs of the last 10 + ceil(30 n / lambda) generations and
  // all costs of the latest one lie within tol_fun of each other.
  double tol_fun = 1e-9;
};

enum class CmaesStop {
  kRunning,
  kMaxIterations,    // iteration() reached max_iterations
  kTolFun,           // cost range below tol_fun (see CmaesOptions)
  kTolX,             // step size times the largest axis below 1e-12 of the initial sigma
  kConditionNumber,  // covariance condition number above 1e14: numerically degenerate
};

class Cmaes {
 public:
  // `mean` is the initial distribution mean (dimension n >= 1). std::invalid_argument on
  // an empty or non-finite mean or out-of-range options.
  Cmaes(const Eigen::VectorXd& mean, const CmaesOptions& options);

  // Draws lambda new samples (overwriting the previous ones) and returns them; the
  // reference stays valid until the next ask().
  const std::vector<Eigen::VectorXd>& ask();
  // The costs of the samples of the latest ask(), in the same order; NaN counts as +inf.
  // std::logic_error without a preceding ask(), std::invalid_argument on a size mismatch.
  void tell(const std::vector<double>& costs);

  const Eigen::VectorXd& mean() const { return mean_; }
  double sigma() const { return sigma_; }
  const Eigen::VectorXd& best() const { return best_; }  // best sample told so far (mean before any)
  double bestCost() const { return best_cost_; }         // +inf before the first tell()
  int iteration() const { return iteration_; }           // completed tell() calls
  int population() const { return lambda_; }
  int dimension() const { return n_; }
  bool converged() const { return stop_ != CmaesStop::kRunning; }
  CmaesStop stopReason() const { return stop_; }
  const Eigen::MatrixXd& covariance() const { return covariance_; }

 private:
  double uniformOpen();  // in (0, 1)
  double standardNormal();
  void updateEigenDecomposition();
  void checkStop(const std::vector<double>& sorted_costs);

  int n_;
  int lambda_;
  int mu_;
  CmaesOptions options_;

  // Strategy constants (tutorial notation).
  Eigen::VectorXd weights_;  // mu positive recombination weights, sum 1
  double mu_eff_;
  double c_sigma_, d_sigma_, c_c_, c_1_, c_mu_;
  double chi_n_;  // E|N(0, I)|

  // State.
  Eigen::VectorXd mean_;
  double sigma_;
  Eigen::MatrixXd covariance_;
  Eigen::MatrixXd basis_;      // B: eigenvectors of C
  Eigen::VectorXd axis_;       // D: square roots of the eigenvalues of C
  Eigen::MatrixXd inv_sqrt_;   // C^-1/2 = B D^-1 B^T
  Eigen::VectorXd path_sigma_, path_c_;
  int eigen_iteration_ = 0;    // iteration of the last decomposition
  int iteration_ = 0;

  std::vector<Eigen::VectorXd> samples_;  // x_k = m + sigma B D z_k
  std::vector<Eigen::VectorXd> steps_;    // y_k = B D z_k
  std::vector<int> order_;
  bool asked_ = false;

  Eigen::VectorXd best_;
  double best_cost_;
  std::vector<double> best_history_;  // best cost of each generation
  CmaesStop stop_ = CmaesStop::kRunning;

  std::mt19937_64 rng_;
  bool has_spare_normal_ = false;
  double spare_normal_ = 0.0;
};

}  // namespace craneassist::planning
