// craneassist: the command line. One executable, one subcommand per job (DESIGN.md).
#include <cstdio>
#include <fstream>
#include <iomanip>
#include <filesystem>
#include <iostream>
#include <string>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "control/crane/parameters.hpp"
#include "control/sim/scenario_file.hpp"
#include "control/sim/scenario_runner.hpp"
#include "perception/perception_config.hpp"
#include "server/bench/bench_edf.hpp"
#include "server/bench/bench_fleet.hpp"
#include "server/bench/bench_model.hpp"
#include "server/bench/bench_mpc.hpp"
#include "server/bench/bench_plan.hpp"
#include "server/bench/bench_lidar.hpp"
#include "server/bench/bench_lidar_pipeline.hpp"
#include "server/lidar_commands.hpp"
#include "server/machine_sim_command.hpp"
#include "server/bench/bench_server.hpp"
#include "server/bench/bench_soak.hpp"
#include "server/bench/targets.hpp"
#include "server/can/can_tools.hpp"
#include "server/configuration.hpp"
#include "server/coverage_command.hpp"
#include "server/edf_command.hpp"
#include "server/plan_command.hpp"
#include "server/token_command.hpp"
#include "server/blackbox_command.hpp"
#include "server/paths.hpp"
#include "server/recording.hpp"
#include "server/scenario_recording.hpp"
#include "server/server_config.hpp"
#include "server/service.hpp"

