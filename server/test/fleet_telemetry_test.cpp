// The fleet's payloads (fleet/README.md, "Topics"): the fields the fleet page reads, in
// the units the README names, with nothing non-finite on the wire.
#include "server/fleet_telemetry.hpp"

#include <cmath>
#include <limits>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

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

}  // namespace
}  // namespace craneassist::server
