#include "server/bench/bench_mpc.hpp"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <numeric>

#include "control/crane/kinematics.hpp"
#include "control/mpc/mpc_controller.hpp"
#include "control/sim/scenario_file.hpp"
#include "control/sim/scenario_runner.hpp"
#include "perception/scene_raster.hpp"
#include "perception/stopwatch.hpp"

namespace craneassist::bench {

using namespace craneassist::crane;
namespace fs = std::filesystem;

namespace {

// Closed loop: a slew into a wall (the MPC stops in front of it), each cycle's budgeted
// solve against a converged solve of the very same problem by a second controller that
// starts from the same point and has no budget.
void costGap(const CraneModel& m, const mpc::MpcConfig& config, Report& report) {
  mpc::MpcConfig converged = config;
  converged.budget_ms = 1e6;
  converged.ipopt.max_iter = 300;
  converged.ipopt.max_iter_cold = 300;
  converged.ipopt.tol = 1e-6;
  converged.ipopt.acceptable_tol = 1e-6;  // no early "acceptable" exit
  mpc::MpcController fast(m, config), slow(m, converged);
  JointVectorD q0;
  q0 << 0.0, 0.5, -1.4, 0.6, 0.0, 0.0, 0.0;
  JointVectorD mid = q0;
  mid[kSlew] = 0.5;
  const Eigen::Vector3d p = tcpPosition(m, mid);
  perception::Scene scene;
  scene.ground_z = -5;
  scene.boxes.push_back({Eigen::Vector3d(p.x(), p.y(), 2.0), Eigen::Vector3d(3.0, 0.4, 8.0), 0.5, 0.0});
  perception::GridSpec grid;
  grid.min_corner = Eigen::Vector3d(-10, -10, -0.5);
  grid.size = Eigen::Vector3i(200, 200, 80);
  mpc::MpcInput in;
  in.field = perception::sceneSnapshot(scene, grid, 3.0, 0.0);
  planning::CubicSpline::Coefficients c = planning::CubicSpline::Coefficients::Zero();
  c.col(0) = q0.head<kActuated>();
  c(kSlew, 2) = 3.0 / 25.0;
  c(kSlew, 3) = -2.0 / 125.0;
  in.reference.spline = std::make_shared<planning::CubicSpline>(planning::CubicSpline::fromPieces({0.0, 5.0}, {c}));
  StateVectorD x = StateVectorD::Zero();
  x.head<kJoints>() = q0;
  double tau = 0;
  // Cycle 0 starts cold: its iterations are slower and the budget stops it early; the
  // next cycles recover from there. Reported apart from the steady cycles after them.
  constexpr int kStartCycles = 3;
  std::vector<double> gaps, start_gaps, converged_ms;
  int worst_cycle = -1, worst_iterations = 0;
  double worst_gap = -1, worst_cost = 0, worst_converged_cost = 0;
  for (int cycle = 0; cycle < 60; ++cycle) {
    in.x = x;
    in.tau = tau;
    const mpc::MpcSolution a = fast.solve(in);
    slow.resetWarmStart();
    const mpc::MpcSolution b = slow.solve(in);
    if (a.usable && b.usable && b.status == mpc::SolveStatus::kConverged) {
      const double gap = (a.cost - b.cost) / std::max(std::abs(b.cost), 1e-9);
      converged_ms.push_back(b.solve_ms);
      if (cycle < kStartCycles) {
        start_gaps.push_back(gap);
      } else {
        gaps.push_back(gap);
        if (gap > worst_gap) {
          worst_gap = gap;
          worst_cycle = cycle;
          worst_cost = a.cost;
          worst_converged_cost = b.cost;
          worst_iterations = a.iterations;
        }
      }
    }
    if (!a.usable) break;
    x = discreteStep(m, x, a.u0, config.step);
    tau += config.step * a.progress_rate;
  }
  report.add("mpc_cost_gap_median", perception::percentile(gaps, 0.5),
             "budgeted vs converged objective, relative, median over a stop in front of a wall (cycles 3-59)");
  char worst[160];
  std::snprintf(worst, sizeof worst, "... worst of them (cycle %d: cost %.4g against %.4g converged, %d iterations)",
                worst_cycle, worst_cost, worst_converged_cost, worst_iterations);
  report.add("mpc_cost_gap_max", perception::percentile(gaps, 1.0), worst);
  report.add("mpc_cost_gap_start_max", perception::percentile(start_gaps, 1.0),
             "worst of cycles 0-2, from a cold start (cycles whose converged solve did not converge left out)");
  report.add("mpc_converged_solve_ms_p50", perception::percentile(converged_ms, 0.5),
             "a cold solve to tol 1e-6 without budget or iteration cap, for comparison");
}

}  // namespace

Report benchMpc(const CraneModel& model, const std::string& config_dir, const std::string& scenarios_dir) {
  Report report;
  std::vector<std::string> files;
  for (const auto& e : fs::directory_iterator(scenarios_dir)) {
    if (e.path().extension() == ".json") files.push_back(e.path().string());
  }
  std::sort(files.begin(), files.end());
  std::vector<double> all, all_cpu, off;
  std::vector<long> all_preemptions;
  int overruns = 0, budget_stops = 0, failures = 0, scenarios = 0, scenarios_off = 0, joystick = 0;
  int overruns_off = 0;
  int contacts = 0;                // collision-on scenarios that touched, timed as on the crane
  std::string contact_names;
  double iterations = 0;
  for (const std::string& file : files) {
    const sim::Scenario s = sim::loadScenarioFile(file);
    if (!s.mpc) continue;
    std::fprintf(stderr, "craneassist bench: mpc: %s%s ...\n", s.name.c_str(), s.collision ? "" : " (collision terms off)");
    sim::RunOptions options;
    options.scenario_file = file;
    options.wall_clock_budgets = true;  // timed as on the crane
    const sim::ScenarioResult r = sim::runScenario(s, options);
    if (!r.mpc) continue;
    if (!s.collision) {  // reported apart: a smaller problem
      ++scenarios_off;
      off.insert(off.end(), r.mpc->solve_ms.begin(), r.mpc->solve_ms.end());
      overruns_off += r.mpc->budget_overruns;
      continue;
    }
    ++scenarios;
    joystick += s.has_operator ? 1 : 0;
    if (r.collided) contact_names += (contacts++ ? ", " : "") + s.name;
    all.insert(all.end(), r.mpc->solve_ms.begin(), r.mpc->solve_ms.end());
    all_cpu.insert(all_cpu.end(), r.mpc->cpu_ms.begin(), r.mpc->cpu_ms.end());
    all_preemptions.insert(all_preemptions.end(), r.mpc->preemptions.begin(), r.mpc->preemptions.end());
    overruns += r.mpc->budget_overruns;
    budget_stops += r.mpc->budget_stops;
    failures += r.mpc->failures;
    iterations += r.mpc->iterations_mean * r.mpc->cycles;
  }
  const std::string on_what = "every cycle of the " + std::to_string(scenarios) + " shipped MPC scenarios with collision terms (" +
                              std::to_string(joystick) + " of them joystick)";
  report.add("mpc_solve_ms_p50", perception::percentile(all, 0.5), on_what + ", target <= 20");
  report.add("mpc_solve_ms_p99", perception::percentile(all, 0.99), "target <= 50");
  report.add("mpc_solve_ms_max", perception::percentile(all, 1.0), "overshoot of the budget included, target <= 70");
  report.add("mpc_cycles", static_cast<double>(all.size()), "over " + std::to_string(scenarios) + " scenarios");
  report.add("mpc_budget_overruns", overruns, "solves that ended past the budget");
  report.add("mpc_budget_stops", budget_stops, "solves the budget stopped early (iterate used)");
  report.add("mpc_failures", failures, "cycles without a usable iterate");
  report.add("mpc_scenarios_with_contact", contacts,
             "with the budgets cut as on the crane: " + (contacts ? contact_names : std::string("none")));
  report.add("mpc_collision_off_solve_ms_p50", perception::percentile(off, 0.5),
             "the " + std::to_string(scenarios_off) + " scenarios without collision terms");
  report.add("mpc_collision_off_solve_ms_p99", perception::percentile(off, 0.99), "");
  report.add("mpc_collision_off_solve_ms_max", perception::percentile(off, 1.0), "");
  report.add("mpc_collision_off_budget_overruns", overruns_off, "");
  // Where the overshoots come from: the solving thread's own CPU time in those solves
  // against their wall time (the rest is time the thread waited to run).
  const mpc::MpcConfig mpc_config = mpc::loadMpcConfig((fs::path(config_dir) / "mpc.json").string());
  const double budget_ms = mpc_config.budget_ms;
  std::vector<double> over_wall, over_cpu;
  long over_preempted = 0;
  for (std::size_t i = 0; i < all.size() && i < all_cpu.size(); ++i) {
    if (all[i] <= budget_ms) continue;
    over_wall.push_back(all[i]);
    over_cpu.push_back(all_cpu[i]);
    if (i < all_preemptions.size() && all_preemptions[i] > 0) ++over_preempted;
  }
  const int over_cpu_past_budget =
      static_cast<int>(std::count_if(over_cpu.begin(), over_cpu.end(), [&](double ms) { return ms > budget_ms; }));
  report.add("mpc_solve_cpu_ms_p50", perception::percentile(all_cpu, 0.5), "CPU time of the solving thread");
  report.add("mpc_solve_cpu_ms_p99", perception::percentile(all_cpu, 0.99), "");
  report.add("mpc_solve_cpu_ms_max", perception::percentile(all_cpu, 1.0), "");
  report.add("mpc_overrun_cpu_ms_max", perception::percentile(over_cpu, 1.0),
             "largest CPU time among the solves past the budget");
  report.add("mpc_overrun_wall_ms_max", perception::percentile(over_wall, 1.0), "");
  report.add("mpc_overruns_cpu_past_budget", over_cpu_past_budget,
             "overruns whose own CPU time alone exceeded the budget");
  report.add("mpc_overruns_preempted", static_cast<double>(over_preempted),
             "overruns during which the solving thread was preempted at least once");
  report.add("mpc_iterations_mean", all.empty() ? 0.0 : iterations / static_cast<double>(all.size()), "Ipopt iterations per cycle");
  costGap(model, mpc_config, report);
  return report;
}

}  // namespace craneassist::bench