namespace {

using namespace craneassist;

int runScenarioCommand(const std::string& file, const std::string& trace, const std::string& plot,
                       const std::string& config_dir, bool wall_clock, const std::string& record_file) {
  const sim::Scenario scenario = sim::loadScenarioFile(file);
  sim::RunOptions options;
  options.scenario_file = file;
  options.trace_csv = trace;
  options.plot_svg = plot;
  options.config_dir = config_dir;
  options.wall_clock_budgets = wall_clock;
  std::unique_ptr<server::Recording> recording;
  std::optional<crane::CraneModel> model;
  if (!record_file.empty()) {
    if (!scenario.mpc) throw sim::ScenarioError("--record: the scenario runs without the MPC; only a run with it is recorded");
    const std::string crane_file = sim::resolveScenarioPath(scenario.crane_path, file);
    model = crane::loadCraneModel(crane_file);
    const std::filesystem::path dir = config_dir.empty() ? std::filesystem::path(crane_file).parent_path() : std::filesystem::path(config_dir);
    // The rates of that folder's server.json; one file, no rotation.
    const server::RecordingConfig settings = server::loadServerConfig((dir / "server.json").string()).recording;
    record::RecorderConfig where;
    where.path = record_file;
    std::vector<std::string> names;
    for (const char* n : crane::kJointNames) names.emplace_back(n);
    recording = std::make_unique<server::Recording>(where, settings, names);
    options.on_period = server::scenarioRecorder(*recording, *model, scenario, server::utcNow());
  }
  std::fprintf(stderr, "craneassist scenario: running '%s' (%.1f s simulated, %s)\n", scenario.name.c_str(),
               scenario.duration, wall_clock ? "solves cut by the wall clock" : "deterministic");
  const sim::ScenarioResult result = sim::runScenario(scenario, options);
  if (recording) {
    recording->flush();
    const record::RecorderStats st = recording->stats();
    recording.reset();  // closed: a complete, indexed MCAP
    std::fprintf(stderr, "craneassist scenario: recorded %llu messages into %s (%.1f MiB, %llu dropped)\n",
                 static_cast<unsigned long long>(st.messages), record_file.c_str(), static_cast<double>(st.bytes) / (1 << 20),
                 static_cast<unsigned long long>(st.dropped));
  }
  std::cout << sim::toJson(result).dump() << std::endl;
  std::fprintf(stderr, "craneassist scenario: %s in %.2f s wall time (%.0fx real time)\n", result.outcome.c_str(),
               result.wall_time, result.simulated_time / std::max(result.wall_time, 1e-9));
  return 0;
}

void printReport(const bench::Report& report, bool json) {
  if (json) {
    nlohmann::json j = nlohmann::json::object();
    for (const auto& f : report.figures()) j[f.name] = f.value;
    std::cout << j.dump(2) << std::endl;
    return;
  }
  std::cout << std::left << std::setw(46) << "figure" << std::right << std::setw(14) << "value" << "  what\n";
  for (const auto& f : report.figures()) {
    std::cout << std::left << std::setw(46) << f.name << std::right << std::setw(14) << std::setprecision(6)
              << f.value << "  " << f.note << "\n";
  }
}

struct ServerBenchOptions {
  int viewers = 100;
  double seconds = 30;
  int realtime_priority = -1;  // -1: the config's
  std::string backend = "sim";  // or "crane": over the CAN seam
  double soak_minutes = 30;      // bench soak
  bool tls = false;              // bench server over TLS
  bool record = false;           // bench server with the MCAP recording on
  int fleet_cranes = 20;         // bench fleet
};

// `bench --check`: the figures with a target, met or not; 1 when a machine-independent
// target is missed (a time on this machine is shown, never decides).
int printCheck(const bench::Report& report, bool to_stderr) {
  const std::vector<bench::CheckRow> rows = bench::check(report);
  std::FILE* out = to_stderr ? stderr : stdout;
  std::fprintf(out, "\n%-46s %14s  %-12s %s\n", "target", "value", "bound", "verdict");
  for (const bench::CheckRow& r : rows) {
    const char* op = r.target.op == bench::Target::Op::kAtMost ? "<=" : ">=";
    std::fprintf(out, "%-46s %14.6g  %s %-9.6g %s%s\n", r.target.figure.c_str(), r.value, op, r.target.bound,
                 r.met ? "met" : "MISSED", r.target.machine_independent ? "" : " (this machine; not checked)");
  }
  const bool ok = bench::machineIndependentTargetsMet(rows);
  std::fprintf(out, "%s\n", ok ? "every machine-independent target met" : "a machine-independent target was missed");
  return ok ? 0 : 1;
}

int runBenchCommand(const std::string& name, bool json, bool check, const std::string& crane_file,
                    const std::string& perception_file, const ServerBenchOptions& server_options) {
  const crane::CraneModel model = crane::loadCraneModel(crane_file);
  bench::Report report;
  if (name == "model" || name == "all") {
    std::fprintf(stderr, "craneassist bench: model ...\n");
    report.append(bench::benchModel(model));
  }
  if (name == "edf" || name == "all") {
    std::fprintf(stderr, "craneassist bench: edf (simulated Avia, default volume, moving crane) ...\n");
    report.append(bench::benchEdf(model, perception::loadPerceptionConfig(perception_file)));
  }
  if (name == "plan" || name == "all") {
    std::fprintf(stderr, "craneassist bench: plan (PFRC-VP-STO and OMPL on the shipped yards) ...\n");
    report.append(bench::benchPlan(model, perception::loadPerceptionConfig(perception_file),
                                   server::findDataFile("scenes")));
  }
  if (name == "mpc" || name == "all") {
    std::fprintf(stderr, "craneassist bench: mpc (every cycle of the shipped MPC scenarios; cost gap) ...\n");
    report.append(bench::benchMpc(model, std::filesystem::path(crane_file).parent_path().string(),
                                  server::findDataFile("scenarios")));
  }
  if (name == "lidar" || name == "all") {
    std::fprintf(stderr, "craneassist bench: lidar (the Livox driver against the simulated device on loopback) ...\n");
    report.append(bench::benchLidar(std::min(server_options.seconds, 60.0), crane_file, perception_file,
                                    server::findDataFile("scenes/yard_tall_obstacle.json")));
    server::ServeOptions serve_defaults;
    serve_defaults.config_file = server::findDataFile("config/server.json");
    const server::ServerConfig c = server::resolveServeConfig(serve_defaults);
    report.append(bench::benchLidarToSnapshot(
        std::min(server_options.seconds, 60.0), crane_file, perception_file,
        (std::filesystem::path(crane_file).parent_path() / "can.json").string(),
        server::findDataFile("scenes/yard_tall_obstacle.json"),
        {.can = c.can_realtime_priority, .lidar = c.perception_realtime_priority, .perception = c.perception_realtime_priority}));
  }
  if (name == "server" || name == "all") {
    std::fprintf(stderr, "craneassist bench: server (%s, %d viewers + one operator on loopback) ...\n",
                 server_options.backend == "crane" ? "crane backend over the CAN seam" : "simulated crane",
                 server_options.viewers);
    const std::string config = server::findDataFile("config/server.json");
    server::ServeOptions serve_defaults;
    serve_defaults.config_file = config;
    const server::ServerConfig c = server::resolveServeConfig(serve_defaults);
    report.append(bench::benchServer(config, server::findDataFile("scenes/yard_open.json"), server_options.viewers,
                                     server_options.seconds,
                                     server_options.realtime_priority >= 0 ? server_options.realtime_priority
                                                                           : c.realtime_priority,
                                     server_options.backend, server_options.tls, server_options.record));
  }
  if (name == "fleet") {  // not in "all": it needs mosquitto (the Debian package)
    std::fprintf(stderr, "craneassist bench: fleet (%d cranes' MQTT telemetry to a local mosquitto, %.0f s) ...\n",
                 server_options.fleet_cranes, server_options.seconds);
    report.append(bench::benchFleet(server_options.fleet_cranes, server_options.seconds));
  }
  if (name == "soak") {  // not in "all": it runs for minutes
    std::fprintf(stderr, "craneassist bench: soak (the service as a process under a yard's traffic, %.1f min) ...\n",
                 server_options.soak_minutes);
    std::error_code ec;
    const std::string self = std::filesystem::read_symlink("/proc/self/exe", ec).string();
    if (ec) throw std::runtime_error("bench soak: cannot find this executable: " + ec.message());
    report.append(bench::benchSoak({.binary = self, .config_file = server::findDataFile("config/server.json"),
                                    .minutes = server_options.soak_minutes, .viewers = server_options.viewers}));
  }
  printReport(report, json);
  return check ? printCheck(report, json) : 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"craneassist: collision-free, sway-damping operator assist for forestry cranes"};
  app.require_subcommand(1);

