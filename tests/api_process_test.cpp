// The service as a process on the real crane's backend, killed mid-move (issue 17,
// "process death"): `craneassist serve` with its CAN bus the seam (--can-fd, one end of a
// socketpair that this test keeps open), the simulated machine (server/machine) on the far
// end with its two column Avias on loopback UDP.
// - SIGKILL while the crane moves on a goal: no more valve frames; the machine's valve
//   controller applies its own timeout (can.json timeouts.valve_controller_timeout_s), closes
//   every spool once, and the crane comes to rest.
// - A restart finds the crane where it stands (status q = the machine's joints), and sends no
//   open spool until an operator commands a move: an enable button held through the restart
//   counts as released until pressed again; then it moves.
#include <gtest/gtest.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <random>
#include <set>

#include "server/can/can_socket.hpp"
#include "server/can/frame_map.hpp"
#include "server/configuration.hpp"
#include "server/lidar/livox_driver.hpp"
#include "server/machine/crane_machine.hpp"
#include "tests/api_test_support.hpp"

namespace craneassist::tests {
namespace {

int freeTcpPort() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
  socklen_t n = sizeof a;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &n);
  ::close(fd);
  return ntohs(a.sin_port);
}

// `craneassist serve ARGS...` as a child process; `bus_fd` (when not -1) becomes its
// descriptor 3 (for --can-fd 3). Killed with SIGKILL at the latest when it goes.
class ServeProcess {
 public:
  explicit ServeProcess(std::vector<std::string> args, int bus_fd = -1) {
    args.insert(args.begin(), {CRANEASSIST_BIN, "serve"});
    std::vector<char*> argv;
    for (std::string& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    pid_ = ::fork();
    if (pid_ == 0) {
      if (bus_fd >= 0) ::dup2(bus_fd, 3);
      ::execv(CRANEASSIST_BIN, argv.data());
      ::_exit(127);
    }
  }
  // On the crane backend with its CAN bus the seam.
  ServeProcess(const std::string& config, int bus_fd)
      : ServeProcess({"--config", config, "--can-fd", "3", "--log-level", "warning"}, bus_fd) {}
  ~ServeProcess() {
    if (pid_ > 0) kill(SIGKILL);
  }
  void kill(int signal) {
    ::kill(pid_, signal);
    int status = 0;
    ::waitpid(pid_, &status, 0);
    pid_ = -1;
  }

 private:
  pid_t pid_ = -1;
};

// Joins as the operator once the process listens (it loads and plans its start first).
std::unique_ptr<WsTestClient> joinOperator(int port, const std::string& token) {
  const Clock::time_point start = Clock::now();
  while (secondsSince(start) < 20) {
    auto c = std::make_unique<WsTestClient>();
    if (c->connect(kHost, port).ok) {
      c->send(msg::hello("operator", token));
      if (c->next("welcome", 3.0)) {
        c->setHeartbeat(true);
        return c;
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  return nullptr;
}

// A fresh map from the live LiDARs (a goal before it is refused with map_stale).
bool mapped(WsTestClient& op) {
  return readStatusesUntil(
             op, [](const json& s) { return s.at("map_version").get<std::uint64_t>() >= 3 && s.at("map_age").get<double>() < 0.5; },
             15.0)
      .matched;
}

double maxTrueSpeed(machine::CraneMachine& m, double over_s) {
  const crane::JointVectorD a = m.trueJoints();
  std::this_thread::sleep_for(std::chrono::duration<double>(over_s));
  const crane::JointVectorD b = m.trueJoints();
  return (b - a).head<crane::kActuated>().cwiseAbs().maxCoeff() / over_s;
}

TEST(ServiceProcess, KilledMidMoveTheValveControllerStopsTheCraneAndARestartMovesOnlyOnCommand) {
  // The configuration: the shipped server.json on the crane backend with two live Avias at
  // their addresses, every file named absolutely.
  const std::string dir = kRoot + "/deploy/config/";
  json cfg = readJson(dir + "server.json");
  const int port = freeTcpPort();
  cfg["port"] = port;
  cfg["web_root"] = kRoot + "/web/dist";
  json& b = cfg["backend"];
  b["kind"] = "crane";
  for (const char* f : {"crane", "mpc", "navigator", "perception"}) b[f] = dir + b[f].get<std::string>();
  b["sim"]["scene"] = kRoot + "/deploy/scenes/yard_open.json";
  json& io = b["crane_io"];
  io.erase("replay_dir");
  io.erase("replay_hz");
  io["can_config"] = dir + "can.json";
  io["lidars"] = json::array();
  const char* mounts[2] = {"column_avia_left", "column_avia_top"};
  const char* addresses[2] = {"127.0.0.71", "127.0.0.72"};
  for (int i = 0; i < 2; ++i) {
    io["lidars"].push_back({{"mount", mounts[i]}, {"model", "avia"}, {"device_ip", addresses[i]}, {"host_ip", "127.0.0.1"},
                            {"cmd_port", 0}, {"data_port", 0}, {"discovery_port", 0}});
  }
  cfg["blackbox"]["path"] = ::testing::TempDir() + "/craneassist_process_blackbox.db";
  const std::string config_file = ::testing::TempDir() + "/craneassist_process_server.json";
  std::ofstream(config_file) << cfg.dump(2);

  ServerConfig sim_view = shippedTestConfig();
  const server::Configuration all = server::loadConfiguration(sim_view);
  const can::FrameMap map = can::loadFrameMap(dir + "can.json");
  int bus[2];
  ASSERT_EQ(::socketpair(AF_UNIX, SOCK_SEQPACKET, 0, bus), 0);
  machine::CraneMachine machine(all.crane, map, can::CanSocket::fromFd(bus[1]), all.sim_start, all.scene);
  for (int i = 0; i < 2; ++i) {
    lidar::DeviceSimSettings d;
    d.address = addresses[i];
    d.broadcast_code = std::string("0TFDG3U9910143") + std::to_string(i);
    d.discovery_port = lidar::freeUdpPort();  // nobody listens: the driver has the address
    machine.addLidar(mounts[i], all.perception, d);
  }
  machine.start();
  const std::string token = cfg["tokens"]["operator"][0].get<std::string>();

  // 1. A goal, and the process killed while the crane moves on it.
  auto service = std::make_unique<ServeProcess>(config_file, bus[0]);
  auto op = joinOperator(port, token);
  ASSERT_TRUE(op) << "the service never let the operator in";
  ASSERT_TRUE(mapped(*op)) << "no map from the live LiDARs";
  machine.pressEnable();
  ASSERT_TRUE(op->send(msg::goal("g1", kGoalX, kGoalY, kGoalZ, 0)));
  const std::optional<json> a1 = op->ack("g1", 3.0);
  ASSERT_TRUE(a1.has_value());
  ASSERT_EQ(a1->at("ok"), true) << a1->dump();
  const StatusRun moving = readStatusesUntil(*op, stateIs("moving"), 15.0);
  ASSERT_TRUE(moving.matched) << joined(stateSequence(moving.seen)) << "; "
                              << (moving.seen.empty() ? "-" : moving.seen.back().dump());
  op->pump(1.5);
  const double speed_before = maxTrueSpeed(machine, 0.1);
  EXPECT_GT(speed_before, 0.02) << "the crane hardly moves";
  const std::uint64_t timeouts_before = machine.counters().valve_timeouts;
  service->kill(SIGKILL);
  op.reset();
  std::this_thread::sleep_for(std::chrono::duration<double>(map.valve_controller_timeout_s + 0.1));
  EXPECT_EQ(machine.counters().valve_timeouts, timeouts_before + 1) << "the valve controller did not time out";
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  EXPECT_LT(maxTrueSpeed(machine, 0.5), 0.005) << "the crane still moves 1.5 s after the service died";
  const crane::JointVectorD rest = machine.trueJoints();

  // 2. The restart finds it there and sends no open spool while nobody commands. A new
  // process's CAN socket sees only what comes after it opened it: the frames that piled up
  // on the seam while no process read it go first (a socketpair keeps them; a bus does not).
  can_frame stale{};
  int backlog = 0;
  while (::recv(bus[0], &stale, sizeof stale, MSG_DONTWAIT) == static_cast<ssize_t>(sizeof stale)) ++backlog;
  EXPECT_GT(backlog, 0);
  service = std::make_unique<ServeProcess>(config_file, bus[0]);
  op = joinOperator(port, token);
  ASSERT_TRUE(op) << "the restarted service never let the operator in";
  ASSERT_TRUE(mapped(*op));
  const json st = op->allOf("status").back();
  for (int j = 0; j < crane::kActuated; ++j) EXPECT_NEAR(st.at("q")[j].get<double>(), rest[j], 0.02) << "joint " << j;
  EXPECT_NE(st.at("state"), "moving") << st.dump();
  EXPECT_TRUE(st.at("goal").is_null()) << "the old goal came back";
  const std::uint64_t open_before = machine.counters().valve_frames_moving;
  const StatusRun idle = readStatusesUntil(*op, [](const json&) { return false; }, 3.0);
  std::string seen;
  for (const json& s : idle.seen) {
    seen += "\n  " + s.at("state").get<std::string>() + " qd " + s.at("qd").dump() + " sway " + s.at("sway_angles").dump() +
            " solver " + s.at("solver_status").get<std::string>();
  }
  EXPECT_EQ(machine.counters().valve_frames_moving, open_before) << "a spool opened without a command" << seen;
  EXPECT_LT((machine.trueJoints() - rest).head<crane::kActuated>().cwiseAbs().maxCoeff(), 0.01);

  // 3. A goal under the enable held through the restart: not a move (enable_released); the
  // operator presses the enable again, and it moves.
  ASSERT_TRUE(op->send(msg::goal("g2", kGoalX, kGoalY, kGoalZ, 0)));
  const std::optional<json> a = op->ack("g2", 3.0);
  ASSERT_TRUE(a.has_value());
  EXPECT_EQ(a->at("ok"), true) << a->dump();
  const StatusRun held = readStatusesUntil(*op, stopCodeIs("enable_released"), 5.0);
  EXPECT_TRUE(held.matched) << joined(stateSequence(held.seen));
  EXPECT_EQ(machine.counters().valve_frames_moving, open_before) << "moved under an enable held through the restart";
  machine.pressEnable();
  const StatusRun again = readStatusesUntil(*op, stateIs("moving"), 15.0);
  ASSERT_TRUE(again.matched) << joined(stateSequence(again.seen));
  op->pump(1.0);
  EXPECT_GT(machine.counters().valve_frames_moving, open_before);
  op.reset();
  service->kill(SIGTERM);
  ::close(bus[0]);
  std::cout << "[ info ] killed mid-move at " << speed_before << " rad/s (largest joint rate); the valve controller's timeout "
            << map.valve_controller_timeout_s << " s\n";
}

TEST(ServiceProcess, KilledTwentyTimesMidMoveEveryAckedCommandIsInTheBlackBox) {
  // Issue 18's test of the black box: the service killed with SIGKILL 20 times while the
  // crane moves and the operator keeps sending commands; every command the operator saw
  // acknowledged (accepted) before the kill is in the black box afterwards. The kill
  // comes at a random moment, often with commands in flight.
  const std::string dir = ::testing::TempDir() + "/craneassist_kill_blackbox";
  std::filesystem::remove_all(dir);
  const std::string db = dir + "/blackbox.db";
  const std::string token = server::firstPlainToken(shippedTestConfig().operator_tokens);
  std::mt19937 rng(18);
  std::set<std::string> answered;
  int sent = 0;
  for (int run = 0; run < 20; ++run) {
    const int port = freeTcpPort();
    ServeProcess service({"--sim", "--config", kRoot + "/deploy/config/server.json", "--scene",
                          kRoot + "/deploy/scenes/yard_open.json", "--port", std::to_string(port), "--blackbox", db,
                          "--log-level", "error"});
    auto op = joinOperator(port, token);
    ASSERT_TRUE(op) << "run " << run << ": the service never let the operator in";
    ASSERT_TRUE(readStatusesUntil(*op, [](const json& s) { return s.at("map_version").get<std::uint64_t>() >= 1; }, 10.0).matched);
    const std::string tag = std::string("r").append(std::to_string(run));
    const std::string goal = tag + "-goal";
    const bool a = run % 2 == 0;
    op->send(msg::goal(goal, a ? 4.0 : 5.0, a ? 2.5 : -1.5, 1.5, 0.0));
    ++sent;
    ASSERT_TRUE(op->ack(goal, 3.0).has_value()) << "run " << run;
    readStatusesUntil(*op, [](const json& s) { return s.at("state") == "moving"; }, 8.0);
    const int commands = 3 + static_cast<int>(rng() % 10);
    for (int k = 0; k < commands; ++k) {
      op->send(json({{"type", "mode"}, {"id", tag + "-m" + std::to_string(k)}, {"mode", "auto"}}));
      ++sent;
      op->pump(0.02 + 0.01 * static_cast<double>(rng() % 8));
    }
    // A burst, and the kill while it is in flight (read, being answered, or committed).
    for (int k = 0; k < 5; ++k) {
      op->send(json({{"type", "mode"}, {"id", tag + "-b" + std::to_string(k)}, {"mode", "auto"}}));
      ++sent;
    }
    op->pump(0.001 * static_cast<double>(rng() % 4));
    service.kill(SIGKILL);
    op->pump(0.2);  // what the service had sent before it died
    for (const json& ack : op->allOf("ack")) {
      if (ack.at("ok").get<bool>()) answered.insert(ack.at("id").get<std::string>());
    }
  }
  std::set<std::string> recorded;
  for (const server::BlackBoxRow& row : server::readBlackBox(db, 0, 1e300, "command")) recorded.insert(row.record.command_id);
  std::vector<std::string> lost;
  for (const std::string& id : answered) {
    if (!recorded.count(id)) lost.push_back(id);
  }
  std::printf("black box after 20 kills: %zu commands sent, %zu acked before the kill, %zu of them lost\n",
              static_cast<std::size_t>(sent), answered.size(), lost.size());
  EXPECT_GT(answered.size(), 60u) << "too few acked commands to judge";
  EXPECT_TRUE(lost.empty()) << lost.size() << " acked commands are not in the black box, the first " << lost.front();
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace craneassist::tests
