// API tests, faults injected into the simulated backend (control/sim/faults.hpp) while the
// service runs: each must end in its stop reason on the wire, with the valves neutral where
// the readings cannot be trusted, every status still well-formed (finite numbers), and the
// service alive and answering afterwards. The closed-loop figures of every fault (limits,
// decelerations) are tests/watchdog_scenarios_test.cpp's; these prove the service's own
// paths: the planner thread's exception guard, the control loop's joint check, the
// perception thread held in the backend, the simulated sensors' frame stamps, the bus.
#include <gtest/gtest.h>

#include <cmath>

#include "control/sim/faults.hpp"
#include "server/control_loop.hpp"
#include "server/planner_worker.hpp"
#include "tests/api_test_support.hpp"

namespace craneassist::tests {
namespace {

using sim::Fault;
using sim::FaultKind;

Fault fault(FaultKind kind, double duration_s) {
  Fault f;
  f.kind = kind;
  f.duration = duration_s;
  return f;
}

// Every number of a status is a number (a NaN reading would reach the wire as null).
void expectWellFormed(const json& status) {
  for (const char* key : {"q", "qd", "sway_angles", "sway_rates", "clearance"}) {
    for (const json& v : status.at(key)) ASSERT_TRUE(v.is_number()) << key << " in " << status.dump();
  }
  for (const char* key : {"x", "y", "z", "yaw"}) ASSERT_TRUE(status.at("gripper").at(key).is_number()) << status.dump();
}

class ApiFault : public Api {
 protected:
  // Drives towards the test goal, injects `f` once the crane moves, and reads statuses
  // until the stop `code` (returned: every status read, the stopping one last).
  StatusRun injectWhileMoving(WsTestClient& op, const Fault& f, const std::string& code, double timeout_s) {
    driveTo(op, "g1", kGoalX, kGoalY, kGoalZ);
    if (::testing::Test::HasFatalFailure()) return {};
    op.pump(0.5);
    service_->sim()->inject(f);
    return readStatusesUntil(op, stopCodeIs(code), timeout_s);
  }