  std::string scenario_file, trace_file;
  CLI::App* scenario = app.add_subcommand(
      "scenario", "Run one closed-loop scenario in simulation, faster than real time; prints a result JSON");
  scenario->add_option("file", scenario_file, "Scenario file (.json)")->required()->check(CLI::ExistingFile);
  scenario->add_option("--trace", trace_file, "Write a CSV of time, q, qd, valve commands and forces");
  std::string plot_file;
  std::string scenario_record;
  scenario->add_option("--record", scenario_record,
                       "Record the run as one MCAP file (Foxglove's format) on the service's channels: joint states, "
                       "status, events, commands (the goal and the operator timeline), horizon, reference, point clouds "
                       "and distance-field slices, at the rates of server.json's recording section; log times are "
                       "the run's start (UTC) plus simulated time");
  scenario->add_option("--plot", plot_file, "Draw sway angles and per-link clearance over time (SVG)");
  std::string scenario_config_dir;
  scenario->add_option("--config-dir", scenario_config_dir,
                       "Read perception.json, mpc.json, navigator.json and server.json from this folder "
                       "(default: the scenario's crane file's folder)")
      ->check(CLI::ExistingDirectory);
  bool scenario_wall_clock = false, scenario_deterministic = false;
  CLI::Option* deterministic = scenario->add_flag(
      "--deterministic", scenario_deterministic, "Bound the MPC and the planner by their iteration limits (the default): two runs of a "
                         "file give the same result on any machine and under any load");
  scenario->add_flag("--wall-clock", scenario_wall_clock,
                     "Cut the solves by the service's wall-clock budgets instead, as on the crane (what `bench mpc` "
                     "times): the result then depends on the machine and its load")
      ->excludes(deterministic);

