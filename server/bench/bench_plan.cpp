#include "server/bench/bench_plan.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "control/crane/hydraulics.hpp"
#include "control/crane/inverse_kinematics.hpp"
#include "perception/scene_raster.hpp"
#include "planning/ompl_baseline.hpp"
#include "planning/vpsto_planner.hpp"

namespace craneassist::bench {

using namespace craneassist::planning;

namespace {

struct Query {
  crane::GripperPose goal;
};

struct Yard {
  const char* file;
  crane::GripperPose start;  // the gripper hanging at rest here (solved by IK)
  std::vector<Query> queries;
};

std::vector<Yard> yards() {
  return {
      {"yard_open.json", {5.66, 0.0, 0.9, 0.0},
       {{{5.0, 3.0, 1.5, 0.0}}, {{-4.0, 5.0, 2.0, 1.0}}, {{7.0, -2.0, 1.0, 0.5}}, {{3.0, -6.0, 2.5, -1.0}},
        {{6.0, 6.0, 1.5, 0.0}}}},
      {"yard_tall_obstacle.json", {5.66, 0.0, 0.9, 0.0},
       {{{4.5, 4.0, 1.5, 0.0}}, {{3.5, 4.5, 1.0, 0.5}}, {{6.3, 3.8, 1.2, 0.0}}, {{2.5, 3.5, 2.0, 0.0}},
        {{5.5, 3.5, 1.5, 0.0}}}},
      {"yard_two_obstacles.json", {5.66, 0.0, 0.9, 0.0},
       {{{3.0, 4.5, 1.5, 0.0}}, {{5.5, -3.0, 1.5, 0.0}}, {{2.5, -4.5, 1.0, 0.0}}, {{6.5, 3.0, 1.2, 0.0}},
        {{4.0, -2.0, 1.0, 0.0}}}},
      {"yard_narrow_gap.json", {5.66, -1.0, 0.9, 0.0},
       {{{5.5, 2.4, 1.0, 0.0}}, {{7.0, 3.0, 1.0, 0.0}}, {{6.5, 2.4, 1.5, 1.57}}, {{4.5, 2.4, 1.2, 0.0}},
        {{5.5, 2.4, 2.0, 0.3}}}},
      {"yard_truck.json", {6.5, 0.5, 1.4, 0.0},
       {{{-1.0, -5.3, 2.8, 0.0}}, {{1.0, -5.3, 2.8, 0.0}}, {{2.5, -5.3, 2.9, 0.3}}, {{-2.5, -5.0, 3.0, 0.0}},
        {{0.0, -5.5, 3.2, 1.57}}}},
  };
}

// A second, independent time parameterisation of OMPL's path: through each waypoint at
// rest, every straight segment on its own time-optimal synchronised bang-coast-bang
// profile, with the pump limit as a cap on the path speed (the largest flow per unit
// path speed along the segment, sampled). Whichever of this and the scaled spline is
// shorter is OMPL's duration in the comparison, so the baseline is not handicapped by
// one parameterisation.
double stopAtCornersDuration(const crane::CraneModel& m, const CubicSpline& path) {
  double total = 0;
  const std::vector<double>& times = path.times();
  for (std::size_t i = 1; i < times.size(); ++i) {
    const JointVector5 a = path.position(times[i - 1]), b = path.position(times[i]);
    const JointVector5 delta = b - a;
    double v_s = 1e18, a_s = 1e18;
    for (int j = 0; j < crane::kActuated; ++j) {
      if (std::abs(delta[j]) < 1e-12) continue;
      v_s = std::min(v_s, m.limits[j].max_velocity / std::abs(delta[j]));
      a_s = std::min(a_s, m.limits[j].max_acceleration / std::abs(delta[j]));
    }
    if (v_s >= 1e18) continue;
    double flow_per_speed = 0;
    for (int k = 0; k <= 20; ++k) {
      const crane::ActuatedVectorD q = a + delta * (k / 20.0), dq = delta;
      flow_per_speed = std::max(flow_per_speed, crane::pumpFlow<double>(m, q, dq));
    }
    if (flow_per_speed > 0) v_s = std::min(v_s, m.pump_max_flow / flow_per_speed);
    total += v_s * v_s / a_s <= 1.0 ? 1.0 / v_s + v_s / a_s : 2.0 * std::sqrt(1.0 / a_s);
  }
  return total;
}

// A cancellation in mid-search: the query under options that would search for 30 s,
// cancelled from another thread after `delay_ms`; ms from raising the flag to the
// planner's return (the planner thread is free again then).
double cancellationMs(const crane::CraneModel& m, const DistanceSource& field, const crane::JointVectorD& start,
                      const crane::GripperPose& goal, int delay_ms) {
  PlannerOptions o = budgetBoundSearch(30.0);
  std::atomic<bool> cancel{false};
  o.cancel = &cancel;
  std::chrono::steady_clock::time_point raised;
  std::thread canceller([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms));
    raised = std::chrono::steady_clock::now();
    cancel.store(true);
  });
  const PlanResult r = planToPose(m, field, start, goal, o);
  const auto returned = std::chrono::steady_clock::now();
  canceller.join();
  if (r.error != PlanError::kCancelled) return -1;  // ended before the cancellation (a failing goal)
  return std::chrono::duration<double, std::milli>(returned - raised).count();
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(p * (v.size() - 1) + 0.5)];
}

}  // namespace