  // The service still answers: a new goal is acked (ok or refused with a reason) and the
  // status keeps coming.
  void expectServiceAnswers(WsTestClient& op) {
    ASSERT_TRUE(op.send(msg::stop("after")));
    const std::optional<json> a = op.ack("after", 3.0);
    ASSERT_TRUE(a.has_value()) << "no ack after the fault";
    const StatusRun more = readStatusesUntil(op, [](const json&) { return true; }, 2.0);
    ASSERT_TRUE(more.matched) << "no status after the fault";
  }
};

TEST_F(ApiFault, APlannerThatThrowsIsAnsweredAsPlannerFailureAndTheNextPlanAfterItWorks) {
  // From the sim configuration: the planner throws for the first 4 s of the backend's run
  // (which starts within start()).
  start([](ServerConfig& c) { c.sim_faults = {fault(FaultKind::kPlannerThrows, 4.0)}; });
  const Clock::time_point started = Clock::now();
  auto op = join("operator");
  ASSERT_NO_FATAL_FAILURE(waitForMap(*op));
  ASSERT_LT(secondsSince(started), 3.5) << "the map came too late for the fault's window";
  ASSERT_TRUE(op->send(msg::goal("g1", kGoalX, kGoalY, kGoalZ, 0.0)));
  const std::optional<json> a = op->ack("g1", 3.0);
  ASSERT_TRUE(a.has_value());
  const StatusRun run = readStatusesUntil(*op, stopCodeIs("planner_failure"), 10.0);
  ASSERT_TRUE(run.matched) << "no planner_failure; states " << joined(stateSequence(run.seen));
  EXPECT_NE(run.seen.back().at("stop_reason").at("text").get<std::string>().find("(injected fault: the planner threw)"),
            std::string::npos)
      << run.seen.back().at("stop_reason").dump();
  EXPECT_NE(run.seen.back().at("state"), "moving");
  EXPECT_EQ(service_->planner().stats().failures, 1u);
  // The planner thread lives on: once the fault is over the same goal plans and moves.
  readStatusesUntil(*op, [&](const json&) { return secondsSince(started) > 4.5; }, 6.0);
  ASSERT_TRUE(op->send(msg::goal("g2", kGoalX, kGoalY, kGoalZ, 0.0)));
  const std::optional<json> b = op->ack("g2", 3.0);
  ASSERT_TRUE(b.has_value());
  EXPECT_EQ(b->at("ok"), true) << b->dump();
  const StatusRun moving = readStatusesUntil(*op, stateIs("moving"), 10.0);
  EXPECT_TRUE(moving.matched) << "not moving after the fault; states " << joined(stateSequence(moving.seen));
  EXPECT_EQ(service_->planner().stats().failures, 1u);
}

TEST_F(ApiFault, ANanJointReadingMidMoveStopsWithJointFeedbackInvalidValvesNeutralAndFiniteStatuses) {
  start();
  auto op = join("operator");
  Fault f = fault(FaultKind::kJointNan, 0.5);
  f.joint = crane::kArm;
  const StatusRun run = injectWhileMoving(*op, f, "joint_feedback_invalid", 3.0);
  ASSERT_TRUE(run.matched) << "no joint_feedback_invalid; states " << joined(stateSequence(run.seen));
  EXPECT_NE(run.seen.back().at("stop_reason").at("text").get<std::string>().find("arm reads NaN"), std::string::npos);
  EXPECT_TRUE(service_->sim()->valvesNeutral());
  for (const json& s : run.seen) ASSERT_NO_FATAL_FAILURE(expectWellFormed(s));
  // Latched past the fault's end: still neutral 1 s later, until a resume.
  const StatusRun later = readStatusesUntil(*op, [t0 = Clock::now()](const json&) { return secondsSince(t0) > 1.0; }, 3.0);
  for (const json& s : later.seen) ASSERT_NO_FATAL_FAILURE(expectWellFormed(s));
  EXPECT_TRUE(service_->sim()->valvesNeutral()) << "the latch let go before the resume";
  EXPECT_FALSE(service_->control().jointsTrusted());
  ASSERT_TRUE(op->send(msg::resume("r1")));
  ASSERT_TRUE(op->ack("r1", 3.0).has_value());
  const StatusRun on = readStatusesUntil(*op, stateIs("moving"), 10.0);
  EXPECT_TRUE(on.matched) << "not moving after the resume; states " << joined(stateSequence(on.seen));
  EXPECT_TRUE(service_->control().jointsTrusted());
}

TEST_F(ApiFault, APerceptionThreadHeldInTheBackendStopsWithMapStale) {
  start();
  auto op = join("operator");
  const StatusRun run = injectWhileMoving(*op, fault(FaultKind::kPerceptionStall, 3.0), "map_stale", 4.0);
  ASSERT_TRUE(run.matched) << "no map_stale; states " << joined(stateSequence(run.seen));
  ASSERT_NO_FATAL_FAILURE(expectServiceAnswers(*op));
}

TEST_F(ApiFault, ASimulatedSensorThatDropsOutStopsWithLidarStaleNamingIt) {
  start();
  auto op = join("operator");
  Fault f = fault(FaultKind::kLidarDropout, 2.0);
  f.sensor = 1;
  const StatusRun run = injectWhileMoving(*op, f, "lidar_stale", 3.0);
  ASSERT_TRUE(run.matched) << "no lidar_stale; states " << joined(stateSequence(run.seen));
  const std::string text = run.seen.back().at("stop_reason").at("text").get<std::string>();
  const crane::CraneModel m = crane::loadCraneModel(config_.crane_file);
  EXPECT_NE(text.find(m.lidar_mounts[1].name), std::string::npos) << text;
}

TEST_F(ApiFault, ABusThatGoesOffClosesTheValvesAtOnceAndStopsWithJointFeedbackStale) {
  start();
  auto op = join("operator");
  const StatusRun run = injectWhileMoving(*op, fault(FaultKind::kCanBusOff, 2.0), "joint_feedback_stale", 3.0);
  ASSERT_TRUE(run.matched) << "no joint_feedback_stale; states " << joined(stateSequence(run.seen));
  EXPECT_TRUE(service_->sim()->valvesNeutral());
  ASSERT_NO_FATAL_FAILURE(expectServiceAnswers(*op));
}

TEST_F(ApiFault, AJointClockThatStepsAheadIsNotFreshAndTheResumeIsStoppedAgain) {
  start();
  auto op = join("operator");
  Fault f = fault(FaultKind::kClockStep, 0.0);
  f.offset = 2.0;
  const StatusRun run = injectWhileMoving(*op, f, "joint_feedback_stale", 3.0);
  ASSERT_TRUE(run.matched) << "no joint_feedback_stale; states " << joined(stateSequence(run.seen));
  EXPECT_NE(run.seen.back().at("stop_reason").at("text").get<std::string>().find("ahead of the clock"), std::string::npos)
      << run.seen.back().at("stop_reason").dump();
  EXPECT_TRUE(service_->sim()->valvesNeutral());
  op->pump(1.0);
  ASSERT_TRUE(op->send(msg::resume("r1")));
  ASSERT_TRUE(op->ack("r1", 3.0).has_value());
  // Stopped again at once with the same reason; the crane never moves on.
  const StatusRun after = readStatusesUntil(*op, [t0 = Clock::now()](const json&) { return secondsSince(t0) > 2.0; }, 4.0);
  ASSERT_FALSE(after.seen.empty());
  EXPECT_EQ(stopCode(after.seen.back()), "joint_feedback_stale");
  EXPECT_TRUE(service_->sim()->valvesNeutral());
}

}  // namespace
}  // namespace craneassist::tests