  std::string bench_name = "all", crane_file = server::findDataFile("config/crane.json");
  std::string perception_file = server::findDataFile("config/perception.json");
  bool bench_json = false;
  CLI::App* bench = app.add_subcommand("bench", "Run the benchmarks: a human table, or --json for a flat object");
  bench->add_option("name", bench_name, "Which benchmark")
      ->check(CLI::IsMember({"model", "edf", "plan", "mpc", "lidar", "server", "soak", "fleet", "all"}));
  ServerBenchOptions server_bench;
  bench->add_option("--viewers", server_bench.viewers, "server: viewer connections (default 100)")->check(CLI::Range(0, 2000));
  bench->add_option("--seconds", server_bench.seconds, "server, lidar, fleet: length of the loaded phase, s (default 30)")
      ->check(CLI::Range(4.0, 3600.0));
  bench->add_option("--cranes", server_bench.fleet_cranes, "fleet: cranes publishing to the one broker (default 20)")
      ->check(CLI::Range(1, 200));
  bench->add_option("--minutes", server_bench.soak_minutes, "soak: length of the loaded run, min (default 30)")
      ->check(CLI::Range(0.5, 24 * 60.0));
  bench->add_option("--realtime-priority", server_bench.realtime_priority,
                    "server: SCHED_FIFO priority of the control thread (0 off; default: the config's)")
      ->check(CLI::Range(0, 99));
  bench->add_option("--backend", server_bench.backend,
                    "server: sim (the simulated crane) or crane (the real crane's backend, its CAN bus a socketpair to a "
                    "valve controller in the benchmark; adds the valve frames' period and jitter)")
      ->check(CLI::IsMember({"sim", "crane"}));
  bench->add_flag("--tls", server_bench.tls,
                  "server: every client over TLS (HTTPS/WSS, a certificate made for the run): what TLS costs the "
                  "handshakes and the acks; run it beside a plain one");
  bench->add_flag("--record", server_bench.record,
                  "server: with `serve --record`'s MCAP recording on (shipped rates): what it costs the threads that "
                  "feed it and how fast the files grow");
  bench->add_flag("--json", bench_json, "Print one flat JSON object, figure name -> number");
  bool bench_check = false;
  bench->add_flag("--check", bench_check,
                  "Compare the figures with their targets; exit 1 when a machine-independent one (a ratio against the "
                  "peer in the same run, a success rate, a count) is missed");
  bench->add_option("--crane", crane_file, "Crane description")->check(CLI::ExistingFile);
  bench->add_option("--perception", perception_file, "Perception settings")->check(CLI::ExistingFile);

  server::EdfCommand edf_command;
  CLI::App* edf = app.add_subcommand(
      "edf", "Build the distance field from occupied points and print one distance (m) a line per query point");
  edf->add_option("--occupied", edf_command.occupied_file, "Occupied points: x y z a line, or .pcd")
      ->required()
      ->check(CLI::ExistingFile);
  edf->add_option("--resolution", edf_command.resolution, "Voxel size, m")->required();
  edf->add_option("--query", edf_command.query_file, "Query points, x y z a line; without it a summary is printed")
      ->check(CLI::ExistingFile);
  edf->add_option("--max-distance", edf_command.max_distance, "Saturation distance, m (default 3)");
  edf->add_option("--bounds", edf_command.bounds, "xmin ymin zmin xmax ymax zmax (default: the points' box padded "
                                                  "by the maximum distance)")
      ->expected(6);

