#include "control/crane/inverse_kinematics.hpp"

#include <cmath>
#include <limits>
#include <numbers>
#include <optional>

#include "control/crane/collision_spheres.hpp"
#include "control/crane/dynamics.hpp"
#include "control/crane/kinematics.hpp"

namespace craneassist::crane {

const char* toString(IkFailure f) {
  switch (f) {
    case IkFailure::kNone: return "none";
    case IkFailure::kOutOfReach: return "out_of_reach";
    case IkFailure::kBelowGround: return "below_ground";
    case IkFailure::kJointLimit: return "joint_limit";
  }
  return "unknown";
}

namespace {

constexpr double kTwoPi = 2 * std::numbers::pi;

bool within(const JointLimits& l, double v) { return v >= l.min - 1e-12 && v <= l.max + 1e-12; }

// The equivalent of angle a (mod 2 pi) inside the limits that is nearest to `near`.
std::optional<double> nearestEquivalent(double a, double near, const JointLimits& l) {
  std::optional<double> best;
  const double base = a + kTwoPi * std::round((near - a) / kTwoPi);
  for (int k = -2; k <= 2; ++k) {
    const double c = base + kTwoPi * k;
    if (within(l, c) && (!best || std::abs(c - near) < std::abs(*best - near))) best = c;
  }
  return best;
}

struct PlanarCandidate {
  double boom, arm, telescope, cost;
};

// Outcome of the search over the telescope for one tip target in the crane's plane.
struct PlanarSearch {
  std::optional<PlanarCandidate> best;
  bool any_geometric = false;     // some extension reaches the point
  bool any_within_limits = false; // ... with boom and arm inside their limits
};

class PlanarSolver {
 public:
  PlanarSolver(const CraneModel& m, const JointVectorD& seed, const IkOptions& opt, double slew)
      : m_(m), seed_(seed), opt_(opt), slew_(slew) {}

  // The tip at (rho, z) in the column frame's x-z plane.
  PlanarSearch solve(double rho, double z) {
    PlanarSearch out;
    const double px = rho - m_.boom_pivot.x(), pz = z - m_.boom_pivot.z();
    const JointLimits& tl = m_.limits[kTelescope];
    constexpr int kGrid = 160;
    int best_k = -1, best_branch = 0;
    for (int k = 0; k <= kGrid; ++k) {
      const double t = tl.min + (tl.max - tl.min) * k / kGrid;
      for (int branch : {-1, 1}) {
        const auto c = evaluate(px, pz, t, branch, out);
        if (c && (!out.best || c->cost < out.best->cost)) {
          out.best = c;
          best_k = k;
          best_branch = branch;
        }
      }
    }
    if (!out.best) return out;
    // Golden-section refinement of the extension around the best grid point.
    double lo = tl.min + (tl.max - tl.min) * std::max(best_k - 1, 0) / kGrid;
    double hi = tl.min + (tl.max - tl.min) * std::min(best_k + 1, kGrid) / kGrid;
    const double g = (std::sqrt(5.0) - 1) / 2;
    PlanarSearch scratch;
    for (int it = 0; it < 40; ++it) {
      const double a = hi - g * (hi - lo), b = lo + g * (hi - lo);
      const auto ca = evaluate(px, pz, a, best_branch, scratch);
      const auto cb = evaluate(px, pz, b, best_branch, scratch);
      const double fa = ca ? ca->cost : std::numeric_limits<double>::infinity();
      const double fb = cb ? cb->cost : std::numeric_limits<double>::infinity();
      if (fa < fb) hi = b; else lo = a;
      if (ca && ca->cost < out.best->cost) out.best = ca;
      if (cb && cb->cost < out.best->cost) out.best = cb;
    }
    return out;
  }

 private:
  std::optional<PlanarCandidate> evaluate(double px, double pz, double extension, int branch, PlanarSearch& flags) {
    const double l1 = m_.boom_length, la = m_.arm_length + extension;
    const double c2 = (px * px + pz * pz - l1 * l1 - la * la) / (2 * l1 * la);
    if (c2 < -1 || c2 > 1) return std::nullopt;
    flags.any_geometric = true;
    const double arm = branch * std::acos(c2);
    const double boom = std::atan2(pz, px) - std::atan2(la * std::sin(arm), l1 + la * std::cos(arm));
    if (!within(m_.limits[kBoom], boom) || !within(m_.limits[kArm], arm)) return std::nullopt;
    flags.any_within_limits = true;
    if (!aboveGround(boom, arm, extension)) return std::nullopt;
    const auto term = [&](int i, double v) {
      const double r = (v - seed_[i]) / (m_.limits[i].max - m_.limits[i].min);
      return r * r;
    };
    return PlanarCandidate{boom, arm, extension, term(kBoom, boom) + term(kArm, arm) + term(kTelescope, extension)};
  }

