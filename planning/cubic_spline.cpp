#include "planning/cubic_spline.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace craneassist::planning {
namespace {

[[noreturn]] void fail(const std::string& what) { throw std::invalid_argument(what); }

bool allFinite(const JointVector5& v) { return v.allFinite(); }

// Checks the knot times shared by interpolate() and fromPieces(); `where` names them.
void checkTimes(const std::vector<double>& times, const std::string& where) {
  if (times.size() < 2) fail(where + ": needs at least 2 entries (got " + std::to_string(times.size()) + ")");
  if (times.front() != 0.0) fail(where + "[0]: must be 0");
  for (std::size_t i = 0; i < times.size(); ++i) {
    if (!std::isfinite(times[i])) fail(where + "[" + std::to_string(i) + "]: must be finite");
    if (i > 0 && !(times[i] > times[i - 1])) {
      fail(where + "[" + std::to_string(i) + "]: must be strictly greater than the previous entry");
    }
  }
}

using json = nlohmann::json;

double number(const json& v, const std::string& path) {
  if (!v.is_number()) fail(path + ": must be a number");
  const double d = v.get<double>();
  if (!std::isfinite(d)) fail(path + ": must be finite");
  return d;
}

}  // namespace

CubicSpline CubicSpline::interpolate(const std::vector<double>& times,
                                     const std::vector<JointVector5>& knots,
                                     const JointVector5& start_velocity,
                                     const JointVector5& end_velocity) {
  checkTimes(times, "CubicSpline::interpolate: times");
  if (knots.size() != times.size()) {
    fail("CubicSpline::interpolate: knots: expected " + std::to_string(times.size()) + " (one per time), got " +
         std::to_string(knots.size()));
  }
  for (std::size_t i = 0; i < knots.size(); ++i) {
    if (!allFinite(knots[i])) fail("CubicSpline::interpolate: knots[" + std::to_string(i) + "]: must be finite");
  }
  if (!allFinite(start_velocity)) fail("CubicSpline::interpolate: start_velocity: must be finite");
  if (!allFinite(end_velocity)) fail("CubicSpline::interpolate: end_velocity: must be finite");

  const std::size_t n = times.size() - 1;  // segments
  std::vector<double> h(n);
  std::vector<JointVector5> delta(n);  // secant slopes
  for (std::size_t k = 0; k < n; ++k) {
    h[k] = times[k + 1] - times[k];
    delta[k] = (knots[k + 1] - knots[k]) / h[k];
  }

  // Knot velocities m_0..m_n: m_0 and m_n given; for the interior knots, continuity of
  // the second derivative gives the tridiagonal system (the same matrix for every joint)
  //   h_i m_{i-1} + 2 (h_{i-1} + h_i) m_i + h_{i-1} m_{i+1} = 3 (h_i delta_{i-1} + h_{i-1} delta_i).
  // It is strictly diagonally dominant, so the Thomas algorithm needs no pivoting.
  std::vector<JointVector5> m(n + 1, JointVector5::Zero());
  m.front() = start_velocity;
  m.back() = end_velocity;
  if (n >= 2) {
    const std::size_t unknowns = n - 1;  // m_1 .. m_{n-1}, row r is knot r + 1
    std::vector<double> upper(unknowns);  // modified super-diagonal
    std::vector<JointVector5> rhs(unknowns);
    double previous_upper = 0.0;
    for (std::size_t r = 0; r < unknowns; ++r) {
      const std::size_t i = r + 1;
      const double lower = h[i];
      const double diag = 2.0 * (h[i - 1] + h[i]);
      const double sup = h[i - 1];
      JointVector5 b = 3.0 * (h[i] * delta[i - 1] + h[i - 1] * delta[i]);
      if (r == 0) b -= lower * m.front();
      if (r + 1 == unknowns) b -= sup * m.back();
      const double pivot = diag - (r == 0 ? 0.0 : lower * previous_upper);
      upper[r] = sup / pivot;
      rhs[r] = (r == 0 ? b : JointVector5(b - lower * rhs[r - 1])) / pivot;
      previous_upper = upper[r];
    }
    m[unknowns] = rhs[unknowns - 1];
    for (std::size_t r = unknowns - 1; r-- > 0;) m[r + 1] = rhs[r] - upper[r] * m[r + 2];
  }

  std::vector<Coefficients> coefficients(n);
  for (std::size_t k = 0; k < n; ++k) {
    Coefficients& c = coefficients[k];
    c.col(0) = knots[k];
    c.col(1) = m[k];
    c.col(2) = (3.0 * delta[k] - 2.0 * m[k] - m[k + 1]) / h[k];
    c.col(3) = (m[k] + m[k + 1] - 2.0 * delta[k]) / (h[k] * h[k]);
  }
  CubicSpline spline;
  spline.times_ = times;
  spline.coefficients_ = std::move(coefficients);
  return spline;
}

