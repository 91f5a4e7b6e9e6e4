#include "planning/ompl_baseline.hpp"

#include <chrono>
#include <cmath>

#include <ompl/base/spaces/RealVectorStateSpace.h>
#include <ompl/geometric/SimpleSetup.h>
#include <ompl/geometric/planners/rrt/RRTConnect.h>
#include <ompl/util/Console.h>
#include <ompl/util/RandomNumbers.h>

namespace craneassist::planning {

namespace ob = ompl::base;
namespace og = ompl::geometric;
using crane::kActuated;

namespace {

// OMPL works in joints scaled by their velocity limits: a straight segment's length is
// then the time a single saturated joint needs, so shortcutting shortens time.
struct Scaling {
  JointVector5 v_max;
  explicit Scaling(const crane::CraneModel& m) {
    for (int i = 0; i < kActuated; ++i) v_max[i] = m.limits[i].max_velocity;
  }
};

}  // namespace

PlanResult planWithOmpl(const crane::CraneModel& m, const DistanceSource& d, const crane::JointVectorD& start,
                        const crane::JointVectorD& goal, const OmplOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  const auto elapsed = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
  PlanResult r;
  r.goal = goal;
  ompl::msg::setLogLevel(ompl::msg::LOG_NONE);
  ompl::RNG::setSeed(o.seed);

  const Scaling scale(m);
  const JointVector5 qs = start.head<kActuated>(), qg = goal.head<kActuated>();
  const LinkClearance at_start = linkClearance(m, d, hanging(qs)), at_goal = linkClearance(m, d, hanging(qg));
  const LinkClearance threshold = relaxedThresholds(o.clearance, at_start, at_goal);

  auto space = std::make_shared<ob::RealVectorStateSpace>(kActuated);
  ob::RealVectorBounds bounds(kActuated);
  for (int i = 0; i < kActuated; ++i) {
    bounds.setLow(i, m.limits[i].min / scale.v_max[i]);
    bounds.setHigh(i, m.limits[i].max / scale.v_max[i]);
  }
  space->setBounds(bounds);
  og::SimpleSetup setup(space);
  const auto toJoints = [&](const ob::State* s) {
    const auto* v = s->as<ob::RealVectorStateSpace::StateType>();
    JointVector5 q;
    for (int i = 0; i < kActuated; ++i) q[i] = v->values[i] * scale.v_max[i];
    return q;
  };
  setup.setStateValidityChecker([&](const ob::State* s) {
    const LinkClearance c = linkClearance(m, d, hanging(toJoints(s)));
    for (int link = 0; link < crane::kLinks; ++link) {
      if (c[link] < threshold[link]) return false;
    }
    return true;
  });
  // Motion checks every 0.2 % of the space's extent (about 0.02 s of saturated motion).
  setup.getSpaceInformation()->setStateValidityCheckingResolution(0.002);
  ob::ScopedState<> from(space), to(space);
  for (int i = 0; i < kActuated; ++i) {
    from[i] = qs[i] / scale.v_max[i];
    to[i] = qg[i] / scale.v_max[i];
  }
  setup.setStartAndGoalStates(from, to);
  setup.setPlanner(std::make_shared<og::RRTConnect>(setup.getSpaceInformation()));
  const ob::PlannerStatus status = setup.solve(o.time_budget);
  if (status != ob::PlannerStatus::EXACT_SOLUTION) {
    r.error = PlanError::kNoCollisionFreePath;
    r.message = "OMPL found no path";
    r.planning_time = elapsed();
    return r;
  }
  setup.simplifySolution(std::max(0.05, o.time_budget - elapsed()));
  og::PathGeometric path = setup.getSolutionPath();

  // Time-parameterise: knots at times proportional to the scaled segment lengths, C2 spline
  // with zero end velocities, stretched until every limit holds; densify the path when the
  // spline's rounding of corners would leave the checked polyline's clearance.
  for (int attempt = 0; attempt < 4; ++attempt) {
    std::vector<JointVector5> knots;
    std::vector<double> times;
    double t = 0;
    for (std::size_t i = 0; i < path.getStateCount(); ++i) {
      const JointVector5 q = toJoints(path.getState(i));
      if (!knots.empty()) {
        const double step = (q - knots.back()).cwiseQuotient(scale.v_max).cwiseAbs().maxCoeff();
        if (step < 1e-9) continue;
        t += step;
      }
      knots.push_back(q);
      times.push_back(t);
    }
    if (knots.size() < 2) {
      r.error = PlanError::kNoCollisionFreePath;
      r.message = "OMPL returned a degenerate path";
      r.planning_time = elapsed();
      return r;
    }
    CubicSpline spline = CubicSpline::interpolate(times, knots, JointVector5::Zero(), JointVector5::Zero());
    TrajectoryCheck c = checkTrajectory(m, d, spline, o.sample_fraction);
    const double stretch = std::max({c.velocity_ratio, std::sqrt(c.acceleration_ratio), c.flow_ratio});
    for (double& ti : times) ti *= stretch * (1 + 1e-9);
    spline = CubicSpline::interpolate(times, knots, JointVector5::Zero(), JointVector5::Zero());
    c = checkTrajectory(m, d, spline, o.sample_fraction);
    if (!touchesObstacle(c.link_clearance, threshold)) {
      r.ok = true;
      r.reference = std::move(spline);
      r.duration = r.reference.duration();
      r.min_clearance = c.min_clearance;
      r.iterations = static_cast<int>(knots.size());
      r.planning_time = elapsed();
      return r;
    }
    path.interpolate(static_cast<unsigned>(path.getStateCount() * 2));
  }
  r.error = PlanError::kNoCollisionFreePath;
  r.message = "OMPL's path could not be time-parameterised without contact";
  r.planning_time = elapsed();
  return r;
}

}  // namespace craneassist::planning
