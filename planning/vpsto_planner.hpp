// PFRC-VP-STO (ecker:2025, after VP-STO by Jankowski et al.): a near time-optimal global
// plan in the five actuated joints from the current configuration to the IK target of a 4D
// gripper pose, respecting joint velocity and acceleration limits and the pump's flow
// limit, kept clear of obstacles on a distance source (the EDF snapshot in operation).
//
// The trajectory is the minimum-acceleration cubic spline through `via_points` via-points
// in normalised time with zero boundary velocities; its duration T is the smallest that
// meets every limit at the evaluation points (the pump limit acts like a velocity limit:
// Q = Q^(s) / T). CMA-ES searches the via-points, whitened by the spline's prior
// covariance, minimising T + collision cost + joint-limit cost; the collision weights
// decrease outward along the chain (boom, arm, gripper). Anytime: the best collision-free
// candidate so far is returned when the time budget runs out.
//
// The gripper hangs straight along the plan (the sway is the MPC's business).
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <string>

#include "control/crane/parameters.hpp"
#include "control/crane/types.hpp"
#include "planning/collision_checker.hpp"
#include "planning/cubic_spline.hpp"

namespace craneassist::planning {

// kCancelled: PlannerOptions::cancel was raised while planning; no stop reason, the caller
// asked for it (a newer request, a stop).
enum class PlanError { kNone, kGoalUnreachable, kNoCollisionFreePath, kCancelled };
const char* toString(PlanError e);  // goal_unreachable, no_collision_free_path (DESIGN.md), cancelled

struct PlannerOptions {
  int via_points = 6;
  int population = 50;
  double sigma = 1.0;
  std::uint64_t seed = 1;
  double time_budget = 1.0;        // s of planning, anytime
  int max_iterations = 300;        // per CMA-ES run
  int restarts = 2;                // further runs with other seeds after a run stalls
  int stall_iterations = 15;       // a run ends after this many iterations without
  double stall_gain = 0.003;       // ... this relative gain
  int evaluation_points = 40;      // along the spline during the search (limits)
  int collision_stride = 2;        // clearance at every n-th of them (the result is checked densely)
  double clearance = 0.15;         // m every sphere must keep on the distance source
  std::array<double, crane::kLinks> collision_weights{1e5, 1e4, 1e3};  // boom, arm, gripper
  double joint_limit_weight = 1e4;
  double sample_fraction = 0.5;    // final check: no sphere moves more than this fraction of its radius between samples
  double ground_z = 0.0;           // for the inverse kinematics
  // Raised by another thread: the plan ends within one candidate's evaluation with
  // PlanError::kCancelled. Null: never cancelled.
  const std::atomic<bool>* cancel = nullptr;
};

// Options under which the search neither converges nor stalls out, so that it runs out
// `budget_s`: for measuring what ends a plan early (a cancellation), not for planning.
PlannerOptions budgetBoundSearch(double budget_s);

struct PlanResult {
  bool ok = false;
  PlanError error = PlanError::kNone;
  std::string message;
  CubicSpline reference;           // actuated joints over time
  crane::JointVectorD goal = crane::JointVectorD::Zero();  // IK target, hanging at rest
  double duration = 0;             // s
  double planning_time = 0;        // s
  double min_clearance = 0;        // m, on the distance source, along the whole plan
  int iterations = 0, evaluations = 0;
  // The path is clear of occupied space but passes through space no sensor has seen yet
  // (planObserved): a way to follow only as far as known-free space reaches, looking.
  bool provisional = false;
  // The search's best plan dipped into an obstacle between its collision samples, and a
  // second search with dense samples was run from it (ok says whether that one passed).
  bool dense_search = false;
};

// Plans from `start` (the gripper's sway is ignored) to the gripper pose. The target is the
// IK solution nearest to the start; when that one collides, the nearest collision-free
// member of the redundant family (other telescope extensions) is taken.
PlanResult planToPose(const crane::CraneModel& model, const DistanceSource& distances, const crane::JointVectorD& start,
                      const crane::GripperPose& goal, const PlannerOptions& options = {});

// Plans on the snapshot as the crane must move in it (planToPose on its effective
// distance). Where no path is found there and the snapshot tracks observed space, plans
// again with unobserved space counted free: a path found then is returned `provisional`,
// a way that only unobserved space blocks. The MPC, which keeps out of unobserved space,
// follows it up to the border while the sensors look; the navigator plans again from
// there (DESIGN.md, "Observed space"). Without a not-known-free field: planToPose.
PlanResult planObserved(const crane::CraneModel& model, std::shared_ptr<const perception::DistanceFieldSnapshot> snapshot,
                        const crane::JointVectorD& start, const crane::GripperPose& goal,
                        const PlannerOptions& options = {});

// Plans to an actuated-joint target (the re-planning entry point uses the same target).
// A start marginally outside a joint limit (measurement noise at an end stop) or closer
// to an obstacle than the required clearance (a gripper resting on a log pile) is
// accepted: the limits and clearances demanded are relaxed to what the start has.
PlanResult planToConfiguration(const crane::CraneModel& model, const DistanceSource& distances,
                               const crane::JointVectorD& start, const crane::JointVectorD& goal,
                               const PlannerOptions& options = {});

// Independent checks of a finished reference, sampled densely (used by tests and OMPL's
// baseline too): worst ratio of |velocity| / limit, |acceleration| / limit and pump flow /
// Q_max over all joints and samples, and the smallest clearance.
struct TrajectoryCheck {
  double velocity_ratio = 0, acceleration_ratio = 0, flow_ratio = 0;
  double min_clearance = 1e9;
  LinkClearance link_clearance{1e9, 1e9, 1e9};  // per link (boom, arm, gripper)
  int samples = 0;
};
TrajectoryCheck checkTrajectory(const crane::CraneModel& model, const DistanceSource& distances,
                                const CubicSpline& reference, double sample_fraction = 0.5);

}  // namespace craneassist::planning
