#include "planning/cmaes.hpp"

#include <cmath>
#include <functional>
#include <stdexcept>
#include <vector>

#include <gtest/gtest.h>

namespace craneassist::planning {
namespace {

constexpr int kDim = 10;

Eigen::VectorXd shift() {
  Eigen::VectorXd c(kDim);
  for (int i = 0; i < kDim; ++i) c[i] = 1.0 + 0.3 * i * (i % 2 == 0 ? 1 : -1);
  return c;
}

// Hansen's ellipsoid with condition 1e6, minimum 0 at shift().
double ellipsoid(const Eigen::VectorXd& x) {
  const Eigen::VectorXd c = shift();
  double f = 0.0;
  for (int i = 0; i < kDim; ++i) f += std::pow(1e6, i / (kDim - 1.0)) * (x[i] - c[i]) * (x[i] - c[i]);
  return f;
}

// Minimum 0 at (1, ..., 1), through a curved valley.
double rosenbrock(const Eigen::VectorXd& x) {
  double f = 0.0;
  for (int i = 0; i + 1 < x.size(); ++i) {
    f += 100.0 * std::pow(x[i + 1] - x[i] * x[i], 2) + std::pow(1.0 - x[i], 2);
  }
  return f;
}

struct RunResult {
  double best_cost;
  Eigen::VectorXd best;
  int evaluations;
  CmaesStop stop;
};

RunResult minimise(const std::function<double(const Eigen::VectorXd&)>& f, const Eigen::VectorXd& start,
             const CmaesOptions& options, double target) {
  Cmaes es(start, options);
  int evaluations = 0;
  std::vector<double> costs(static_cast<std::size_t>(options.population));
  while (!es.converged() && es.bestCost() > target) {
    const std::vector<Eigen::VectorXd>& samples = es.ask();
    for (std::size_t k = 0; k < samples.size(); ++k) costs[k] = f(samples[k]);
    evaluations += options.population;
    es.tell(costs);
  }
  return {es.bestCost(), es.best(), evaluations, es.stopReason()};
}

CmaesOptions standardOptions(std::uint64_t seed) {
  CmaesOptions o;
  o.population = 10;  // Hansen's default for 10 dimensions: 4 + floor(3 ln 10)
  o.sigma = 0.5;
  o.seed = seed;
  o.max_iterations = 5000;
  return o;
}

TEST(Cmaes, MinimisesAShiftedIllConditionedEllipsoidIn10DWithinAFewThousandEvaluations) {
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    const RunResult run = minimise(ellipsoid, Eigen::VectorXd::Zero(kDim), standardOptions(seed), 1e-8);
    EXPECT_LE(run.best_cost, 1e-8) << "seed " << seed;
    EXPECT_LE(run.evaluations, 8000) << "seed " << seed;
    // f <= 1e-8 with unit weight on the first axis puts every coordinate within 1e-4.
    EXPECT_LT((run.best - shift()).cwiseAbs().maxCoeff(), 1e-4) << "seed " << seed;
  }
}

TEST(Cmaes, MinimisesRosenbrockIn10DWithinAFewThousandEvaluations) {
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    const RunResult run = minimise(rosenbrock, Eigen::VectorXd::Zero(kDim), standardOptions(seed), 1e-8);
    EXPECT_LE(run.best_cost, 1e-8) << "seed " << seed;
    EXPECT_LE(run.evaluations, 10000) << "seed " << seed;
    EXPECT_LT((run.best - Eigen::VectorXd::Ones(kDim)).cwiseAbs().maxCoeff(), 1e-3) << "seed " << seed;
  }
}

TEST(Cmaes, StopsByTolFunOnceTheCostsFlattenOut) {
  // Default options (population 50, sigma 1), a sphere: runs until the cost range of the
  // recent generations drops below tol_fun, well before max_iterations.
  CmaesOptions options;
  const RunResult run = minimise([](const Eigen::VectorXd& x) { return (x - shift()).squaredNorm(); },
                           Eigen::VectorXd::Zero(kDim), options, -1.0);
  EXPECT_EQ(run.stop, CmaesStop::kTolFun);
  EXPECT_LT(run.best_cost, 1e-8);
  EXPECT_LT(run.evaluations, 50 * 1000);
}

