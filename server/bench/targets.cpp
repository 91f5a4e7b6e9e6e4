#include "server/bench/targets.hpp"

#include <cmath>

namespace craneassist::bench {

const std::vector<Target>& targets() {
  using Op = Target::Op;
  static const std::vector<Target> t = {
      // bench plan (issue 4; cancellation issue 15)
      {"plan_success_rate", Op::kAtLeast, 0.98, true},
      {"plan_duration_ratio_vs_ompl_max", Op::kAtMost, 1.0, true},
      {"plan_exact_clearance_min", Op::kAtLeast, 0.0, true},
      {"plan_time_ms_p50", Op::kAtMost, 300.0, false},
      {"plan_cancel_ms_max", Op::kAtMost, 50.0, false},
      // bench edf (issues 3 and 14)
      {"observed_step_vs_dynamicedt3d", Op::kAtMost, 0.45, true},
      {"edf_not_known_free_query_ns", Op::kAtMost, 50.0, false},
      // bench mpc (issues 5 and 14)
      {"mpc_failures", Op::kAtMost, 0.0, true},
      {"mpc_scenarios_with_contact", Op::kAtMost, 0.0, true},
      {"mpc_solve_ms_p50", Op::kAtMost, 20.0, false},
      {"mpc_solve_ms_p99", Op::kAtMost, 50.0, false},
      {"mpc_solve_ms_max", Op::kAtMost, 70.0, false},
      {"mpc_budget_overruns", Op::kAtMost, 0.0, false},
      // bench server (issue 6)
      {"viewer_failures", Op::kAtMost, 0.0, true},
      {"ack_ms_p99", Op::kAtMost, 20.0, false},
      {"status_rate_hz_min", Op::kAtLeast, 9.5, false},
      {"control_jitter_ms_p99", Op::kAtMost, 5.0, false},
      // bench fleet (issue 19)
      {"fleet_events_missing", Op::kAtMost, 0.0, true},
      {"fleet_events_lost", Op::kAtMost, 0.0, true},
      {"fleet_recovery_s_max", Op::kAtMost, 5.0, false},
      // bench lidar (issue 16)
      {"lidar_connected", Op::kAtLeast, 1.0, true},
      {"lidar_packets_lost", Op::kAtMost, 0.0, true},
      {"lidar_gaps_counted", Op::kAtMost, 0.0, true},
      {"lidar_snapshot_connected", Op::kAtLeast, 1.0, true},
      {"lidar_mid360_connected", Op::kAtLeast, 1.0, true},
      {"lidar_mid360_packets_lost", Op::kAtMost, 0.0, true},
      {"lidar_mid360_gaps_counted", Op::kAtMost, 0.0, true},
      // bench server --backend crane (issue 15)
      {"valve_jitter_ms_p99", Op::kAtMost, 2.0, false},
      {"load_plan_cancel_ms_max", Op::kAtMost, 50.0, false},
      // bench soak (issue 17)
      {"soak_safety_messages_dropped", Op::kAtMost, 0.0, true},
      {"soak_operator_events_lost", Op::kAtMost, 0.0, true},
      {"soak_viewer_failures", Op::kAtMost, 0.0, true},
      {"soak_service_exit_code", Op::kAtMost, 0.0, true},
      {"soak_control_overruns", Op::kAtMost, 0.0, false},
  };
  return t;
}

std::vector<CheckRow> check(const Report& report) {
  std::vector<CheckRow> rows;
  for (const Figure& f : report.figures()) {
    for (const Target& t : targets()) {
      if (t.figure != f.name) continue;
      const bool met = std::isfinite(f.value) &&
                       (t.op == Target::Op::kAtMost ? f.value <= t.bound : f.value >= t.bound);
      rows.push_back({t, f.value, met});
    }
  }
  return rows;
}

bool machineIndependentTargetsMet(const std::vector<CheckRow>& rows) {
  for (const CheckRow& r : rows) {
    if (r.target.machine_independent && !r.met) return false;
  }
  return true;
}

}  // namespace craneassist::bench
