#include "planning/via_point_spline.hpp"

#include <cmath>
#include <vector>

#include <gtest/gtest.h>

namespace craneassist::planning {
namespace {

// The rest-to-rest minimum-acceleration profile: the only cubics with zero end slopes are
// alpha + beta (3 s^2 - 2 s^3), so the basis must reproduce it exactly.
double smoothstep(double s) { return 3 * s * s - 2 * s * s * s; }
double smoothstepSlope(double s) { return 6 * s - 6 * s * s; }
double smoothstepCurvature(double s) { return 6 - 12 * s; }

JointVector5 startPose() { return (JointVector5() << 0.2, 0.6, -1.6, 0.5, 0.0).finished(); }
JointVector5 goalPose() { return (JointVector5() << 1.4, 0.3, -0.9, 2.1, -0.7).finished(); }

// Via-points start + f(s_i) (goal - start) at the basis' interior knots.
std::vector<JointVector5> viaAlong(const ViaPointBasis& basis, double (*f)(double)) {
  std::vector<JointVector5> via;
  for (int i = 1; i <= basis.viaCount(); ++i) {
    via.push_back(startPose() + f(basis.knotPoints()[i]) * (goalPose() - startPose()));
  }
  return via;
}

TEST(ViaPointBasis, EveryRowSumsToOneSoConstantViaPointsGiveAConstantTrajectory) {
  const ViaPointBasis basis(6, 101);
  const Eigen::VectorXd ones = Eigen::VectorXd::Ones(8);
  EXPECT_LT((basis.position() * ones - Eigen::VectorXd::Ones(101)).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((basis.velocity() * ones).cwiseAbs().maxCoeff(), 1e-11);
  EXPECT_LT((basis.acceleration() * ones).cwiseAbs().maxCoeff(), 1e-10);
}

TEST(ViaPointBasis, InterpolatesTheKnotsAndStartsAndEndsAtRest) {
  // 6 via-points, knots at i / 7; with 71 evaluation points every knot is sampled (k = 10 i).
  const ViaPointBasis basis(6, 71);
  for (int i = 0; i < 8; ++i) {
    const Eigen::RowVectorXd row = basis.position().row(10 * i);
    EXPECT_LT((row - Eigen::RowVectorXd::Unit(8, i)).cwiseAbs().maxCoeff(), 1e-12) << "knot " << i;
  }
  EXPECT_LT(basis.velocity().row(0).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT(basis.velocity().row(70).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_DOUBLE_EQ(basis.evaluationPoints()[0], 0.0);
  EXPECT_DOUBLE_EQ(basis.evaluationPoints()[70], 1.0);
}

TEST(ViaPointBasis, ReproducesTheRestToRestCubicExactly) {
  const ViaPointBasis basis(5, 61);
  const Eigen::MatrixXd w = basis.weights(startPose(), viaAlong(basis, smoothstep), goalPose());
  const Eigen::MatrixXd q = basis.position() * w, dq = basis.velocity() * w, ddq = basis.acceleration() * w;
  const JointVector5 d = goalPose() - startPose();
  for (int k = 0; k < 61; ++k) {
    const double s = basis.evaluationPoints()[k];
    for (int j = 0; j < kDof; ++j) {
      EXPECT_NEAR(q(k, j), startPose()[j] + smoothstep(s) * d[j], 1e-12);
      EXPECT_NEAR(dq(k, j), smoothstepSlope(s) * d[j], 1e-11);
      EXPECT_NEAR(ddq(k, j), smoothstepCurvature(s) * d[j], 1e-10);
    }
  }
}

TEST(ViaPointBasis, LinearViaPointsKeepEverySampleOnTheStraightSegment) {
  // Via-points linearly interpolated between start and goal: since every joint uses the
  // same weights and the rows sum to one, q(s) = start + sigma(s) (goal - start) exactly,
  // a straight joint-space line, with sigma from 0 to 1 and no overshoot.
  const ViaPointBasis basis(6, 201);
  const Eigen::MatrixXd q =
      basis.position() * basis.weights(startPose(), viaAlong(basis, [](double s) { return s; }), goalPose());
  const JointVector5 d = goalPose() - startPose();
  double previous_sigma = -1.0;
  for (int k = 0; k < 201; ++k) {
    const JointVector5 offset = q.row(k).transpose() - startPose();
    const double sigma = offset.dot(d) / d.squaredNorm();
    EXPECT_LT((offset - sigma * d).norm(), 1e-12) << "sample " << k;
    EXPECT_GE(sigma, -1e-12);
    EXPECT_LE(sigma, 1.0 + 1e-12);
    EXPECT_GE(sigma, previous_sigma - 1e-12) << "monotone along the segment";
    previous_sigma = sigma;
  }
  EXPECT_NEAR(previous_sigma, 1.0, 1e-12);
}

TEST(ViaPointBasis, VelocityAndAccelerationMatricesEqualFiniteDifferencesOfPosition) {
  // Central differences on a fine grid: velocity to O(ds^2), the second difference exact
  // to round-off inside a knot interval (the fourth derivative vanishes). The third
  // derivative of a cubic spline jumps at its knots, so a second difference centred on a
  // knot is off by ds / 6 times that jump; those rows (every 200th: knots at i / 7) get
  // a correspondingly looser bound.
  const int n_eval = 1401;
  const ViaPointBasis basis(6, n_eval);
  const double ds = 1.0 / (n_eval - 1);
  const Eigen::MatrixXd& p = basis.position();
  const Eigen::MatrixXd& v = basis.velocity();
  const Eigen::MatrixXd& a = basis.acceleration();
  const double v_scale = v.cwiseAbs().maxCoeff(), a_scale = a.cwiseAbs().maxCoeff();
  for (int k = 1; k + 1 < n_eval; ++k) {
    const bool at_knot = k % 200 == 0;
    const Eigen::RowVectorXd fd_v = (p.row(k + 1) - p.row(k - 1)) / (2 * ds);
    const Eigen::RowVectorXd fd_a = (p.row(k + 1) - 2 * p.row(k) + p.row(k - 1)) / (ds * ds);
    EXPECT_LT((fd_v - v.row(k)).cwiseAbs().maxCoeff(), 1e-4 * v_scale) << "row " << k;
    EXPECT_LT((fd_a - a.row(k)).cwiseAbs().maxCoeff(), (at_knot ? 5e-3 : 1e-6) * a_scale) << "row " << k;
  }
}

TEST(ViaPointBasis, TimeDomainSplineMatchesTheBasisScaledByTheDuration) {
  const ViaPointBasis basis(6, 51);
  std::vector<JointVector5> via = viaAlong(basis, [](double s) { return s; });
  via[2][1] += 0.4;  // bend it
  via[4][3] -= 0.3;
  const double duration = 7.5;
  const CubicSpline spline = basis.toSpline(startPose(), via, goalPose(), duration);
  EXPECT_DOUBLE_EQ(spline.duration(), duration);
  const Eigen::MatrixXd w = basis.weights(startPose(), via, goalPose());
  const Eigen::MatrixXd q = basis.position() * w, dq = basis.velocity() * w, ddq = basis.acceleration() * w;
  for (int k = 0; k < 51; ++k) {
    const SplineSample s = spline.evaluate(basis.evaluationPoints()[k] * duration);
    EXPECT_LT((s.position - q.row(k).transpose()).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_LT((s.velocity - dq.row(k).transpose() / duration).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_LT((s.acceleration - ddq.row(k).transpose() / (duration * duration)).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(ViaPointBasis, MinimumAccelerationViaPointsLieOnTheSegmentNearTheRestToRestCubic) {
  const ViaPointBasis basis(6, 100);
  const std::vector<JointVector5> via = basis.minimumAccelerationVia(startPose(), goalPose());
  ASSERT_EQ(via.size(), 6u);
  const JointVector5 d = goalPose() - startPose();
  for (int i = 0; i < 6; ++i) {
    const JointVector5 offset = via[i] - startPose();
    const double lambda = offset.dot(d) / d.squaredNorm();
    EXPECT_LT((offset - lambda * d).norm(), 1e-12);
    // The continuous optimum is 3 s^2 - 2 s^3; the sampled cost shifts it by O(1 / n_eval).
    EXPECT_NEAR(lambda, smoothstep(basis.knotPoints()[i + 1]), 0.01) << "via " << i;
  }
  // And it is the minimiser of the sampled squared acceleration: nudging any via-point
  // coordinate either way raises it.
  auto cost = [&](const std::vector<JointVector5>& p) {
    return (basis.acceleration() * basis.weights(startPose(), p, goalPose())).squaredNorm();
  };
  const double best = cost(via);
  for (int i = 0; i < 6; ++i) {
    for (double step : {-1e-3, 1e-3}) {
      std::vector<JointVector5> nudged = via;
      nudged[i][2] += step;
      EXPECT_GT(cost(nudged), best);
    }
  }
}

TEST(ViaPointBasis, PriorCholeskyFactorsTheInverseOfTheInteriorAccelerationPrecision) {
  const int n_eval = 100;
  const ViaPointBasis basis(6, n_eval);
  const Eigen::MatrixXd l = basis.viaPriorCholesky();
  ASSERT_EQ(l.rows(), 6);
  ASSERT_EQ(l.cols(), 6);
  EXPECT_TRUE(l.isLowerTriangular(1e-15));
  for (int i = 0; i < 6; ++i) EXPECT_GT(l(i, i), 0.0);
  const Eigen::MatrixXd interior = basis.acceleration().middleCols(1, 6);
  const Eigen::MatrixXd precision = interior.transpose() * interior / n_eval;
  EXPECT_LT((l * l.transpose() * precision - Eigen::MatrixXd::Identity(6, 6)).cwiseAbs().maxCoeff(), 1e-9);
}

TEST(ViaPointBasis, RefusesTooFewEvaluationPointsAndWrongViaCounts) {
  EXPECT_THROW(ViaPointBasis(6, 7), std::invalid_argument);
  EXPECT_THROW(ViaPointBasis(-1, 10), std::invalid_argument);
  const ViaPointBasis basis(3, 20);
  EXPECT_THROW(basis.toSpline(startPose(), std::vector<JointVector5>(2), goalPose(), 1.0), std::invalid_argument);
  EXPECT_THROW(basis.toSpline(startPose(), std::vector<JointVector5>(3), goalPose(), 0.0), std::invalid_argument);
}

TEST(MinimumDuration, VelocityLimitBindsAtMidpointOfALongSlowMove) {
  // Rest-to-rest cubic over distance D: peak |dq/ds| = 1.5 D at s = 1/2, peak |d2q/ds2| =
  // 6 D at the ends. One joint moves 2 rad at v_max 0.5, a_max 100: T = 1.5 * 2 / 0.5 = 6 s.
  const ViaPointBasis basis(6, 101);  // s = 1/2 is sample 50
  JointVector5 a = JointVector5::Zero(), b = JointVector5::Zero();
  b[0] = 2.0;
  std::vector<JointVector5> via;
  for (int i = 1; i <= 6; ++i) via.push_back(a + smoothstep(basis.knotPoints()[i]) * (b - a));
  const Eigen::MatrixXd w = basis.weights(a, via, b);
  const Eigen::MatrixXd v_s = basis.velocity() * w, a_s = basis.acceleration() * w;
  const JointVector5 v_max = JointVector5::Constant(0.5), a_max = JointVector5::Constant(100.0);
  const double duration = minimumDuration(v_s, a_s, v_max, a_max);
  EXPECT_NEAR(duration, 6.0, 1e-12);
  // At that duration every sample is within the limits and the midpoint sits on one.
  const double peak_ratio = (v_s / duration).cwiseAbs().col(0).maxCoeff() / 0.5;
  EXPECT_NEAR(peak_ratio, 1.0, 1e-12);
  EXPECT_NEAR(std::abs(v_s(50, 0)) / duration, 0.5, 1e-12);
  EXPECT_LE((a_s / (duration * duration)).cwiseAbs().maxCoeff(), 100.0);
}

TEST(MinimumDuration, AccelerationLimitBindsAtTheEndsOfAShortFastMove) {
  // Distance 1.5 m on the telescope, a_max 1 m/s^2: T = sqrt(6 * 1.5 / 1) = 3 s.
  const ViaPointBasis basis(6, 101);
  JointVector5 a = JointVector5::Zero(), b = JointVector5::Zero();
  b[3] = 1.5;
  std::vector<JointVector5> via;
  for (int i = 1; i <= 6; ++i) via.push_back(a + smoothstep(basis.knotPoints()[i]) * (b - a));
  const Eigen::MatrixXd w = basis.weights(a, via, b);
  const Eigen::MatrixXd v_s = basis.velocity() * w, a_s = basis.acceleration() * w;
  const JointVector5 v_max = JointVector5::Constant(10.0), a_max = JointVector5::Constant(1.0);
  const double duration = minimumDuration(v_s, a_s, v_max, a_max);
  EXPECT_NEAR(duration, 3.0, 1e-12);
  const Eigen::MatrixXd acceleration = a_s / (duration * duration);
  EXPECT_NEAR(std::abs(acceleration(0, 3)), 1.0, 1e-12);
  EXPECT_NEAR(std::abs(acceleration(100, 3)), 1.0, 1e-12);
  EXPECT_LE(acceleration.cwiseAbs().maxCoeff(), 1.0 + 1e-12);
  EXPECT_LE((v_s / duration).cwiseAbs().maxCoeff(), 10.0);
}

TEST(MinimumDuration, IsZeroForAMotionlessTrajectoryAndRefusesBadShapes) {
  const Eigen::MatrixXd zero = Eigen::MatrixXd::Zero(10, kDof);
  const JointVector5 one = JointVector5::Ones();
  EXPECT_EQ(minimumDuration(zero, zero, one, one), 0.0);
  EXPECT_THROW(minimumDuration(Eigen::MatrixXd::Zero(10, 4), zero, one, one), std::invalid_argument);
  EXPECT_THROW(minimumDuration(zero, zero, JointVector5::Zero(), one), std::invalid_argument);
}

TEST(StraightLineMinimumDuration, TriangleProfileWhenTheCruiseSpeedIsNeverReached) {
  // 1 rad at a_max 0.5 rad/s^2, v_max 10 rad/s: accelerate 0.5 rad in sqrt(2) s, reaching
  // 0.71 rad/s < v_max, and brake symmetrically: T = 2 sqrt(2) s.
  JointVector5 a = JointVector5::Zero(), b = JointVector5::Zero();
  b[1] = 1.0;
  EXPECT_NEAR(straightLineMinimumDuration(a, b, JointVector5::Constant(10.0), JointVector5::Constant(0.5)),
              2.0 * std::sqrt(2.0), 1e-12);
  EXPECT_NEAR(straightLineMinimumDuration(b, a, JointVector5::Constant(10.0), JointVector5::Constant(0.5)),
              2.0 * std::sqrt(2.0), 1e-12);
}

TEST(StraightLineMinimumDuration, TrapezoidProfileWhenTheCruiseSpeedIsReached) {
  // 2 rad at v_max 0.5 rad/s, a_max 1 rad/s^2: ramps of 0.5 s cover 0.125 rad each, the
  // remaining 1.75 rad cruise takes 3.5 s: T = 0.5 + 3.5 + 0.5 = 4.5 s.
  JointVector5 a = JointVector5::Zero(), b = JointVector5::Zero();
  b[0] = 2.0;
  EXPECT_NEAR(straightLineMinimumDuration(a, b, JointVector5::Constant(0.5), JointVector5::Constant(1.0)), 4.5,
              1e-12);
}

TEST(StraightLineMinimumDuration, SynchronisedJointsTakeTheTightestVelocityAndAccelerationSeparately) {
  // Joint 0: 2 rad, v 0.5, a 10 (alone: 4.05 s); joint 1: 1 rad, v 10, a 0.5 (alone:
  // 2.83 s). Together the fraction sigma is held to 0.25 /s and 0.5 /s^2: ramps of 0.5 s
  // cover 1/16 each, the remaining 7/8 at 0.25 /s takes 3.5 s: T = 4.5 s.
  JointVector5 a = JointVector5::Zero(), b = JointVector5::Zero();
  b[0] = 2.0;
  b[1] = -1.0;
  JointVector5 v_max = JointVector5::Constant(10.0), a_max = JointVector5::Constant(10.0);
  v_max[0] = 0.5;
  a_max[1] = 0.5;
  EXPECT_NEAR(straightLineMinimumDuration(a, b, v_max, a_max), 4.5, 1e-12);
  EXPECT_EQ(straightLineMinimumDuration(a, a, v_max, a_max), 0.0);
}

TEST(StraightLineMinimumDuration, NeverExceedsTheRestToRestCubicOnTheSameSegment) {
  // The cubic through the minimum-acceleration via-points is one admissible profile, so
  // its minimum duration is an upper bound: for a triangle case it is sqrt(6/4) longer.
  const ViaPointBasis basis(6, 101);
  JointVector5 a = JointVector5::Zero(), b = JointVector5::Zero();
  b[2] = 1.0;
  std::vector<JointVector5> via;
  for (int i = 1; i <= 6; ++i) via.push_back(a + smoothstep(basis.knotPoints()[i]) * (b - a));
  const Eigen::MatrixXd w = basis.weights(a, via, b);
  const JointVector5 v_max = JointVector5::Constant(10.0), a_max = JointVector5::Constant(0.5);
  const double cubic = minimumDuration(basis.velocity() * w, basis.acceleration() * w, v_max, a_max);
  const double bound = straightLineMinimumDuration(a, b, v_max, a_max);
  EXPECT_NEAR(cubic / bound, std::sqrt(1.5), 1e-12);
}

}  // namespace
}  // namespace craneassist::planning
