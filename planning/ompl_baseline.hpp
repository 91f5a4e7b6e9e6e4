// The peer the planner is measured against: OMPL's RRT-Connect with path simplification
// (shortcutting) in the same five-joint space with the same collision checker, then
// time-parameterised under the same limits (a C2 spline through the waypoints, scaled to
// the smallest duration that meets velocity, acceleration and pump-flow limits at every
// densely checked sample). OMPL's headers stay in the .cpp.
#pragma once

#include "planning/vpsto_planner.hpp"

namespace craneassist::planning {

struct OmplOptions {
  double time_budget = 1.0;     // s for OMPL's solve
  std::uint64_t seed = 1;
  double clearance = 0.15;      // m, as PlannerOptions::clearance
  double sample_fraction = 0.5;
};

// Same result type as the planner; `iterations` holds the number of waypoints.
PlanResult planWithOmpl(const crane::CraneModel& model, const DistanceSource& distances,
                        const crane::JointVectorD& start, const crane::JointVectorD& goal,
                        const OmplOptions& options = {});

}  // namespace craneassist::planning
