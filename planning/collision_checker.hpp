// Clearance of the crane's links for the planner: min over a link's spheres of
// distance(centre) - radius, against any source of distances. The planner runs on the
// perception's distance-field snapshot; tests verify plans on the scene's exact geometry.
#pragma once

#include <algorithm>
#include <array>
#include <memory>

#include "control/crane/collision_spheres.hpp"
#include "control/crane/parameters.hpp"
#include "perception/distance_field_snapshot.hpp"
#include "perception/scene.hpp"

namespace craneassist::planning {

// Distance (m) from a point to the nearest obstacle.
class DistanceSource {
 public:
  virtual ~DistanceSource() = default;
  virtual double distance(const Eigen::Vector3d& point) const = 0;
};

// The perception's field (what the planner sees in operation).
class SnapshotDistance final : public DistanceSource {
 public:
  explicit SnapshotDistance(std::shared_ptr<const perception::DistanceFieldSnapshot> snapshot)
      : snapshot_(std::move(snapshot)) {}
  double distance(const Eigen::Vector3d& p) const override { return snapshot_->distance(p); }

 private:
  std::shared_ptr<const perception::DistanceFieldSnapshot> snapshot_;
};

// The same snapshot's distance to occupied space alone, unobserved space counted free:
// what a path would meet if everything not yet seen turned out to be empty.
class OccupiedSnapshotDistance final : public DistanceSource {
 public:
  explicit OccupiedSnapshotDistance(std::shared_ptr<const perception::DistanceFieldSnapshot> snapshot)
      : snapshot_(std::move(snapshot)) {}
  double distance(const Eigen::Vector3d& p) const override { return snapshot_->occupiedDistance(p); }

 private:
  std::shared_ptr<const perception::DistanceFieldSnapshot> snapshot_;
};

// The scene's true geometry at time t (ground and the obstacles that exist then).
class SceneDistance final : public DistanceSource {
 public:
  SceneDistance(perception::Scene scene, double t) : scene_(std::move(scene)), t_(t) {}
  double distance(const Eigen::Vector3d& p) const override {
    return perception::distanceToScene(scene_, p, t_).distance;
  }

 private:
  perception::Scene scene_;
  double t_;
};

using LinkClearance = std::array<double, crane::kLinks>;  // boom, arm, gripper (m)

// The full joint vector of actuated joints with the gripper hanging straight (how the
// planners see the crane: the sway is the MPC's business).
inline crane::JointVectorD hanging(const crane::ActuatedVectorD& q_actuated) {
  crane::JointVectorD q = crane::JointVectorD::Zero();
  q.head<crane::kActuated>() = q_actuated;
  return q;
}

inline LinkClearance linkClearance(const crane::CraneModel& m, const DistanceSource& d, const crane::JointVectorD& q) {
  const crane::SphereSet<double> s = crane::collisionSpheres(m, q);
  LinkClearance out;
  for (int link = 0; link < crane::kLinks; ++link) {
    double best = 1e9;
    for (int k = 0; k < s.count[link]; ++k) best = std::min(best, d.distance(s.center[link][k]) - s.radius[link][k]);
    out[link] = best;
  }
  return out;
}

// Clearance demanded of each link along a plan: the configured one, relaxed where the
// start or the goal themselves sit closer (a gripper lowered onto a log pile).
inline LinkClearance relaxedThresholds(double clearance, const LinkClearance& at_start, const LinkClearance& at_goal) {
  LinkClearance t;
  for (int link = 0; link < crane::kLinks; ++link) {
    t[link] = std::min({clearance, at_start[link] - 1e-3, at_goal[link] - 1e-3});
  }
  return t;
}

// Whether a plan's smallest clearances per link go into an obstacle beyond what the
// start (or goal) itself already does.
inline bool touchesObstacle(const LinkClearance& along_plan, const LinkClearance& thresholds) {
  for (int link = 0; link < crane::kLinks; ++link) {
    if (along_plan[link] < std::min(0.0, thresholds[link])) return true;
  }
  return false;
}

}  // namespace craneassist::planning