  server::PlanCommand plan_command;
  plan_command.crane_file = server::findDataFile("config/crane.json");
  plan_command.perception_file = server::findDataFile("config/perception.json");
  CLI::App* plan = app.add_subcommand("plan", "Plan a collision-free, near time-optimal reference to a gripper pose "
                                              "(PFRC-VP-STO) on a scene's distance field; prints JSON");
  plan->add_option("--scene", plan_command.scene_file, "Scene file (ground_z, boxes, cylinders)")
      ->required()
      ->check(CLI::ExistingFile);
  plan->add_option("--start", plan_command.start, "Start joints \"q1 ... q7\" (rad, telescope in m)")->required();
  plan->add_option("--goal", plan_command.goal, "Gripper pose \"x y z yaw\" (m, rad)")->required();
  plan->add_option("--time-budget", plan_command.time_budget, "Planning time budget, s (default 1)");
  plan->add_option("--seed", plan_command.seed, "Random seed (default 1)");
  plan->add_option("--crane", plan_command.crane_file, "Crane description")->check(CLI::ExistingFile);
  plan->add_option("--perception", plan_command.perception_file, "Map settings")->check(CLI::ExistingFile);

  server::CoverageCommand coverage_command;
  coverage_command.crane_file = server::findDataFile("config/crane.json");
  coverage_command.perception_file = server::findDataFile("config/perception.json");
  CLI::App* coverage = app.add_subcommand(
      "coverage", "How much of the crane's reachable link volume its sensors observe: after mapping at the start pose, "
                  "and after one full slew (the pipeline under the not_known_free policy)");
  coverage->add_option("--crane", coverage_command.crane_file, "Crane description (its lidar_mounts)")->check(CLI::ExistingFile);
  coverage->add_option("--perception", coverage_command.perception_file, "Map and sensor settings")->check(CLI::ExistingFile);
  coverage->add_option("--scene", coverage_command.scene_file, "Scene file (default: open ground)")->check(CLI::ExistingFile);
  coverage->add_option("--start", coverage_command.start, "Start joints \"q1 ... q7\" (default \"0 0.6 -1.6 0.5 0 0 0\")");
  coverage->add_option("--svg", coverage_command.svg_file, "Write top and side views (share of each column not known)");
  coverage->add_flag("--json", coverage_command.json, "One JSON object instead of the table");
  coverage->add_option("--slew-rate", coverage_command.slew_rate, "rad/s of the full slew (default 0.5)");
  coverage->add_option("--mapping-s", coverage_command.mapping_s, "s of scans at the start pose before the first count (default 1)");
  coverage->add_option("--mounts", coverage_command.mounts,
                       "Only these of the crane's lidar_mounts, by name, comma-separated (default: all)");
  coverage->add_option("--samples", coverage_command.samples, "Configurations sampled for the reachable volume (default 20000)");

  server::ServeOptions serve_options;
  int serve_port = -1;
  std::string serve_log_level;
  CLI::App* serve = app.add_subcommand(
      "serve", "Run the assist service: control loop, perception, planner and the WebSocket API (until SIGINT/SIGTERM)");
  serve->add_option("--config", serve_options.config_file, "Server settings (default: the shipped deploy/config/server.json)")
      ->check(CLI::ExistingFile);
  serve->add_flag("--sim", serve_options.sim, "Run on the simulated crane (plant + simulated LiDAR in real time)");
  serve->add_option("--scene", serve_options.scene_file, "Simulated yard (scene file); overrides the config's")
      ->check(CLI::ExistingFile);
  serve->add_option("--port", serve_port, "TCP port (0: any free port); overrides the config's")
      ->check(CLI::Range(0, 65535));
  serve->add_option("--can-fd", serve_options.can_fd,
                    "For tests: an inherited descriptor carrying can_frame datagrams (one end of a socketpair) "
                    "instead of the CAN interface (crane backend)")
      ->check(CLI::Range(0, 1 << 20));
  std::string serve_blackbox;
  serve->add_option("--blackbox", serve_blackbox, "The black box's database file; overrides the config's blackbox.path");
  serve->add_option("--record", serve_options.record_dir,
                    "Record into this folder as MCAP files (Foxglove's format; a new file past server.json's "
                    "recording.max_file_mib, the oldest beyond recording.max_files deleted): joint states, status, "
                    "events, commands, horizon, reference, point clouds and distance-field slices");
  serve->add_option("--log-level", serve_log_level, "debug, info, warning or error; overrides the config's")
      ->check(CLI::IsMember({"debug", "info", "warning", "error"}));
  serve->add_option("--fleet", serve_options.fleet_broker,
                    "Fleet telemetry over MQTT to this broker, HOST:PORT (fleet/README.md): enables server.json's fleet "
                    "section and overrides its host and port");
  serve->add_option("--crane-id", serve_options.crane_id, "This crane's id on the fleet's topics; overrides fleet.crane_id");
  serve->add_option("--dashboard-url", serve_options.dashboard_url,
                    "The dashboard's address in the fleet's online message; overrides fleet.dashboard_url");