  bool aboveGround(double boom, double arm, double extension) const {
    JointVectorD q = JointVectorD::Zero();
    q[kSlew] = slew_;
    q[kBoom] = boom;
    q[kArm] = arm;
    q[kTelescope] = extension;
    const SphereSet<double> s = collisionSpheres(m_, q);
    for (int link : {kBoomLink, kArmLink}) {
      for (int k = 0; k < s.count[link]; ++k) {
        if (s.center[link][k].z() - s.radius[link][k] < opt_.ground_z + opt_.ground_clearance) return false;
      }
    }
    return true;
  }

  const CraneModel& m_;
  const JointVectorD& seed_;
  const IkOptions& opt_;
  double slew_;
};

IkResult failure(IkFailure f, std::string message) {
  IkResult r;
  r.failure = f;
  r.message = std::move(message);
  return r;
}

}  // namespace

IkResult solveInverseKinematics(const CraneModel& m, const GripperPose& target_in, const JointVectorD& seed,
                                const IkOptions& opt) {
  if (!std::isfinite(target_in.x) || !std::isfinite(target_in.y) || !std::isfinite(target_in.z) ||
      !std::isfinite(target_in.yaw)) {
    return failure(IkFailure::kOutOfReach, "the target pose is not a finite number");
  }
  const GripperPose target{target_in.x, target_in.y, target_in.z, wrapAngle(target_in.yaw)};
  const Eigen::Vector3d goal(target.x, target.y, target.z);
  JointVectorD q = seed;
  q[kSwayPitch] = q[kSwayRoll] = 0;
  q[kSlew] = std::atan2(target.y, target.x);
  q[kRotator] = target.yaw - q[kSlew];

  // Gripper below the ground: its lowest sphere hanging straight at the target.
  {
    const SphereSet<double> s = collisionSpheres(m, q);
    const Eigen::Vector3d tcp_now = tcpPosition(m, q);
    double lowest = std::numeric_limits<double>::infinity();
    for (int k = 0; k < s.count[kGripperLink]; ++k) {
      lowest = std::min(lowest, s.center[kGripperLink][k].z() - s.radius[kGripperLink][k] - tcp_now.z());
    }
    if (target.z + lowest < opt.ground_z + opt.ground_clearance) {
      return failure(IkFailure::kBelowGround, "the gripper would be below the ground at this height");
    }
  }

  IkResult result;
  for (int iter = 0; iter < 20; ++iter) {
    // Where the tip must be: the goal minus the current tip-to-grapple offset (the
    // offset depends on the slew, the rotator and the equilibrium sway: iterate).
    const BodyFrames<double> f = bodyFrames(m, q);
    const Eigen::Vector3d offset = pointInWorld(f, kGripperBody, m.tcp) - f.position[kTelescopeBody];
    const Eigen::Vector3d tip = goal - offset;
    const double by = m.boom_pivot.y();
    const double horizontal2 = tip.x() * tip.x() + tip.y() * tip.y();
    if (horizontal2 <= by * by + 1e-6) {
      return failure(IkFailure::kOutOfReach, "the target is at the slewing column");
    }
    const double rho = std::sqrt(horizontal2 - by * by);
    const auto slew = nearestEquivalent(std::atan2(tip.y(), tip.x()) - std::atan2(by, rho), seed[kSlew], m.limits[kSlew]);
    if (!slew) return failure(IkFailure::kJointLimit, "the target's direction is beyond the slewing range");

    PlanarSolver planar(m, seed, opt, *slew);
    const PlanarSearch s = planar.solve(rho, tip.z());
    if (!s.best) {
      if (!s.any_geometric) return failure(IkFailure::kOutOfReach, "the target is out of the crane's reach");
      if (!s.any_within_limits) return failure(IkFailure::kJointLimit, "reaching the target needs boom or arm angles beyond their limits");
      return failure(IkFailure::kBelowGround, "reaching the target would put the boom or arm below the ground");
    }
    q[kSlew] = *slew;
    q[kBoom] = s.best->boom;
    q[kArm] = s.best->arm;
    q[kTelescope] = s.best->telescope;
    // Rotator: correct by the achieved yaw error (exact when hanging straight).
    const PassiveVectorD rest = passiveEquilibrium(m, q.head<kActuated>());
    q.tail<kPassive>() = rest;
    const GripperPose now = gripperPose(m, q);
    const auto rotator = nearestEquivalent(q[kRotator] + wrapAngle(target.yaw - now.yaw), seed[kRotator], m.limits[kRotator]);
    if (!rotator) return failure(IkFailure::kJointLimit, "the target yaw is beyond the rotator's range");
    q[kRotator] = *rotator;
    q.tail<kPassive>() = passiveEquilibrium(m, q.head<kActuated>());

    const GripperPose achieved = gripperPose(m, q);
    result.position_error = (Eigen::Vector3d(achieved.x, achieved.y, achieved.z) - goal).norm();
    result.yaw_error = std::abs(wrapAngle(achieved.yaw - target.yaw));
    if (result.position_error < 1e-9 && result.yaw_error < 1e-9) break;
  }
  if (result.position_error > 1e-4 || result.yaw_error > 1e-4) {
    return failure(IkFailure::kOutOfReach, "no configuration places the hanging gripper at the target (iteration did not converge)");
  }
  result.ok = true;
  result.q = q;
  return result;
}

}  // namespace craneassist::crane