CubicSpline CubicSpline::fromPieces(std::vector<double> times, std::vector<Coefficients> coefficients) {
  checkTimes(times, "CubicSpline::fromPieces: times");
  if (coefficients.size() + 1 != times.size()) {
    fail("CubicSpline::fromPieces: coefficients: expected " + std::to_string(times.size() - 1) +
         " segments (one fewer than times), got " + std::to_string(coefficients.size()));
  }
  for (std::size_t k = 0; k < coefficients.size(); ++k) {
    if (!coefficients[k].allFinite()) {
      fail("CubicSpline::fromPieces: coefficients[" + std::to_string(k) + "]: must be finite");
    }
  }
  CubicSpline spline;
  spline.times_ = std::move(times);
  spline.coefficients_ = std::move(coefficients);
  return spline;
}

SplineSample CubicSpline::evaluate(double t) const {
  SplineSample out;
  if (coefficients_.empty()) return out;
  if (t < 0.0) {
    out.position = coefficients_.front().col(0);
    return out;
  }
  const bool past_end = t > duration();
  const std::size_t i = past_end ? coefficients_.size() - 1 : segmentOf(t);
  const Coefficients& c = coefficients_[i];
  const double dt = past_end ? times_[i + 1] - times_[i] : t - times_[i];
  out.position = c.col(0) + dt * (c.col(1) + dt * (c.col(2) + dt * c.col(3)));
  if (past_end) return out;  // holds the goal at rest
  out.velocity = c.col(1) + dt * (2.0 * c.col(2) + dt * 3.0 * c.col(3));
  out.acceleration = 2.0 * c.col(2) + dt * 6.0 * c.col(3);
  return out;
}

JointVector5 CubicSpline::position(double t) const { return evaluate(t).position; }

nlohmann::json CubicSpline::toJson() const {
  json coefficients = json::array();
  for (const Coefficients& c : coefficients_) {
    json segment = json::array();
    for (int j = 0; j < kDof; ++j) segment.push_back({c(j, 0), c(j, 1), c(j, 2), c(j, 3)});
    coefficients.push_back(std::move(segment));
  }
  return json{{"duration", duration()}, {"times", times_}, {"coefficients", std::move(coefficients)}};
}

CubicSpline CubicSpline::fromJson(const nlohmann::json& j) {
  const std::string root = "spline";
  if (!j.is_object()) fail(root + ": must be an object");
  for (const auto& [key, value] : j.items()) {
    if (key != "duration" && key != "times" && key != "coefficients") fail(root + "." + key + ": unknown field");
  }
  for (const char* key : {"duration", "times", "coefficients"}) {
    if (!j.contains(key)) fail(root + "." + key + ": missing");
  }

  const json& jt = j.at("times");
  const std::string times_path = root + ".times";
  if (!jt.is_array()) fail(times_path + ": must be an array of numbers");
  std::vector<double> times;
  times.reserve(jt.size());
  for (std::size_t i = 0; i < jt.size(); ++i) times.push_back(number(jt[i], times_path + "[" + std::to_string(i) + "]"));
  checkTimes(times, times_path);

  const double duration = number(j.at("duration"), root + ".duration");
  if (duration != times.back()) {
    fail(root + ".duration: must equal the last entry of times (" + json(times.back()).dump() + "), got " +
         json(duration).dump());
  }

  const json& jc = j.at("coefficients");
  const std::string coeff_path = root + ".coefficients";
  if (!jc.is_array()) fail(coeff_path + ": must be an array (one entry per segment)");
  if (jc.size() + 1 != times.size()) {
    fail(coeff_path + ": must have " + std::to_string(times.size() - 1) + " segments (one fewer than times), got " +
         std::to_string(jc.size()));
  }
  std::vector<Coefficients> coefficients(jc.size());
  for (std::size_t k = 0; k < jc.size(); ++k) {
    const std::string segment_path = coeff_path + "[" + std::to_string(k) + "]";
    const json& segment = jc[k];
    if (!segment.is_array() || segment.size() != static_cast<std::size_t>(kDof)) {
      fail(segment_path + ": must be an array of " + std::to_string(kDof) + " joints");
    }
    for (int joint = 0; joint < kDof; ++joint) {
      const std::string joint_path = segment_path + "[" + std::to_string(joint) + "]";
      const json& abcd = segment[static_cast<std::size_t>(joint)];
      if (!abcd.is_array() || abcd.size() != 4) fail(joint_path + ": must be an array of 4 numbers");
      for (int p = 0; p < 4; ++p) {
        coefficients[k](joint, p) = number(abcd[static_cast<std::size_t>(p)], joint_path + "[" + std::to_string(p) + "]");
      }
    }
  }
  return fromPieces(std::move(times), std::move(coefficients));
}

}  // namespace craneassist::planning
