// The reference trajectory q_A,d(t): a piecewise cubic polynomial in the five actuated
// joints over time t in [0, duration], the thing the global planner produces and the MPC
// tracks (evaluated at its progress variable tau, with AutoDiff through positionAt).
//
// Invariant: segment i covers [times[i], times[i+1]] and, with dt = t - times[i],
//   q_j(t) = a + b dt + c dt^2 + d dt^3,   coefficients_[i].row(j) = [a, b, c, d].
// A spline made by interpolate() is C2 (value, velocity, acceleration continuous at every
// knot); one read by fromJson() is whatever piecewise cubic the file describes.
//
// Outside [0, duration] the spline is clamped: before 0 it holds the position at 0, past
// the end it holds the goal, both with zero velocity and acceleration. At t == 0 and
// t == duration the polynomials themselves are evaluated (so a re-plan from a moving
// state reports its start velocity at t = 0).
#pragma once

#include <algorithm>
#include <cstddef>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

namespace craneassist::planning {

inline constexpr int kDof = 5;  // actuated joints: slew, boom, arm, telescope (m), rotator
using JointVector5 = Eigen::Matrix<double, kDof, 1>;

struct SplineSample {
  JointVector5 position = JointVector5::Zero();
  JointVector5 velocity = JointVector5::Zero();
  JointVector5 acceleration = JointVector5::Zero();
};

namespace detail {
// The plain double value of a scalar: the scalar itself, or (recursively) the value of an
// AutoDiffScalar-like type that has .value(). Used only to pick a segment.
template <class Scalar>
double scalarValue(const Scalar& x) {
  if constexpr (requires { x.value(); }) {
    return scalarValue(x.value());
  } else {
    return static_cast<double>(x);
  }
}
}  // namespace detail

class CubicSpline {
 public:
  // Per segment: row j holds joint j's [a, b, c, d].
  using Coefficients = Eigen::Matrix<double, kDof, 4>;

  CubicSpline() = default;  // empty: duration 0, evaluates to zeros

  // The C2 cubic interpolant of `knots` (at least 2) at strictly increasing `times`
  // (times.front() == 0), with the given velocities at both ends (clamped spline; the
  // minimum-acceleration interpolant for those end velocities). Throws
  // std::invalid_argument on inconsistent input.
  static CubicSpline interpolate(const std::vector<double>& times,
                                 const std::vector<JointVector5>& knots,
                                 const JointVector5& start_velocity,
                                 const JointVector5& end_velocity);

  // A spline from its pieces (as fromJson reads them): times.size() == coefficients.size()
  // + 1 >= 2, strictly increasing, times.front() == 0, all finite. Throws
  // std::invalid_argument otherwise.
  static CubicSpline fromPieces(std::vector<double> times, std::vector<Coefficients> coefficients);

  bool empty() const { return coefficients_.empty(); }
  double duration() const { return times_.empty() ? 0.0 : times_.back(); }
  const std::vector<double>& times() const { return times_; }
  const std::vector<Coefficients>& coefficients() const { return coefficients_; }

  // Position, velocity and acceleration at t (seconds), clamped outside [0, duration].
  // O(log segments), allocates nothing.
  SplineSample evaluate(double t) const;
  JointVector5 position(double t) const;

  // Position at a Scalar time (double, or Eigen::AutoDiffScalar to get dq_d/dtau in the
  // derivatives), clamped the same way as evaluate(): outside [0, duration] the result is
  // a constant (zero derivative).
  template <class Scalar>
  Eigen::Matrix<Scalar, kDof, 1> positionAt(const Scalar& t) const;

  // {"duration": T, "times": [t_0 = 0, ..., t_n = T],
  //  "coefficients": [segment][joint] = [a, b, c, d]}   (see the invariant above).
  // Doubles are written in their shortest round-tripping form, so fromJson(toJson())
  // reproduces the spline bit for bit.
  nlohmann::json toJson() const;
  // Validates the whole object; std::invalid_argument names the offending field, e.g.
  // "spline.coefficients[2][4]: must be an array of 4 numbers".
  static CubicSpline fromJson(const nlohmann::json& j);

 private:
  // Index of the segment containing t, for t in [0, duration].
  std::size_t segmentOf(double t) const;

  std::vector<double> times_;
  std::vector<Coefficients> coefficients_;
};

inline std::size_t CubicSpline::segmentOf(double t) const {
  // First knot strictly after t, minus one, kept inside [0, segments - 1] (t == duration
  // belongs to the last segment).
  const auto it = std::upper_bound(times_.begin(), times_.end(), t);
  const std::ptrdiff_t i = (it - times_.begin()) - 1;
  const std::ptrdiff_t last = static_cast<std::ptrdiff_t>(coefficients_.size()) - 1;
  return static_cast<std::size_t>(std::clamp<std::ptrdiff_t>(i, 0, last));
}

template <class Scalar>
Eigen::Matrix<Scalar, kDof, 1> CubicSpline::positionAt(const Scalar& t) const {
  Eigen::Matrix<Scalar, kDof, 1> out;
  if (coefficients_.empty()) {
    for (int j = 0; j < kDof; ++j) out[j] = Scalar(0.0);
    return out;
  }
  const double t_value = detail::scalarValue(t);
  if (t_value < 0.0) {
    for (int j = 0; j < kDof; ++j) out[j] = Scalar(coefficients_.front()(j, 0));
    return out;
  }
  if (t_value > duration()) {
    const Coefficients& c = coefficients_.back();
    const double h = times_[times_.size() - 1] - times_[times_.size() - 2];
    for (int j = 0; j < kDof; ++j) out[j] = Scalar(c(j, 0) + h * (c(j, 1) + h * (c(j, 2) + h * c(j, 3))));
    return out;
  }
  const std::size_t i = segmentOf(t_value);
  const Coefficients& c = coefficients_[i];
  const Scalar dt = t - Scalar(times_[i]);
  for (int j = 0; j < kDof; ++j) {
    // Horner form: a + dt (b + dt (c + dt d)).
    out[j] = ((dt * c(j, 3) + c(j, 2)) * dt + c(j, 1)) * dt + c(j, 0);
  }
  return out;
}

}  // namespace craneassist::planning
