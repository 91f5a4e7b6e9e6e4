#include "planning/cubic_spline.hpp"

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <new>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <unsupported/Eigen/AutoDiff>

// Counts heap allocations, to show that evaluation allocates nothing (the MPC's path).
// The replacements forward to malloc/free through out-of-line helpers, so that the
// compiler does not pair an inlined free() with operator new.
namespace {
std::atomic<long> g_allocations{0};
[[gnu::noinline]] void* acquire(std::size_t size) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
[[gnu::noinline]] void release(void* p) noexcept { std::free(p); }
}  // namespace
void* operator new(std::size_t size) { return acquire(size); }
void* operator new[](std::size_t size) { return acquire(size); }
void operator delete(void* p) noexcept { release(p); }
void operator delete[](void* p) noexcept { release(p); }
void operator delete(void* p, std::size_t) noexcept { release(p); }
void operator delete[](void* p, std::size_t) noexcept { release(p); }

namespace craneassist::planning {
namespace {

struct Fixture {
  std::vector<double> times{0.0, 0.7, 1.5, 1.9, 3.2, 4.0};  // deliberately uneven
  std::vector<JointVector5> knots;
  JointVector5 v0, v1;
  CubicSpline spline;
};

Fixture makeFixture() {
  Fixture f;
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1.5, 1.5);
  for (std::size_t i = 0; i < f.times.size(); ++i) {
    JointVector5 q;
    for (int j = 0; j < kDof; ++j) q[j] = u(rng);
    f.knots.push_back(q);
  }
  f.v0 << 0.3, -0.2, 0.0, 0.1, 0.5;
  f.v1 << -0.4, 0.0, 0.25, 0.0, -0.1;
  f.spline = CubicSpline::interpolate(f.times, f.knots, f.v0, f.v1);
  return f;
}

// The message of the std::invalid_argument that `body` throws ("" if none).
template <class F>
std::string invalidArgumentMessage(F body) {
  try {
    body();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

TEST(CubicSpline, PassesThroughEveryKnotAndSpansTheLastTime) {
  const Fixture f = makeFixture();
  EXPECT_DOUBLE_EQ(f.spline.duration(), 4.0);
  EXPECT_EQ(f.spline.times(), f.times);
  for (std::size_t i = 0; i < f.times.size(); ++i) {
    EXPECT_LT((f.spline.position(f.times[i]) - f.knots[i]).cwiseAbs().maxCoeff(), 1e-12) << "knot " << i;
  }
}

TEST(CubicSpline, ValueVelocityAndAccelerationAreContinuousAcrossEveryInteriorKnot) {
  // Left and right limits, probed 1e-7 s either side: the jump of each quantity must be
  // of the order of its derivative times 2e-7, not a step.
  const Fixture f = makeFixture();
  const double eps = 1e-7;
  for (std::size_t i = 1; i + 1 < f.times.size(); ++i) {
    const SplineSample left = f.spline.evaluate(f.times[i] - eps);
    const SplineSample right = f.spline.evaluate(f.times[i] + eps);
    EXPECT_LT((left.position - right.position).cwiseAbs().maxCoeff(), 1e-5) << "knot " << i;
    EXPECT_LT((left.velocity - right.velocity).cwiseAbs().maxCoeff(), 1e-5) << "knot " << i;
    EXPECT_LT((left.acceleration - right.acceleration).cwiseAbs().maxCoeff(), 1e-5) << "knot " << i;
  }
}

TEST(CubicSpline, VelocityAndAccelerationEqualCentralDifferencesOfPosition) {
  const Fixture f = makeFixture();
  const double h = 1e-5;
  for (double t = 0.05; t < 3.95; t += 0.0937) {
    const SplineSample s = f.spline.evaluate(t);
    const JointVector5 fd_velocity = (f.spline.position(t + h) - f.spline.position(t - h)) / (2 * h);
    const JointVector5 fd_acceleration =
        (f.spline.evaluate(t + h).velocity - f.spline.evaluate(t - h).velocity) / (2 * h);
    EXPECT_LT((s.velocity - fd_velocity).cwiseAbs().maxCoeff(), 1e-6) << "t " << t;
    EXPECT_LT((s.acceleration - fd_acceleration).cwiseAbs().maxCoeff(), 1e-5) << "t " << t;
  }
}

TEST(CubicSpline, StartsAndEndsWithTheClampedVelocities) {
  const Fixture f = makeFixture();
  EXPECT_LT((f.spline.evaluate(0.0).velocity - f.v0).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((f.spline.evaluate(4.0).velocity - f.v1).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(CubicSpline, ReproducesACubicPolynomialFromItsSamplesAndEndSlopes) {
  // A single cubic is a C2 spline, and the clamped interpolant is unique: given the
  // cubic's values at the knots and its end slopes, the spline must be the cubic itself.
  const std::vector<double> times{0.0, 0.4, 1.1, 2.0, 2.5};
  auto cubic = [](double t, int j) { return 0.5 - 0.3 * j + (0.2 + 0.1 * j) * t - 0.7 * t * t + 0.15 * (j + 1) * t * t * t; };
  auto slope = [](double t, int j) { return (0.2 + 0.1 * j) - 1.4 * t + 0.45 * (j + 1) * t * t; };
  auto curvature = [](double t, int j) { return -1.4 + 0.9 * (j + 1) * t; };
  std::vector<JointVector5> knots;
  JointVector5 v0, v1;
  for (double t : times) {
    JointVector5 q;
    for (int j = 0; j < kDof; ++j) q[j] = cubic(t, j);
    knots.push_back(q);
  }
  for (int j = 0; j < kDof; ++j) v0[j] = slope(0.0, j), v1[j] = slope(2.5, j);
  const CubicSpline spline = CubicSpline::interpolate(times, knots, v0, v1);
  for (double t = 0.0; t <= 2.5; t += 0.0625) {
    const SplineSample s = spline.evaluate(t);
    for (int j = 0; j < kDof; ++j) {
      EXPECT_NEAR(s.position[j], cubic(t, j), 1e-12);
      EXPECT_NEAR(s.velocity[j], slope(t, j), 1e-11);
      EXPECT_NEAR(s.acceleration[j], curvature(t, j), 1e-10);
    }
  }
}

TEST(CubicSpline, HoldsTheStartBeforeZeroAndTheGoalAfterTheEndAtRest) {
  const Fixture f = makeFixture();
  const SplineSample before = f.spline.evaluate(-2.0);
  EXPECT_LT((before.position - f.knots.front()).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_TRUE(before.velocity.isZero(0.0));
  EXPECT_TRUE(before.acceleration.isZero(0.0));
  for (double t : {4.0 + 1e-9, 5.0, 1e6}) {
    const SplineSample after = f.spline.evaluate(t);
    EXPECT_LT((after.position - f.knots.back()).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_TRUE(after.velocity.isZero(0.0));
    EXPECT_TRUE(after.acceleration.isZero(0.0));
  }
}

TEST(CubicSpline, EvaluationAllocatesNothing) {
  const Fixture f = makeFixture();
  double sink = 0.0;
  const long before = g_allocations.load();
  for (double t = -1.0; t < 5.0; t += 0.01) {
    const SplineSample s = f.spline.evaluate(t);
    sink += s.position[0] + s.velocity[1] + s.acceleration[2] + f.spline.positionAt(t)[3];
  }
  EXPECT_EQ(g_allocations.load() - before, 0);
  EXPECT_TRUE(std::isfinite(sink));
}

TEST(CubicSpline, JsonRoundTripReproducesTheSplineBitForBit) {
  const Fixture f = makeFixture();
  const std::string text = f.spline.toJson().dump();
  const CubicSpline back = CubicSpline::fromJson(nlohmann::json::parse(text));
  EXPECT_EQ(back.times(), f.spline.times());
  ASSERT_EQ(back.coefficients().size(), f.spline.coefficients().size());
  for (std::size_t k = 0; k < back.coefficients().size(); ++k) {
    EXPECT_TRUE(back.coefficients()[k] == f.spline.coefficients()[k]) << "segment " << k;
  }
  for (double t = -0.5; t < 4.5; t += 0.173) {
    EXPECT_TRUE(back.evaluate(t).position == f.spline.evaluate(t).position);
  }
  const nlohmann::json j = f.spline.toJson();
  EXPECT_EQ(j.at("duration").get<double>(), 4.0);
  EXPECT_EQ(j.at("coefficients").size(), 5u);
  EXPECT_EQ(j.at("coefficients")[0].size(), 5u);
  EXPECT_EQ(j.at("coefficients")[0][0].size(), 4u);
  // [a, b, c, d] of segment 0, joint 0: a is the first knot, b the start velocity.
  EXPECT_DOUBLE_EQ(j.at("coefficients")[0][0][0].get<double>(), f.knots[0][0]);
  EXPECT_DOUBLE_EQ(j.at("coefficients")[0][0][1].get<double>(), f.v0[0]);
}

TEST(CubicSpline, FromJsonNamesTheOffendingField) {
  const nlohmann::json good = makeFixture().spline.toJson();
  auto messageFor = [&](auto edit) {
    nlohmann::json j = good;
    edit(j);
    return invalidArgumentMessage([&] { CubicSpline::fromJson(j); });
  };
  using nlohmann::json;
  EXPECT_NE(messageFor([](json& j) { j = json::array(); }).find("spline: must be an object"), std::string::npos);
  EXPECT_NE(messageFor([](json& j) { j.erase("times"); }).find("spline.times: missing"), std::string::npos);
  EXPECT_NE(messageFor([](json& j) { j["extra"] = 1; }).find("spline.extra: unknown field"), std::string::npos);
  EXPECT_NE(messageFor([](json& j) { j["times"][2] = "x"; }).find("spline.times[2]: must be a number"), std::string::npos);
  EXPECT_NE(messageFor([](json& j) { j["times"][3] = 0.1; }).find("spline.times[3]: must be strictly greater"),
            std::string::npos);
  EXPECT_NE(messageFor([](json& j) { j["times"][0] = 0.1; }).find("spline.times[0]: must be 0"), std::string::npos);
  EXPECT_NE(messageFor([](json& j) { j["duration"] = 3.0; }).find("spline.duration: must equal"), std::string::npos);
  EXPECT_NE(messageFor([](json& j) { j["coefficients"].erase(0); }).find("spline.coefficients: must have 5 segments"),
            std::string::npos);
  EXPECT_NE(messageFor([](json& j) { j["coefficients"][1].erase(0); }).find("spline.coefficients[1]: must be an array of 5"),
            std::string::npos);
  EXPECT_NE(messageFor([](json& j) { j["coefficients"][2][4] = {1, 2, 3}; })
                .find("spline.coefficients[2][4]: must be an array of 4 numbers"),
            std::string::npos);
  EXPECT_NE(messageFor([](json& j) { j["coefficients"][3][1][2] = nullptr; })
                .find("spline.coefficients[3][1][2]: must be a number"),
            std::string::npos);
}

TEST(CubicSpline, InterpolateRefusesInconsistentInput) {
  const JointVector5 zero = JointVector5::Zero();
  const std::vector<JointVector5> two(2, zero);
  EXPECT_NE(invalidArgumentMessage([&] { CubicSpline::interpolate({0.0}, {zero}, zero, zero); }).find("at least 2"),
            std::string::npos);
  EXPECT_NE(invalidArgumentMessage([&] { CubicSpline::interpolate({0.0, 1.0, 2.0}, two, zero, zero); }).find("knots"),
            std::string::npos);
  EXPECT_NE(invalidArgumentMessage([&] { CubicSpline::interpolate({0.0, 0.0}, two, zero, zero); }).find("strictly"),
            std::string::npos);
  EXPECT_NE(invalidArgumentMessage([&] { CubicSpline::interpolate({1.0, 2.0}, two, zero, zero); }).find("must be 0"),
            std::string::npos);
}

TEST(CubicSpline, AutoDiffPositionAtGivesThePositionAndTheVelocityAsDerivative) {
  using AD = Eigen::AutoDiffScalar<Eigen::Matrix<double, 1, 1>>;
  const Fixture f = makeFixture();
  for (double t : {0.0, 0.31, 0.7, 1.2, 2.0, 3.9, 4.0}) {
    const AD tau(t, 1, 0);  // d tau / d tau = 1
    const Eigen::Matrix<AD, kDof, 1> q = f.spline.positionAt(tau);
    const SplineSample s = f.spline.evaluate(t);
    for (int j = 0; j < kDof; ++j) {
      EXPECT_NEAR(q[j].value(), s.position[j], 1e-14) << "t " << t;
      EXPECT_NEAR(q[j].derivatives()[0], s.velocity[j], 1e-12) << "t " << t;
    }
  }
  // Clamped outside [0, T]: the held position, not moving.
  for (double t : {-0.5, 4.5}) {
    const Eigen::Matrix<AD, kDof, 1> q = f.spline.positionAt(AD(t, 1, 0));
    const SplineSample s = f.spline.evaluate(t);
    for (int j = 0; j < kDof; ++j) {
      EXPECT_NEAR(q[j].value(), s.position[j], 1e-14);
      EXPECT_TRUE(q[j].derivatives().size() == 0 || q[j].derivatives()[0] == 0.0);
    }
  }
  // The double instantiation is the same function.
  EXPECT_TRUE(f.spline.positionAt(1.234) == f.spline.position(1.234));
}

TEST(CubicSpline, DefaultConstructedSplineIsEmptyAndEvaluatesToZero) {
  const CubicSpline empty;
  EXPECT_TRUE(empty.empty());
  EXPECT_EQ(empty.duration(), 0.0);
  EXPECT_TRUE(empty.evaluate(1.0).position.isZero(0.0));
  EXPECT_TRUE(empty.positionAt(1.0).isZero(0.0));
}

}  // namespace
}  // namespace craneassist::planning