TEST(Cmaes, StopsAtMaxIterations) {
  CmaesOptions options = standardOptions(4);
  options.max_iterations = 7;
  Cmaes es(Eigen::VectorXd::Zero(kDim), options);
  std::vector<double> costs(10);
  while (!es.converged()) {
    const auto& samples = es.ask();
    for (std::size_t k = 0; k < samples.size(); ++k) costs[k] = rosenbrock(samples[k]);
    es.tell(costs);
  }
  EXPECT_EQ(es.iteration(), 7);
  EXPECT_EQ(es.stopReason(), CmaesStop::kMaxIterations);
}

TEST(Cmaes, SameSeedGivesTheIdenticalSequenceAndAnotherSeedADifferentOne) {
  const CmaesOptions options = standardOptions(42);
  CmaesOptions other = options;
  other.seed = 43;
  Cmaes a(Eigen::VectorXd::Zero(kDim), options), b(Eigen::VectorXd::Zero(kDim), options);
  Cmaes c(Eigen::VectorXd::Zero(kDim), other);
  std::vector<double> costs_a(10), costs_c(10);
  bool any_difference = false;
  for (int generation = 0; generation < 30; ++generation) {
    const std::vector<Eigen::VectorXd> samples_a = a.ask();
    const std::vector<Eigen::VectorXd>& samples_b = b.ask();
    const std::vector<Eigen::VectorXd>& samples_c = c.ask();
    for (std::size_t k = 0; k < samples_a.size(); ++k) {
      ASSERT_TRUE(samples_a[k] == samples_b[k]) << "generation " << generation << " sample " << k;
      if (samples_a[k] != samples_c[k]) any_difference = true;
      costs_a[k] = rosenbrock(samples_a[k]);
      costs_c[k] = rosenbrock(samples_c[k]);
    }
    a.tell(costs_a);
    b.tell(costs_a);
    c.tell(costs_c);
    ASSERT_TRUE(a.mean() == b.mean());
    ASSERT_EQ(a.sigma(), b.sigma());
  }
  EXPECT_TRUE(any_difference);
  EXPECT_TRUE(a.best() == b.best());
  EXPECT_NE(a.bestCost(), c.bestCost());
}

TEST(Cmaes, FirstGenerationIsDistributedAsNormalWithTheGivenMeanAndSigma) {
  // 20000 samples of N(m, sigma^2 I) in 3-D: sample mean within 4 standard errors
  // (4 * 0.5 / sqrt(20000) = 0.014), sample variances within 3 %, covariances small.
  CmaesOptions options;
  options.population = 20000;
  options.sigma = 0.5;
  const Eigen::Vector3d m(1.0, -2.0, 0.5);
  Cmaes es(m, options);
  const auto& samples = es.ask();
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& x : samples) mean += x;
  mean /= static_cast<double>(samples.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& x : samples) cov += (x - mean) * (x - mean).transpose();
  cov /= static_cast<double>(samples.size() - 1);
  EXPECT_LT((mean - m).cwiseAbs().maxCoeff(), 0.014);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(cov(i, i), 0.25, 0.03 * 0.25);
    for (int j = 0; j < i; ++j) EXPECT_LT(std::abs(cov(i, j)), 0.03 * 0.25);
  }
}

TEST(Cmaes, TreatsNanAsWorstAndTracksTheBestSampleTold) {
  CmaesOptions options = standardOptions(5);
  Cmaes es(Eigen::VectorXd::Zero(3), options);
  const std::vector<Eigen::VectorXd> samples = es.ask();
  std::vector<double> costs(10, std::nan(""));
  costs[6] = 2.0;
  costs[3] = 1.0;
  es.tell(costs);
  EXPECT_EQ(es.bestCost(), 1.0);
  EXPECT_TRUE(es.best() == samples[3]);
  EXPECT_TRUE(es.mean().allFinite());
  EXPECT_EQ(es.iteration(), 1);
}

TEST(Cmaes, RefusesTellWithoutAskAndWrongCostCounts) {
  Cmaes es(Eigen::VectorXd::Zero(3), standardOptions(1));
  EXPECT_THROW(es.tell(std::vector<double>(10, 0.0)), std::logic_error);
  es.ask();
  EXPECT_THROW(es.tell(std::vector<double>(9, 0.0)), std::invalid_argument);
  CmaesOptions bad = standardOptions(1);
  bad.population = 1;
  EXPECT_THROW(Cmaes(Eigen::VectorXd::Zero(3), bad), std::invalid_argument);
  EXPECT_THROW(Cmaes(Eigen::VectorXd(), standardOptions(1)), std::invalid_argument);
}

}  // namespace
}  // namespace craneassist::planning
