// API tests: the WebSocket protocol (protocol/README.md, DESIGN.md "WebSocket protocol")
// against the service on the simulated crane, through real sockets on 127.0.0.1.
//
// Each test starts its own Service (port 0) from the shipped deploy/config/server.json,
// on the open yard unless it says otherwise, and talks to it with WsTestClient. The crane
// moves in real time, so the tests that drive it take their seconds; the expected numbers
// come from the configuration files (rates, limits, watchdog periods), read here on their
// own rather than taken from the code under test.
//
// The API tests' shared pieces: helpers over status messages, the fixture that starts the
// service from the shipped server.json, and the goal of the moving tests. Included by
// api_session_test.cpp and api_motion_test.cpp only.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <limits>
#include <map>
#include <memory>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <linux/can.h>
#include <nlohmann/json.hpp>
#include <sys/socket.h>
#include <unistd.h>

#include "control/crane/collision_spheres.hpp"
#include "perception/perception_config.hpp"
#include "perception/perception_pipeline.hpp"
#include "perception/point_cloud_io.hpp"
#include "perception/scene.hpp"
#include "perception/simulated_lidar.hpp"
#include "server/perception_worker.hpp"
#include "server/server_config.hpp"
#include "server/service.hpp"
#include "server/sim_backend.hpp"
#include "tests/service_test_support.hpp"
#include "tests/ws_test_client.hpp"

namespace craneassist::tests {

using nlohmann::json;
using server::ServerConfig;
using server::Service;

// ---- small helpers ------------------------------------------------------------------------


inline json readJson(const std::string& path) {
  std::ifstream in(path);
  EXPECT_TRUE(in.good()) << "cannot read " << path;
  return json::parse(in);
}

inline std::string stopCode(const json& status) {
  const json& r = status.at("stop_reason");
  return r.is_null() ? std::string() : r.at("code").get<std::string>();
}

inline double distanceToGoal(const json& status, double x, double y, double z) {
  const json& g = status.at("gripper");
  return std::hypot(g.at("x").get<double>() - x, g.at("y").get<double>() - y, g.at("z").get<double>() - z);
}

inline double maxActuatedSpeed(const json& status) {
  double v = 0;
  for (int i = 0; i < 5; ++i) v = std::max(v, std::abs(status.at("qd")[i].get<double>()));
  return v;
}

// The distinct states in order ("planning", "moving", ...), consecutive repeats merged.
inline std::vector<std::string> stateSequence(const std::vector<json>& statuses) {
  std::vector<std::string> out;
  for (const json& s : statuses) {
    const std::string st = s.at("state").get<std::string>();
    if (out.empty() || out.back() != st) out.push_back(st);
  }
  return out;
}

inline std::string joined(const std::vector<std::string>& v) {
  std::string s;
  for (const std::string& x : v) s += (s.empty() ? "" : " -> ") + x;
  return s;
}

// True when `wanted` appears in `seq` in this order (not necessarily adjacent).
inline bool inOrder(const std::vector<std::string>& seq, const std::vector<std::string>& wanted) {
  std::size_t k = 0;
  for (const std::string& s : seq) {
    if (k < wanted.size() && s == wanted[k]) ++k;
  }
  return k == wanted.size();
}

struct StatusRun {
  std::vector<json> seen;  // every status read, in order, the matching one last
  bool matched = false;
};

// Reads the status stream in order until `until` holds for one (or the time is up).
inline StatusRun readStatusesUntil(WsTestClient& c, const std::function<bool(const json&)>& until, double timeout_s) {
  StatusRun run;
  const Clock::time_point start = Clock::now();
  while (secondsSince(start) < timeout_s) {
    std::optional<json> s = c.next("status", timeout_s - secondsSince(start));
    if (!s) break;
    run.seen.push_back(*s);
    if (until(*s)) {
      run.matched = true;
      break;
    }
  }
  return run;
}

inline std::function<bool(const json&)> stateIs(const std::string& state) {
  return [state](const json& s) { return s.at("state") == state; };
}
inline std::function<bool(const json&)> stopCodeIs(const std::string& code) {
  return [code](const json& s) { return stopCode(s) == code; };
}

// Reads the status stream until the actuated joints have stayed below `speed` for 1 s
// (10 frames at 10 Hz).
inline StatusRun readUntilAtRest(WsTestClient& c, double speed, double timeout_s) {
  int still = 0;
  return readStatusesUntil(
      c,
      [&](const json& s) {
        still = maxActuatedSpeed(s) < speed ? still + 1 : 0;
        return still >= 10;
      },
      timeout_s);
}

inline double vmRssMiB() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmRSS:", 0) == 0) {
      std::istringstream is(line.substr(6));
      double kb = 0;
      is >> kb;
      return kb / 1024.0;
    }
  }
  return -1;
}