Report benchPlan(const crane::CraneModel& m, const perception::PerceptionConfig& config, const std::string& dir) {
  const auto grid = perception::GridSpec::around(config.map_min, config.map_max, config.resolution);
  std::vector<double> cancel_ms;
  std::vector<double> ours_ms, ompl_ms, ratios, spline_ratios, ours_duration, ompl_duration, ompl_spline_duration;
  int total = 0, ours_ok = 0, ompl_ok = 0;
  double worst_exact = 1e9;
  for (const Yard& yard : yards()) {
    std::ifstream in(dir + "/" + yard.file);
    if (!in) throw std::runtime_error(dir + "/" + yard.file + ": cannot open");
    const perception::Scene scene = perception::parseScene(nlohmann::json::parse(in));
    const SnapshotDistance field(perception::sceneSnapshot(scene, grid, config.max_distance, 0.0));
    const SceneDistance exact(scene, 0.0);
    crane::JointVectorD seed = crane::JointVectorD::Zero();
    seed << 0.0, 0.6, -1.6, 0.5, 0.0, 0.0, 0.0;
    const crane::IkResult start = crane::solveInverseKinematics(m, yard.start, seed);
    if (!start.ok) throw std::runtime_error(std::string(yard.file) + ": start pose unreachable: " + start.message);
    for (const Query& query : yard.queries) {
      ++total;
      const PlanResult ours = planToPose(m, field, start.q, query.goal);
      ours_ms.push_back(1e3 * ours.planning_time);
      std::fprintf(stderr, "  %-24s goal (%5.1f %5.1f %4.1f %5.2f): ours %s %6.2f s in %4.0f ms", yard.file,
                   query.goal.x, query.goal.y, query.goal.z, query.goal.yaw, ours.ok ? "ok  " : "FAIL",
                   ours.duration, 1e3 * ours.planning_time);
      if (ours.ok) {
        ++ours_ok;
        ours_duration.push_back(ours.duration);
        worst_exact = std::min(worst_exact, checkTrajectory(m, exact, ours.reference).min_clearance);
      }
      crane::JointVectorD goal = ours.goal;
      if (!ours.ok) {
        const crane::IkResult ik = crane::solveInverseKinematics(m, query.goal, start.q);
        if (!ik.ok) {
          std::fprintf(stderr, "\n");
          continue;
        }
        goal = ik.q;
      }
      if (const double ms = cancellationMs(m, field, start.q, query.goal, 50 + (37 * total) % 200); ms >= 0) {
        cancel_ms.push_back(ms);
      }
      const PlanResult ompl = planWithOmpl(m, field, start.q, goal);
      ompl_ms.push_back(1e3 * ompl.planning_time);
      std::fprintf(stderr, " | OMPL %s %6.2f s (corners %6.2f s) in %4.0f ms\n", ompl.ok ? "ok  " : "FAIL",
                   ompl.duration, ompl.ok ? stopAtCornersDuration(m, ompl.reference) : 0.0, 1e3 * ompl.planning_time);
      double ompl_best = ompl.duration;
      if (ompl.ok) {
        ++ompl_ok;
        ompl_best = std::min(ompl.duration, stopAtCornersDuration(m, ompl.reference));
        ompl_duration.push_back(ompl_best);
        ompl_spline_duration.push_back(ompl.duration);
      }
      if (ours.ok && ompl.ok) {
        ratios.push_back(ours.duration / ompl_best);
        spline_ratios.push_back(ours.duration / ompl.duration);
      }
    }
  }
  const auto mean = [](const std::vector<double>& v) {
    double s = 0;
    for (double x : v) s += x;
    return v.empty() ? 0.0 : s / v.size();
  };
  Report r;
  r.add("plan_queries", total, "queries in 5 yards (deploy/scenes/)");
  r.add("plan_success_rate", double(ours_ok) / total, "PFRC-VP-STO: collision-free plans found (target >= 0.98)");
  r.add("plan_time_ms_p50", percentile(ours_ms, 0.5), "planning time, median (target <= 300)");
  r.add("plan_time_ms_p95", percentile(ours_ms, 0.95), "... 95th percentile");
  r.add("plan_duration_s_mean", mean(ours_duration), "trajectory duration, mean over successes");
  r.add("plan_exact_clearance_min", worst_exact, "smallest clearance of any plan on the scene's exact geometry, m");
  r.add("plan_cancellations", static_cast<double>(cancel_ms.size()),
        "plans cancelled in mid-search (a 30 s search, cancelled after 50-250 ms)");
  r.add("plan_cancel_ms_p50", percentile(cancel_ms, 0.5), "from the cancellation to the planner's return, median");
  r.add("plan_cancel_ms_max", cancel_ms.empty() ? 0.0 : *std::max_element(cancel_ms.begin(), cancel_ms.end()),
        "... the longest (target <= 50)");
  r.add("ompl_success_rate", double(ompl_ok) / total, "RRT-Connect + shortcutting + time scaling, same checker");
  r.add("ompl_time_ms_p50", percentile(ompl_ms, 0.5), "OMPL planning + parameterisation time, median");
  r.add("ompl_duration_s_mean", mean(ompl_spline_duration), "OMPL C2 reference duration, mean over successes");
  r.add("ompl_rest_to_rest_duration_s_mean", mean(ompl_duration),
        "OMPL's shorter of C2 spline and rest-to-rest corners, mean over successes");
  const auto worst = [](const std::vector<double>& v) { return v.empty() ? 0.0 : *std::max_element(v.begin(), v.end()); };
  r.add("plan_duration_ratio_vs_ompl_max", worst(spline_ratios),
        "ours / OMPL's, both as C2 references (what the MPC takes), worst query where both succeed (target <= 1)");
  r.add("plan_duration_ratio_vs_ompl_mean", mean(spline_ratios), "... mean");
  r.add("plan_duration_ratio_vs_ompl_rest_to_rest_max", worst(ratios),
        "ours / OMPL's shorter of C2 spline and rest-to-rest bang-coast-bang (not C2), worst query");
  r.add("plan_duration_ratio_vs_ompl_rest_to_rest_mean", mean(ratios), "... mean");
  return r;
}

}  // namespace craneassist::bench