  server::TokenAddOptions token_add_options;
  CLI::App* token_command = app.add_subcommand("token", "The tokens that open the operator and viewer roles");
  token_command->require_subcommand(1);
  CLI::App* token_add = token_command->add_subcommand(
      "add", "Make a new token, print it once on stdout and write only its salted hash into the configuration");
  token_add->add_option("--role", token_add_options.role, "operator or viewer")
      ->required()
      ->check(CLI::IsMember({"operator", "viewer"}));
  token_add->add_option("--config", token_add_options.config_file, "server.json to add it to (rewritten in place)")
      ->required()
      ->check(CLI::ExistingFile);
  token_add->add_option("--label", token_add_options.label, "Whom it is for (\"cab tablet 2\"), kept beside the hash");

  server::LogCommandOptions log_options;
  CLI::App* log_command = app.add_subcommand(
      "log", "The black box's records, oldest first: commands with their answers and sessions, modes, plans, stops, "
             "watchdogs, starts");
  log_command->add_option("--config", log_options.config_file, "server.json whose blackbox.path is read (default: the shipped one)")
      ->check(CLI::ExistingFile);
  log_command->add_option("--path", log_options.path, "The black box's database itself (overrides --config)");
  log_command->add_option("--since", log_options.since, "From this UTC time (2026-12-18T14:05:00Z) or span back (15m, 2h)");
  log_command->add_option("--until", log_options.until, "Up to this UTC time or span back");
  log_command->add_option("--kind", log_options.kind, "Only this kind (start, command, stop, state, mode, plan, authority, ...)");
  log_command->add_flag("--csv", log_options.csv, "CSV with a header line");
  log_command->add_flag("--json", log_options.json, "A JSON array of records");

  server::ServeOptions config_options;
  CLI::App* config_command = app.add_subcommand("config", "The service's configuration");
  config_command->require_subcommand(1);
  CLI::App* config_check = config_command->add_subcommand(
      "check", "Load server.json and every file it names, check them against each other, and print the resolved "
               "configuration as JSON (exit 0) or the error naming the file and the field (exit 2)");
  config_check->add_option("file", config_options.config_file, "server.json (default: the shipped deploy/config/server.json)")
      ->check(CLI::ExistingFile);
  config_check->add_flag("--sim", config_options.sim, "As `serve --sim`: the simulated crane whatever backend.kind says");

  can::CanDumpCommand can_dump_command;
  can_dump_command.config_file = server::findDataFile("config/can.json");
  CLI::App* can_dump = app.add_subcommand(
      "can-dump", "Print every frame on the CAN interface decoded with the frame map (until --count or SIGINT/SIGTERM)");
  can_dump->add_option("--config", can_dump_command.config_file, "CAN frame map (default: the shipped deploy/config/can.json)")
      ->check(CLI::ExistingFile);
  can_dump->add_option("--interface", can_dump_command.interface_name, "CAN interface, e.g. can0; overrides the map's");
  can_dump->add_option("--count", can_dump_command.count, "Stop after N frames (data and error frames)")
      ->check(CLI::Range(1L, 1000000000L));
  can_dump->add_flag("--json", can_dump_command.json, "One JSON object a line instead of text");