// The actuated joints' acceleration limits, read from the crane file itself.
inline std::array<double, 5> accelerationLimits(const std::string& crane_file) {
  const json crane = readJson(crane_file);
  const char* names[5] = {"slew", "boom", "arm", "telescope", "rotator"};
  std::array<double, 5> a{};
  for (int i = 0; i < 5; ++i) a[i] = crane.at("joints").at(names[i]).at("max_acceleration").get<double>();
  return a;
}

// Samples the crane's true joints (the simulation's ground truth) on its own thread and
// keeps the smallest distance of any collision sphere of the crane to a box (true
// geometry, not the map).
class TrueClearanceMonitor {
 public:
  TrueClearanceMonitor(const crane::CraneModel& model, std::function<crane::JointVectorD()> joints, const perception::Box& box)
      : model_(model), joints_(std::move(joints)), box_(box) {
    thread_ = std::thread([this] {
      while (!stop_.load()) {
        sample();
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
      }
    });
  }
  ~TrueClearanceMonitor() { stop(); }
  void stop() {
    if (thread_.joinable()) {
      stop_.store(true);
      thread_.join();
    }
  }
  double minimum() const { return min_.load(); }
  int samples() const { return samples_.load(); }

 private:
  void sample() {
    const crane::SphereSet<double> s = crane::collisionSpheres(model_, joints_());
    double d = std::numeric_limits<double>::infinity();
    for (int link = 0; link < crane::kLinks; ++link) {
      for (int k = 0; k < s.count[link]; ++k) {
        d = std::min(d, perception::distanceToBox(box_, s.center[link][k]) - s.radius[link][k]);
      }
    }
    if (d < min_.load()) min_.store(d);
    ++samples_;
  }
  const crane::CraneModel& model_;
  std::function<crane::JointVectorD()> joints_;
  perception::Box box_;
  std::atomic<double> min_{std::numeric_limits<double>::infinity()};
  std::atomic<int> samples_{0};
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

// ---- the fixture ------------------------------------------------------------------------

class Api : public ::testing::Test {
 protected:
  // The shipped config with the test's changes: open yard, short shutdown wait.

  void start(const std::function<void(ServerConfig&)>& adjust = nullptr, server::ServiceSeams seams = {}) {
    config_ = shippedTestConfig();
    if (adjust) adjust(config_);
    service_ = std::make_unique<Service>(config_, seams);
    service_->start();
    ASSERT_GT(service_->port(), 0);
  }

  void TearDown() override {
    if (service_) service_->shutdown();
    service_.reset();
  }

  int port() const { return service_->port(); }
  std::string operatorToken() const { return server::firstPlainToken(config_.operator_tokens); }
  std::string viewerToken() const { return server::firstPlainToken(config_.viewer_tokens); }
  // How join() connects (tls_ca set: over WSS).
  ConnectOptions connect_;

  // A connected client that said hello and got its welcome (stored in *welcome).
  std::unique_ptr<WsTestClient> join(const std::string& role, json* welcome = nullptr) {
    auto c = std::make_unique<WsTestClient>();
    const ConnectResult r = c->connect(kHost, port(), connect_);
    EXPECT_TRUE(r.ok) << r.error;
    if (!r.ok) return c;
    c->send(msg::hello(role, role == "operator" ? operatorToken() : viewerToken()));
    std::optional<json> w = c->next("welcome", 3.0);
    EXPECT_TRUE(w.has_value()) << "no welcome for the " << role;
    if (w && welcome) *welcome = *w;
    if (role == "operator") c->setHeartbeat(true);
    return c;
  }

  // Waits until the control loop runs on a distance field (a goal sent before the first
  // map ends in map_stale at once).
  static void waitForMap(WsTestClient& c) {
    const StatusRun run = readStatusesUntil(
        c, [](const json& s) { return s.at("map_version").get<std::uint64_t>() >= 1 && s.at("map_age").get<double>() < 0.5; },
        10.0);
    ASSERT_TRUE(run.matched) << "no distance field 10 s after the start";
  }

  // Sends a goal as the operator, expects ok, and waits until the crane moves on it.
  void driveTo(WsTestClient& op, const std::string& id, double x, double y, double z) {
    ASSERT_NO_FATAL_FAILURE(waitForMap(op));
    ASSERT_TRUE(op.send(msg::goal(id, x, y, z, 0.0)));
    const std::optional<json> a = op.ack(id, 3.0);
    ASSERT_TRUE(a.has_value()) << "no ack for goal " << id;
    ASSERT_TRUE(a->at("ok").get<bool>()) << a->dump();
    const StatusRun run = readStatusesUntil(op, stateIs("moving"), 15.0);
    ASSERT_TRUE(run.matched) << "never moving; states " << joined(stateSequence(run.seen));
  }

  ServerConfig config_;
  std::unique_ptr<Service> service_;
};

// The goal of the moving tests: on the open side of the yard, 2.2 m from the start pose
// (server.json's start_ee [5.5, 0, 2, 0]), well inside the reach.
inline constexpr double kGoalX = 4.0, kGoalY = 2.5, kGoalZ = 1.5;

}  // namespace craneassist::tests
