#include "control/assist/joystick.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include <Eigen/Dense>
#include <nlohmann/json.hpp>

#include "control/crane/actuator.hpp"
#include "control/crane/collision_spheres.hpp"
#include "control/crane/discrete_dynamics.hpp"
#include "control/crane/json_reader.hpp"
#include "control/crane/kinematics.hpp"
#include "perception/distance_field_snapshot.hpp"

namespace craneassist::assist {

using namespace craneassist::crane;

const char* toString(Mode m) {
  switch (m) {
    case Mode::kManual: return "manual";
    case Mode::kAssist: return "assist";
    case Mode::kTip: return "tip";
    case Mode::kAuto: return "auto";
  }
  return "auto";
}

std::optional<Mode> parseMode(const std::string& s) {
  for (Mode m : {Mode::kManual, Mode::kAssist, Mode::kTip, Mode::kAuto}) {
    if (s == toString(m)) return m;
  }
  return std::nullopt;
}

JoystickConfig parseJoystickConfig(const nlohmann::json& j, const std::string& path) {
  config::Reader r(j, path);
  JoystickConfig c;
  c.neutral_band = r.positive("neutral_band");
  if (c.neutral_band >= 0.5) config::fail(r.pathOf("neutral_band"), "must be below 0.5");
  c.tip_slew_rate = r.positive("tip_slew_rate");
  c.tip_radial_speed = r.positive("tip_radial_speed");
  c.tip_vertical_speed = r.positive("tip_vertical_speed");
  c.tip_rotator_rate = r.positive("tip_rotator_rate");
  const Eigen::Vector3d w = r.vector<3>("tip_joint_weights");
  for (int i = 0; i < 3; ++i) {
    if (!(w[i] > 0)) config::fail(r.pathOf("tip_joint_weights") + "[" + std::to_string(i) + "]", "must be positive");
    c.tip_joint_weights[i] = w[i];
  }
  c.tip_centering_gain = r.nonNegative("tip_centering_gain");
  c.gate_stop_clearance = r.positive("gate_stop_clearance");
  c.gate_slow_clearance = r.positive("gate_slow_clearance");
  if (c.gate_slow_clearance <= c.gate_stop_clearance) {
    config::fail(r.pathOf("gate_slow_clearance"), "must be larger than gate_stop_clearance");
  }
  c.gate_reaction_s = r.nonNegative("gate_reaction_s");
  c.gate_settle_s = r.nonNegative("gate_settle_s");
  c.release_track_scale = r.positive("release_track_scale");
  c.manual_ramp_s = r.positive("manual_ramp_s");
  c.manual_release_s = r.nonNegative("manual_release_s");
  r.finish();
  return c;
}

bool deflected(const JoystickConfig& c, const OperatorInput& in) {
  return in.present && in.axes.cwiseAbs().maxCoeff() > c.neutral_band;
}

ActuatedVectorD shapedAxes(const JoystickConfig& c, const OperatorInput& in) {
  ActuatedVectorD a = ActuatedVectorD::Zero();
  if (!in.present) return a;
  for (int j = 0; j < kActuated; ++j) {
    const double v = std::isfinite(in.axes[j]) ? std::clamp(in.axes[j], -1.0, 1.0) : 0.0;
    a[j] = std::abs(v) <= c.neutral_band ? 0.0 : v;
  }
  return a;
}

ActuatedVectorD manualVelocities(const CraneModel& m, const ActuatedVectorD& axes) {
  ActuatedVectorD u;
  for (int j = 0; j < kActuated; ++j) u[j] = valveToVelocity(m.actuators[j].valve, axes[j]);
  return u;
}

ActuatedVectorD assistVelocities(const CraneModel& m, const ActuatedVectorD& axes) {
  ActuatedVectorD v;
  for (int j = 0; j < kActuated; ++j) v[j] = std::clamp(axes[j], -1.0, 1.0) * m.limits[j].max_velocity;
  return v;
}

namespace {

planning::CubicSpline splineThrough(const std::vector<planning::JointVector5>& knots, double step) {
  std::vector<double> times(knots.size());
  for (std::size_t k = 0; k < knots.size(); ++k) times[k] = step * static_cast<double>(k);
  const std::size_t n = knots.size();
  return planning::CubicSpline::interpolate(times, knots, (knots[1] - knots[0]) / step,
                                            (knots[n - 1] - knots[n - 2]) / step);
}

ActuatedVectorD clampToLimits(const CraneModel& m, ActuatedVectorD q) {
  for (int j = 0; j < kActuated; ++j) q[j] = std::clamp(q[j], m.limits[j].min, m.limits[j].max);
  return q;
}

}  // namespace

planning::CubicSpline jointReference(const CraneModel& m, const ActuatedVectorD& q_actuated,
                                     const ActuatedVectorD& velocity, double step, int steps) {
  std::vector<planning::JointVector5> knots;
  knots.reserve(static_cast<std::size_t>(steps) + 1);
  const ActuatedVectorD start = clampToLimits(m, q_actuated);
  for (int k = 0; k <= std::max(steps, 1); ++k) knots.push_back(clampToLimits(m, start + velocity * (step * k)));
  return splineThrough(knots, step);
}

TipCommand tipCommand(const JoystickConfig& c, const ActuatedVectorD& axes) {
  // DESIGN.md: in tip mode the axes are slew, radial, vertical, rotator, unused.
  TipCommand t;
  t.slew_rate = axes[0] * c.tip_slew_rate;
  t.radial = axes[1] * c.tip_radial_speed;
  t.vertical = axes[2] * c.tip_vertical_speed;
  t.rotator = axes[3] * c.tip_rotator_rate;
  return t;
}

Eigen::Vector2d planeTip(const CraneModel& m, const JointVectorD& q) {
  const BodyFrames<double> f = bodyFrames(m, q);
  const Eigen::Vector3d axis = f.position[kColumnBody];
  const Eigen::Vector3d tip = f.position[kTelescopeBody];
  return {std::hypot(tip.x() - axis.x(), tip.y() - axis.y()), tip.z()};
}

namespace {

// d(r, z)/d(boom, arm, telescope).
Eigen::Matrix<double, 2, 3> planeJacobian(const CraneModel& m, const JointVectorD& q) {
  const BodyFrames<double> f = bodyFrames(m, q);
  Eigen::Vector3d radial = f.position[kTelescopeBody] - f.position[kColumnBody];
  radial.z() = 0;
  if (radial.norm() < 1e-6) radial = f.rotation[kColumnBody].col(0);
  radial.normalize();
  const Eigen::Matrix<double, 6, kJoints> J = pointJacobian(m, q, kTelescopeBody, Eigen::Vector3d::Zero());
  Eigen::Matrix<double, 2, 3> out;
  for (int c = 0; c < 3; ++c) {
    const Eigen::Vector3d v = J.block<3, 1>(0, kBoom + c);
    out(0, c) = radial.dot(v);
    out(1, c) = v.z();
  }
  return out;
}

}  // namespace

TipReference tipReference(const CraneModel& m, const JoystickConfig& c, const JointVectorD& q, const TipCommand& command,
                          double step, int steps, const std::optional<Eigen::Vector2d>& line_origin) {
  steps = std::max(steps, 1);
  constexpr double kVelocityMargin = 0.9;  // of each joint's velocity limit
  constexpr double kDamping = 1e-3;        // damped least squares, (m)^2
  const int joints[3] = {kBoom, kArm, kTelescope};

  JointVectorD qk = q;
  for (int j = 0; j < kActuated; ++j) qk[j] = std::clamp(qk[j], m.limits[j].min, m.limits[j].max);
  qk.tail<kPassive>().setZero();  // the tip does not depend on the sway; keep the plane clean
  Eigen::Vector2d target = planeTip(m, qk);
  const Eigen::Vector2d rate(command.radial, command.vertical);
  if (line_origin && rate.norm() > 1e-9) {
    const Eigen::Vector2d d = rate.normalized();
    target = *line_origin + (target - *line_origin).dot(d) * d;
  }
  double travelled = 0, commanded = 0;

  std::vector<planning::JointVector5> knots;
  knots.reserve(static_cast<std::size_t>(steps) + 1);
  knots.push_back(qk.head<kActuated>());
  for (int k = 0; k < steps; ++k) {
    // Slew and rotator: direct, clipped.
    const double slew_step = std::clamp(command.slew_rate * step, -kVelocityMargin * m.limits[kSlew].max_velocity * step,
                                        kVelocityMargin * m.limits[kSlew].max_velocity * step);
    qk[kSlew] = std::clamp(qk[kSlew] + slew_step, m.limits[kSlew].min, m.limits[kSlew].max);
    const double rot_step = std::clamp(command.rotator * step, -kVelocityMargin * m.limits[kRotator].max_velocity * step,
                                       kVelocityMargin * m.limits[kRotator].max_velocity * step);
    qk[kRotator] = std::clamp(qk[kRotator] + rot_step, m.limits[kRotator].min, m.limits[kRotator].max);

    // Boom, arm, telescope: the tip's target advances on the line; one weighted
    // damped-least-squares step with error feedback per knot.
    const Eigen::Vector2d advance = rate * step;
    commanded += advance.norm();
    std::array<bool, 3> frozen{false, false, false};
    double scale = 1.0;
    Eigen::Vector3d dq = Eigen::Vector3d::Zero();
    for (int attempt = 0; attempt < 4; ++attempt) {
      const Eigen::Matrix<double, 2, 3> J = planeJacobian(m, qk);
      Eigen::Matrix3d Winv = Eigen::Matrix3d::Zero();  // inverse weights: range^2 / weight
      Eigen::Vector3d centering = Eigen::Vector3d::Zero();
      for (int i = 0; i < 3; ++i) {
        const JointLimits& lim = m.limits[joints[i]];
        const double range = lim.max - lim.min;
        Winv(i, i) = frozen[i] ? 0.0 : range * range / c.tip_joint_weights[i];
        centering[i] = frozen[i] ? 0.0 : -c.tip_centering_gain * step * (qk[joints[i]] - 0.5 * (lim.min + lim.max));
      }
      const Eigen::Vector2d error = target + scale * advance - planeTip(m, qk);
      const Eigen::Matrix2d JWJ = J * Winv * J.transpose() + kDamping * Eigen::Matrix2d::Identity();
      const Eigen::Matrix<double, 3, 2> pinv = Winv * J.transpose() * JWJ.inverse();
      const Eigen::Matrix3d null_space = Eigen::Matrix3d::Identity() - pinv * J;
      dq = pinv * error + null_space * centering;  // a frozen joint's row of both is zero
      // Velocity limits: travel the line more slowly rather than leave it.
      double worst = 1.0;
      for (int i = 0; i < 3; ++i) {
        const double cap = kVelocityMargin * m.limits[joints[i]].max_velocity * step;
        if (std::abs(dq[i]) > cap) worst = std::min(worst, cap / std::abs(dq[i]));
      }
      // Position limits: freeze a joint that would pass its limit and solve again.
      bool froze = false;
      for (int i = 0; i < 3; ++i) {
        const JointLimits& lim = m.limits[joints[i]];
        const double next = qk[joints[i]] + dq[i];
        if (!frozen[i] && (next < lim.min || next > lim.max)) {
          frozen[i] = true;
          froze = true;
        }
      }
      if (froze) continue;
      if (worst < 1.0 - 1e-9) {
        scale *= worst;
        continue;
      }
      break;
    }
    for (int i = 0; i < 3; ++i) {
      const JointLimits& lim = m.limits[joints[i]];
      const double cap = kVelocityMargin * lim.max_velocity * step;
      qk[joints[i]] = std::clamp(qk[joints[i]] + std::clamp(dq[i], -cap, cap), lim.min, lim.max);
    }
    // The target moves on only as far as the tip could follow it along the line.
    const Eigen::Vector2d reached = planeTip(m, qk);
    const double along = advance.norm() > 1e-12 ? std::clamp((reached - target).dot(advance) / advance.squaredNorm(), 0.0, 1.0) : 0.0;
    target += along * advance;
    travelled += along * advance.norm();
    knots.push_back(qk.head<kActuated>());
  }
  TipReference out;
  out.spline = splineThrough(knots, step);
  out.line_fraction = commanded > 1e-12 ? std::clamp(travelled / commanded, 0.0, 1.0) : 1.0;
  return out;
}

namespace {

// Per link: min over its spheres of the field's distance minus the radius.
std::array<double, kLinks> linkClearance(const CraneModel& m, const perception::DistanceFieldSnapshot& field,
                                         const JointVectorD& q) {
  const auto c = linkClearances(collisionSpheres(m, q), [&](const Eigen::Vector3d& p) { return field.distance(p); });
  std::array<double, kLinks> out;
  for (int link = 0; link < kLinks; ++link) out[link] = c[link].value;
  return out;
}

struct Rollout {
  std::array<double, kLinks> min_clearance;
};

// Hold `command` for the reaction time, then ramp every joint's command to zero at its
// acceleration limit, then keep watching for the settle time.
Rollout rollout(const CraneModel& m, const JoystickConfig& c, const StateVectorD& x0, const ActuatedVectorD& command,
                const perception::DistanceFieldSnapshot& field, double step) {
  Rollout r;
  r.min_clearance.fill(std::numeric_limits<double>::infinity());
  StateVectorD x = x0;
  InputVectorD u = command;
  double t = 0, settled_for = 0;
  constexpr double kMaxTime = 12.0;  // s; a bound, never reached with sane limits
  while (t < kMaxTime && settled_for < c.gate_settle_s) {
    if (t >= c.gate_reaction_s - 1e-9) {
      for (int j = 0; j < kActuated; ++j) {
        const double dv = m.limits[j].max_acceleration * step;
        u[j] = std::abs(u[j]) <= dv ? 0.0 : u[j] - std::copysign(dv, u[j]);
      }
    }
    x = discreteStep(m, x, u, step);
    t += step;
    const std::array<double, kLinks> cl = linkClearance(m, field, x.head<kJoints>());
    for (int link = 0; link < kLinks; ++link) r.min_clearance[link] = std::min(r.min_clearance[link], cl[link]);
    if (t >= c.gate_reaction_s && u.cwiseAbs().maxCoeff() == 0.0) settled_for += step;
  }
  return r;
}

}  // namespace

GateResult manualGate(const CraneModel& m, const JoystickConfig& c, const StateVectorD& x,
                      const ActuatedVectorD& command, const perception::DistanceFieldSnapshot* field, double step) {
  GateResult g;
  if (!field) {
    g.braking_safe = false;
    return g;
  }
  const std::array<double, kLinks> now = linkClearance(m, *field, x.head<kJoints>());
  constexpr double kTolerance = 0.01;  // m: the field's interpolation, not an approach
  // Judges one scale: allowed, and the rollout's least clearance over the links it closes in on.
  const auto judge = [&](double s, double& least, int& link_out) {
    const Rollout r = rollout(m, c, x, s * command, *field, step);
    least = std::numeric_limits<double>::infinity();
    link_out = -1;
    bool ok = true;
    for (int link = 0; link < kLinks; ++link) {
      const double floor = std::min(c.gate_stop_clearance, now[link]) - kTolerance;
      if (r.min_clearance[link] < floor) ok = false;
      if (r.min_clearance[link] < now[link] - kTolerance && r.min_clearance[link] < least) {
        least = r.min_clearance[link];
        link_out = link;
      }
    }
    if (std::isfinite(least)) {
      const double slow = std::clamp((least - c.gate_stop_clearance) / (c.gate_slow_clearance - c.gate_stop_clearance),
                                     0.0, 1.0);
      if (s > slow + 1e-9) ok = false;
    }
    return ok;
  };
  double least = 0;
  int link = -1;
  if (judge(1.0, least, link)) {
    g.scale = 1.0;
    g.min_clearance = least;
    g.limiting_link = -1;
    return g;
  }
  g.limiting_link = link;
  double lo = 0.0, hi = 1.0;
  double lo_least = 0;
  int lo_link = link;
  if (!judge(0.0, lo_least, lo_link)) {
    g.scale = 0.0;
    g.braking_safe = false;
    g.min_clearance = lo_least;
    g.limiting_link = lo_link;
    return g;
  }
  for (int i = 0; i < 7; ++i) {  // to 1/128 of full stick
    const double mid = 0.5 * (lo + hi);
    double mid_least = 0;
    int mid_link = -1;
    if (judge(mid, mid_least, mid_link)) {
      lo = mid;
      lo_least = mid_least;
    } else {
      hi = mid;
      g.limiting_link = mid_link >= 0 ? mid_link : g.limiting_link;
    }
  }
  g.scale = lo;
  g.min_clearance = lo_least;
  return g;
}

}  // namespace craneassist::assist
