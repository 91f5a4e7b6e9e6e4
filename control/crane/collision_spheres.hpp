// The crane's collision geometry as sphere sets (DESIGN.md): boom, arm (the fixed outer
// section plus the exposed telescope, whose sphere count grows with the extension at
// constant spacing) and gripper (link, rotator and grapple spheres from crane.json).
// The signed distance of a link is min over its spheres of EDF(center) - radius.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include "control/crane/kinematics.hpp"
#include "control/crane/parameters.hpp"

namespace craneassist::crane {

enum Link : int { kBoomLink, kArmLink, kGripperLink, kLinks };
inline constexpr std::array<const char*, kLinks> kLinkNames = {"boom", "arm", "gripper"};
inline constexpr int kMaxSpheresPerLink = 48;

template <class Scalar>
struct SphereSet {
  std::array<std::array<Vector3<Scalar>, kMaxSpheresPerLink>, kLinks> center;
  std::array<std::array<double, kMaxSpheresPerLink>, kLinks> radius{};
  std::array<int, kLinks> count{};
};

// A link's clearance to whatever `distance` measures (the effective field, the not-known-
// free one, the true scene): the least of its spheres' distance minus radius, and which
// sphere that is. The one definition for the navigator, the gate, the status and the
// runner (the MPC's batched evaluation computes the same per stage).
struct LinkClearance {
  double value = std::numeric_limits<double>::infinity();  // m; infinity for a link without spheres
  int sphere = -1;                                        // index into the link's spheres
};
template <class Distance>
std::array<LinkClearance, kLinks> linkClearances(const SphereSet<double>& s, const Distance& distance) {
  std::array<LinkClearance, kLinks> out;
  for (int link = 0; link < kLinks; ++link) {
    for (int k = 0; k < s.count[link]; ++k) {
      const double c = distance(s.center[link][k]) - s.radius[link][k];
      if (c < out[link].value) out[link] = {c, k};
    }
  }
  return out;
}

inline int boomSphereCount(const CraneModel& m) {
  return static_cast<int>(std::ceil(m.boom_length / m.collision.boom_spacing - 1e-9)) + 1;
}
inline int armSphereCount(const CraneModel& m) {
  return static_cast<int>(std::ceil(m.arm_length / m.collision.arm_spacing - 1e-9)) + 1;
}
// Spheres on the exposed telescope: anchored at the tip, one per spacing back to the arm's end.
inline int telescopeSphereCount(const CraneModel& m, double extension) {
  // A measured or iterated extension outside the stroke is clamped to it (never more
  // spheres than the capacity validated at load time; NaN counts as retracted).
  extension = std::min(extension, m.limits[kTelescope].max);
  if (!(extension > 1e-9)) return 0;
  return static_cast<int>(std::ceil(extension / m.collision.telescope_spacing - 1e-9));
}
// Checked when the model is loaded (collision_spheres.cpp): every set fits its array.
void validateSphereCapacity(const CraneModel& m);

namespace detail {
template <class Scalar>
double valueOf(const Scalar& s) {
  if constexpr (std::is_arithmetic_v<Scalar>) return s;
  else return s.value();
}
}  // namespace detail

template <class Scalar>
SphereSet<Scalar> collisionSpheres(const CraneModel& m, const JointVector<Scalar>& q) {
  const BodyFrames<Scalar> f = bodyFrames(m, q);
  SphereSet<Scalar> s;
  const CollisionModel& c = m.collision;
  // Boom: evenly from pivot to the arm pivot, spacing at most boom_spacing.
  const int nb = boomSphereCount(m);
  for (int k = 0; k < nb; ++k) {
    const Eigen::Vector3d p(m.boom_length * k / (nb - 1), 0, 0);
    s.center[kBoomLink][k] = pointInWorld(f, kBoomBody, p);
    s.radius[kBoomLink][k] = c.boom_radius;
  }
  s.count[kBoomLink] = nb;
  // Arm: the fixed outer section, then the telescope's exposed part.
  int na = armSphereCount(m);
  for (int k = 0; k < na; ++k) {
    const Eigen::Vector3d p(m.arm_length * k / (na - 1), 0, 0);
    s.center[kArmLink][k] = pointInWorld(f, kArmBody, p);
    s.radius[kArmLink][k] = c.arm_radius;
  }
  const int nt = telescopeSphereCount(m, detail::valueOf(q[kTelescope]));
  for (int k = 0; k < nt; ++k) {
    const Eigen::Vector3d p(-c.telescope_spacing * k, 0, 0);
    s.center[kArmLink][na + k] = pointInWorld(f, kTelescopeBody, p);
    s.radius[kArmLink][na + k] = c.telescope_radius;
  }
  s.count[kArmLink] = na + nt;
  // Gripper: configured spheres on the link and the grapple.
  const int ng = static_cast<int>(c.gripper.size());
  for (int k = 0; k < ng; ++k) {
    s.center[kGripperLink][k] = pointInWorld(f, c.gripper[k].body, c.gripper[k].center);
    s.radius[kGripperLink][k] = c.gripper[k].radius;
  }
  s.count[kGripperLink] = ng;
  return s;
}

// Where sphere k of a link is fixed: its body and the centre in that body's frame (the
// same placement as collisionSpheres; `extension` is the telescope's, for the arm).
// With pointJacobian this gives the centre's Jacobian without differentiating the set.
struct SphereAnchor {
  int body = kBoomBody;
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
};
inline SphereAnchor sphereAnchor(const CraneModel& m, int link, int k) {
  const CollisionModel& c = m.collision;
  if (link == kBoomLink) {
    const int nb = boomSphereCount(m);
    return {kBoomBody, Eigen::Vector3d(m.boom_length * k / (nb - 1), 0, 0)};
  }
  if (link == kArmLink) {
    const int na = armSphereCount(m);
    if (k < na) return {kArmBody, Eigen::Vector3d(m.arm_length * k / (na - 1), 0, 0)};
    return {kTelescopeBody, Eigen::Vector3d(-c.telescope_spacing * (k - na), 0, 0)};
  }
  return {c.gripper[k].body, c.gripper[k].center};
}

}  // namespace craneassist::crane