  can::CanSimCommand can_sim_command;
  can_sim_command.config_file = server::findDataFile("config/can.json");
  CLI::App* can_sim = app.add_subcommand(
      "can-sim", "Play the map's joysticks onto the CAN interface (BJM1/EJM1) from a script or the keyboard");
  can_sim->add_option("--config", can_sim_command.config_file, "CAN frame map (default: the shipped deploy/config/can.json)")
      ->check(CLI::ExistingFile);
  can_sim->add_option("--interface", can_sim_command.interface_name, "CAN interface, e.g. vcan0; overrides the map's");
  CLI::Option* sim_script = can_sim->add_option(
      "--script", can_sim_command.script_file,
      "Joystick timeline: [{\"t\": s, \"functions\": [slew, boom, arm, telescope, rotator], \"enable\": bool, "
      "\"mode\": bool}, ...]; each entry holds until the next; ends one period after the last, with neutral")
      ->check(CLI::ExistingFile);
  CLI::Option* sim_keyboard = can_sim->add_flag("--keyboard", can_sim_command.keyboard, "Drive the sticks from the keyboard (raw terminal; keys below)");
  sim_script->excludes(sim_keyboard);
  can_sim->add_option("--rate-hz", can_sim_command.rate_hz, "Frames per second per message (default 20)")
      ->check(CLI::Range(1.0, 1000.0));
  can_sim->add_option("--hold-s", can_sim_command.hold_s, "Keyboard: return to neutral this long after a function's last key press (default 0.5)")
      ->check(CLI::Range(0.05, 5.0));
  can_sim->footer(can::KeyboardJoystick::keyMap());

  server::LidarSimOptions lidar_sim_options;
  lidar_sim_options.config_file = server::findDataFile("config/server.json");
  CLI::App* lidar_sim = app.add_subcommand(
      "lidar-sim", "A simulated Livox device on an address of its own (an Avia mount: the Livox SDK 1 protocol; a "
                   "Mid-360 mount: SDK 2, over UDP): the configured crane's LiDAR at its start pose in the configured "
                   "yard, until --seconds or SIGINT/SIGTERM (machine-sim: LiDARs that follow a moving crane)");
  lidar_sim->add_option("--config", lidar_sim_options.config_file, "server.json (default: the shipped one)")->check(CLI::ExistingFile);
  lidar_sim->add_option("--mount", lidar_sim_options.mount, "crane.json lidar mount (default: the first fitted)");
  lidar_sim->add_option("--address", lidar_sim_options.address, "the device's own address (default 127.0.0.2)");
  lidar_sim->add_option("--broadcast-code", lidar_sim_options.broadcast_code, "an Avia's broadcast code (15 characters)");
  lidar_sim->add_option("--serial", lidar_sim_options.serial, "a Mid-360's serial number (up to 16 characters)");
  lidar_sim->add_option("--discovery-host", lidar_sim_options.discovery_host, "where its broadcasts go (default 127.0.0.1)");
  lidar_sim->add_option("--discovery-port", lidar_sim_options.discovery_port, "... and their port (default 55000)");
  lidar_sim->add_option("--seconds", lidar_sim_options.seconds, "stop after this long (default: until a signal)")
      ->check(CLI::Range(0.0, 1e6));

  server::MachineSimOptions machine_sim_options;
  machine_sim_options.config_file = server::findDataFile("config/server.json");
  CLI::App* machine_sim = app.add_subcommand(
      "machine-sim", "The simulated machine for the crane backend on a desk: the plant behind the frame map's valve frames, "
                     "its joint sensors and joysticks (enable held) on the CAN interface, and a simulated Livox Avia for "
                     "each backend.crane_io.lidars entry, following the crane (until --seconds or SIGINT/SIGTERM)");
  machine_sim->add_option("--config", machine_sim_options.config_file, "server.json (default: the shipped one)")
      ->check(CLI::ExistingFile);
  machine_sim->add_option("--interface", machine_sim_options.interface, "CAN interface (default: the frame map's)");
  machine_sim->add_option("--scene", machine_sim_options.scene_file, "the yard (default: the config's sim.scene)")
      ->check(CLI::ExistingFile);
  machine_sim->add_option("--first-address", machine_sim_options.first_address,
                          "LiDARs named by broadcast code take this address and the next ones (default 127.0.0.2)");
  machine_sim->add_option("--seconds", machine_sim_options.seconds, "stop after this long (default: until a signal)")
      ->check(CLI::Range(0.0, 1e6));

