// The fleet's payloads (fleet/README.md, "Topics"): the fields the fleet page reads, in
// the units the README names, with nothing non-finite on the wire.
#include "server/fleet_telemetry.hpp"

#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <thread>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "fleet/local/broker.hpp"
#include "fleet/local/subscriber.hpp"
#include "server/clock.hpp"
#include "server/control_loop.hpp"

namespace craneassist::server {
namespace {

ControlSnapshot stoppedSnapshot() {
  ControlSnapshot snap;
  snap.status.state = "stopped";
  snap.status.mode = "auto";
  snap.status.stop_reason = protocol::StopReasonInfo{"operator_stop", "Stopped by the operator."};
  snap.status.gripper = {5.5, -1.0, 2.0, 0.25};
  snap.status.clearance = {1.5, std::numeric_limits<double>::infinity(), 0.75};
  snap.status.map_age = 0.3;
  snap.status.loop_overruns = 2;
  return snap;
}

TEST(FleetTelemetry, TheStatusPayloadCarriesStateModeStopAndHolderWithNoNonFiniteNumber) {
  const FleetTelemetry::LastStop last{"operator_stop", "Stopped by the operator.", 1766000000.5};
  const auto j = nlohmann::json::parse(
      FleetTelemetry::statusPayload("crane-07", stoppedSnapshot(), 42, 1766000001.0, last, "operator-1 'cab' (10.0.0.2)"));
  EXPECT_EQ(j.at("crane_id"), "crane-07");
  EXPECT_EQ(j.at("seq"), 42);
  EXPECT_DOUBLE_EQ(j.at("utc").get<double>(), 1766000001.0);
  EXPECT_EQ(j.at("state"), "stopped");
  EXPECT_EQ(j.at("mode"), "auto");
  EXPECT_EQ(j.at("stop_reason"), "operator_stop");
  EXPECT_EQ(j.at("stop_text"), "Stopped by the operator.");
  EXPECT_EQ(j.at("last_stop").at("code"), "operator_stop");
  EXPECT_DOUBLE_EQ(j.at("last_stop").at("utc").get<double>(), 1766000000.5);
  EXPECT_EQ(j.at("authority_holder"), "operator-1 'cab' (10.0.0.2)");
  ASSERT_EQ(j.at("clearance_m").size(), 3u);
  EXPECT_DOUBLE_EQ(j.at("clearance_m")[0].get<double>(), 1.5);
  EXPECT_TRUE(j.at("clearance_m")[1].is_null());  // infinite: null, never a bare Infinity
  ASSERT_EQ(j.at("gripper").size(), 4u);
  EXPECT_DOUBLE_EQ(j.at("gripper")[3].get<double>(), 0.25);
  EXPECT_DOUBLE_EQ(j.at("map_age_s").get<double>(), 0.3);
  EXPECT_EQ(j.at("loop_overruns"), 2);
}

TEST(FleetTelemetry, ARunningCraneWithNoStopAndNoHolderSaysNullNotEmptyStrings) {
  ControlSnapshot snap = stoppedSnapshot();
  snap.status.state = "moving";
  snap.status.stop_reason.reset();
  snap.status.map_age = std::nan("");
  const auto j = nlohmann::json::parse(FleetTelemetry::statusPayload("c1", snap, 1, 1.0, std::nullopt, ""));
  EXPECT_TRUE(j.at("stop_reason").is_null());
  EXPECT_EQ(j.at("stop_text"), "");
  EXPECT_TRUE(j.at("last_stop").is_null());
  EXPECT_TRUE(j.at("authority_holder").is_null());
  EXPECT_TRUE(j.at("map_age_s").is_null());
}

TEST(FleetTelemetry, AnEventPayloadNamesItsRunAndSeqAndKeepsTheEventsFields) {
  protocol::Event e;
  e.time = 12.5;
  e.kind = "stop";
  e.text = "Stopped: no way through.";
  e.code = "no_path";
  e.session = "operator-1";
  const auto j = nlohmann::json::parse(FleetTelemetry::eventPayload("c1", "1766000000000000000", 9, 1766000002.0, e));
  EXPECT_EQ(j.at("crane_id"), "c1");
  EXPECT_EQ(j.at("run"), "1766000000000000000");
  EXPECT_EQ(j.at("seq"), 9);
  EXPECT_DOUBLE_EQ(j.at("utc").get<double>(), 1766000002.0);
  EXPECT_DOUBLE_EQ(j.at("time").get<double>(), 12.5);
  EXPECT_EQ(j.at("kind"), "stop");
  EXPECT_EQ(j.at("code"), "no_path");
  EXPECT_EQ(j.at("text"), "Stopped: no way through.");
  EXPECT_EQ(j.at("session"), "operator-1");
}

TEST(FleetTelemetry, TheHealthPayloadSaysStartingBeforeTheFirstCycleAndCarriesThePublishersCounters) {
  fleet::PublisherStats stats;
  stats.telemetry_dropped = 3;
  stats.events_held = 4;
  stats.events_lost = 1;
  stats.reconnects = 2;
  stats.publisher_cpu_s = 0.125;
  const auto before = nlohmann::json::parse(FleetTelemetry::healthPayload("c1", nullptr, stats, 5.0));
  EXPECT_FALSE(before.at("ok").get<bool>());
  EXPECT_EQ(before.at("state"), "starting");
  const ControlSnapshot snap = stoppedSnapshot();
  const auto j = nlohmann::json::parse(FleetTelemetry::healthPayload("c1", &snap, stats, 6.0));
  EXPECT_TRUE(j.at("ok").get<bool>());
  EXPECT_EQ(j.at("crane_id"), "c1");
  EXPECT_EQ(j.at("state"), "stopped");
  EXPECT_DOUBLE_EQ(j.at("utc").get<double>(), 6.0);
  EXPECT_EQ(j.at("fleet").at("telemetry_dropped"), 3);
  EXPECT_EQ(j.at("fleet").at("events_held"), 4);
  EXPECT_EQ(j.at("fleet").at("events_lost"), 1);
  EXPECT_EQ(j.at("fleet").at("reconnects"), 2);
  EXPECT_DOUBLE_EQ(j.at("fleet").at("publisher_cpu_s").get<double>(), 0.125);
}

// The service's way, against a real mosquitto: the control thread's snapshots (their
// events among them) and the network thread's events from two threads at once; every
// event arrives once, numbered 1, 2, ... in the order it was handed over per thread; the
// status is at about 1 Hz with the authority holder; a clean stop says shutdown.
TEST(FleetTelemetry, TwoThreadsEventsAndTheStatusReachTheBrokerNumberedWithoutAGap) {
  if (!fleet::local::mosquittoInstalled()) GTEST_SKIP() << fleet::local::kMosquitto << " is not installed";
  fleet::local::TempDir dir;
  fleet::local::Broker broker(dir.path());
  ASSERT_TRUE(broker.start()) << broker.log();
  fleet::local::Subscriber page({.port = broker.port(), .client_id = "", .clean_session = true, .username = {}, .password = {},
                                 .ca_file = {}, .topics = {"craneassist/#"}, .qos = 1});
  ASSERT_TRUE(page.waitConnected(5));
  fleet::FleetConfig config;
  config.enabled = true;
  config.crane_id = "t1";
  config.port = broker.port();
  FleetTelemetry fleet(config, "9.9.9", "http://127.0.0.1:1/dashboard");
  fleet.start();
  fleet.authorityHolder("operator-1 'cab' (127.0.0.1)");
  constexpr int kCycles = 25, kPerCycle = 2, kNetwork = 30;
  std::thread control([&] {
    for (int cycle = 0; cycle < kCycles; ++cycle) {
      ControlSnapshot s = stoppedSnapshot();
      s.status.state = "moving";
      for (int k = 0; k < kPerCycle; ++k) {
        protocol::Event e;
        e.time = serviceTime();
        e.kind = "state";
        e.text = "control " + std::to_string(cycle * kPerCycle + k);
        s.events.push_back(std::move(e));
      }
      fleet.snapshot(std::make_shared<const ControlSnapshot>(std::move(s)));
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  });
  std::thread network([&] {
    for (int i = 0; i < kNetwork; ++i) {
      protocol::Event e;
      e.time = serviceTime();
      e.kind = "connection";
      e.text = "network " + std::to_string(i);
      fleet.event(e);
      std::this_thread::sleep_for(std::chrono::milliseconds(70));
    }
  });
  control.join();
  network.join();
  const std::size_t total = kCycles * kPerCycle + kNetwork;
  const auto events = [](const std::vector<fleet::local::Received>& all) {
    std::vector<nlohmann::json> out;
    for (const auto& r : all) {
      if (r.topic == "craneassist/t1/events") out.push_back(r.payload);
    }
    return out;
  };
  ASSERT_TRUE(page.waitUntil([&](const auto& all) { return events(all).size() >= total; }, 10));
  fleet.stop();
  ASSERT_TRUE(page.waitUntil(
      [](const auto& all) {
        return std::any_of(all.begin(), all.end(), [](const auto& r) {
          return r.topic == "craneassist/t1/online" && r.payload.value("reason", "") == "shutdown";
        });
      },
      5));
  const std::vector<fleet::local::Received> all = page.messages();
  const std::vector<nlohmann::json> got = events(all);
  ASSERT_EQ(got.size(), total);
  std::map<std::string, int> next{{"control", 0}, {"network", 0}};
  for (std::size_t i = 0; i < got.size(); ++i) {
    EXPECT_EQ(got[i].at("seq"), i + 1);
    EXPECT_EQ(got[i].at("run"), fleet.run());
    const std::string text = got[i].at("text");
    const std::string who = text.substr(0, text.find(' '));
    EXPECT_EQ(std::stoi(text.substr(text.find(' ') + 1)), next[who]++) << "per thread in the order handed over";
  }
  int statuses = 0;
  for (const auto& r : all) {
    if (r.topic != "craneassist/t1/status") continue;
    ++statuses;
    EXPECT_EQ(r.payload.at("authority_holder"), "operator-1 'cab' (127.0.0.1)");
  }
  EXPECT_GE(statuses, 2);  // 2.5 s of cycles at status_hz 1
  EXPECT_LE(statuses, 4);
  EXPECT_EQ(fleet.stats().events_lost, 0u);
}

}  // namespace
}  // namespace craneassist::server