  server::LidarDumpOptions lidar_dump_options;
  CLI::App* lidar_dump = app.add_subcommand(
      "lidar-dump", "Find a Livox device (SDK 1: Avia, Mid-40/70, Horizon, Tele; --model mid360: SDK 2), start it and "
                    "print once a second what it sends: packets, points, loss, drops and its status (until --seconds or "
                    "SIGINT/SIGTERM)");
  lidar_dump->add_option("--model", lidar_dump_options.model, "avia (Livox SDK 1, default) or mid360 (SDK 2)");
  lidar_dump->add_option("--broadcast-code", lidar_dump_options.broadcast_code, "avia: the device to take (default: the first heard)");
  lidar_dump->add_option("--serial", lidar_dump_options.serial, "mid360: the device to take (default: the first heard)");
  lidar_dump->add_option("--device-ip", lidar_dump_options.device_ip, "... or the one at this address");
  lidar_dump->add_option("--host-ip", lidar_dump_options.host_ip, "our address on the LiDAR's network (default 127.0.0.1)");
  lidar_dump->add_option("--detection-target", lidar_dump_options.detection_target,
                         "mid360: where detections go without --device-ip (default 255.255.255.255)");
  lidar_dump->add_option("--discovery-port", lidar_dump_options.discovery_port, "our broadcast / detection port (default 55000; mid360 56000)");
  lidar_dump->add_option("--cmd-port", lidar_dump_options.cmd_port, "our command port (default 55501; mid360 56101; 0 = any)");
  lidar_dump->add_option("--data-port", lidar_dump_options.data_port, "our data port (default 56001; mid360 56301; 0 = any)");
  lidar_dump->add_option("--seconds", lidar_dump_options.seconds, "stop after this long (default: until a signal)")
      ->check(CLI::Range(0.0, 1e6));
  lidar_dump->add_flag("--json", lidar_dump_options.json, "One JSON object a line instead of text");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  const std::string command = app.get_subcommands().front()->get_name();
  try {
    if (*scenario) return runScenarioCommand(scenario_file, trace_file, plot_file, scenario_config_dir, scenario_wall_clock,
                                              scenario_record);
    if (*bench) return runBenchCommand(bench_name, bench_json, bench_check, crane_file, perception_file, server_bench);
    if (*edf) return server::runEdfCommand(edf_command);
    if (*plan) return server::runPlanCommand(plan_command);
    if (*coverage) return server::runCoverageCommand(coverage_command);
    if (*config_check) {
      const server::Configuration c = server::loadConfiguration(server::resolveServeConfig(config_options));
      std::printf("%s\n", server::describeConfiguration(c).dump(2).c_str());
      return 0;
    }
    if (*token_add) return server::runTokenAddCommand(token_add_options);
    if (*log_command) return server::runLogCommand(log_options);
    if (*can_dump) return can::runCanDumpCommand(can_dump_command);
    if (*can_sim) return can::runCanSimCommand(can_sim_command);
    if (*lidar_sim) return server::runLidarSimCommand(lidar_sim_options);
    if (*machine_sim) return server::runMachineSimCommand(machine_sim_options);
    if (*lidar_dump) return server::runLidarDumpCommand(lidar_dump_options);
    if (*serve) {
      if (serve_port >= 0) serve_options.port = serve_port;
      if (!serve_log_level.empty()) serve_options.log_level = serve_log_level;
      if (!serve_blackbox.empty()) serve_options.blackbox_path = serve_blackbox;
      return server::runServeCommand(serve_options);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "craneassist %s: error: %s\n", command.c_str(), e.what());
    return 2;
  }
  return 0;
}
