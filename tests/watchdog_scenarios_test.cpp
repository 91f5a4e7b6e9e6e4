// The supervisor's watchdogs in closed loop (issue 15): the shipped watchdog_* scenarios
// drop one watched input at a time through their operator timeline (the heartbeat, the
// joystick, the joint readings), and the whole pipeline of the scenario runner runs in
// simulated time. Each must stop with its reason within its limit, decelerate within the
// acceleration limits (or, without joint readings, with the valves neutral), touch
// nothing, and after the input is back and the operator resumes, go on: the goal reached,
// or the sticks driving again.
// The injected faults (issue 17): the shipped fault_* scenarios inject one fault each
// (control/sim/faults.hpp) into a move across the yard; each must end in its stop reason
// within its limit, with the valves neutral or a braked stop, touch nothing, hold until
// the operator resumes, and then go on, or, where the fault lasts (a clock that stepped),
// stop again at once.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <ostream>
#include <set>
#include <sstream>
#include <string>

#include <nlohmann/json.hpp>

#include "control/crane/kinematics.hpp"
#include "control/crane/parameters.hpp"
#include "control/assist/navigator.hpp"
#include "control/sim/faults.hpp"
#include "control/sim/scenario_file.hpp"
#include "control/sim/scenario_runner.hpp"

namespace craneassist::sim {
namespace {

using crane::kActuated;

const std::string kRoot = CRANEASSIST_SOURCE_DIR;
const std::string kCrane = kRoot + "/deploy/config/crane.json";

ScenarioResult runShipped(const std::string& name, Scenario* loaded = nullptr) {
  const std::string file = kRoot + "/deploy/scenarios/" + name + ".json";
  const Scenario s = loadScenarioFile(file);
  if (loaded) *loaded = s;
  RunOptions options;
  options.scenario_file = file;
  return runScenario(s, options);
}

// The timeline's entry that switches `input` off, and the one that switches it back.
struct Loss {
  double off = -1, on = -1, resume = -1;
};
Loss lossOf(const Scenario& s, std::optional<bool> OperatorEntry::*input) {
  Loss l;
  for (const OperatorEntry& e : s.operator_timeline) {
    if (e.*input && !*(e.*input) && l.off < 0) l.off = e.t;
    if (e.*input && *(e.*input) && l.off >= 0 && l.on < 0) l.on = e.t;
    if (e.resume && l.on >= 0 && l.resume < 0) l.resume = e.t;
  }
  return l;
}

double maxAcceleration(const ScenarioResult& r, double from, double to, int joint) {
  double most = 0;
  for (std::size_t i = 1; i < r.samples.size(); ++i) {
    const Sample& a = r.samples[i - 1];
    const Sample& b = r.samples[i];
    if (b.t < from || b.t > to) continue;
    most = std::max(most, std::abs(b.qd[joint] - a.qd[joint]) / (b.t - a.t));
  }
  return most;
}

// The first sample at or after `from` whose stop reason is `code`.
const Sample* firstStop(const ScenarioResult& r, double from, const std::string& code) {
  for (const Sample& x : r.samples) {
    if (x.t >= from && x.stop_reason == code) return &x;
  }
  return nullptr;
}

struct Case {
  const char* scenario;
  std::optional<bool> OperatorEntry::*input;
  const char* code;
  double limit_s;            // server.json's watchdog for the input
  bool valves_neutral;       // the response is neutral valves rather than a braked stop
  bool reaches_goal;         // auto: the goal reached after the resume
};

void PrintTo(const Case& c, std::ostream* os) { *os << c.scenario; }

class Watchdog : public ::testing::TestWithParam<Case> {};

TEST_P(Watchdog, StopsWithItsReasonWithinItsLimitAndGoesOnAfterTheResume) {
  const Case c = GetParam();
  Scenario s;
  const ScenarioResult r = runShipped(c.scenario, &s);
  const Loss loss = lossOf(s, c.input);
  ASSERT_GT(loss.off, 0) << "the scenario drops no input";
  ASSERT_GT(loss.on, loss.off);
  ASSERT_GT(loss.resume, loss.on);
  const crane::CraneModel m = crane::loadCraneModel(kCrane);

  // Moving when the input was lost; stopped with its reason within the limit and a cycle.
  double speed_at_loss = 0;
  for (const Sample& x : r.samples) {
    if (x.t <= loss.off) speed_at_loss = x.qd.head<kActuated>().cwiseAbs().maxCoeff();
  }
  EXPECT_GT(speed_at_loss, 0.05) << "the crane was not moving when the input was lost";
  const Sample* stop = firstStop(r, loss.off, c.code);
  ASSERT_NE(stop, nullptr) << "no " << c.code << " stop; " << toJson(r).dump();
  EXPECT_LE(stop->t - loss.off, c.limit_s + 0.1 + 1e-6) << "the stop came late";
  for (const Sample& x : r.samples) {
    if (x.t > loss.off && x.t < stop->t) {
      EXPECT_TRUE(x.stop_reason.empty()) << "another stop first at t = " << x.t;
    }
  }

  // The deceleration: within the acceleration limits (the margin is the plant's mismatch),
  // or under neutral valves as the actuators bring themselves to rest.
  double worst_ratio = 0;
  for (int j = 0; j < kActuated; ++j) {
    const double most = maxAcceleration(r, stop->t, loss.resume, j);
    worst_ratio = std::max(worst_ratio, most / m.limits[j].max_acceleration);
    if (!c.valves_neutral) {
      EXPECT_LE(most, 1.15 * m.limits[j].max_acceleration) << crane::kJointNames[j];
    }
  }
  // Standing before the resume: the stop holds until the operator resumes.
  for (const Sample& x : r.samples) {
    if (x.t > stop->t && x.t < loss.resume) {
      EXPECT_TRUE(x.state == "stopping" || x.state == "stopped") << x.state << " at t = " << x.t;
    }
  }
  std::printf("%s: %s %.2f s after the loss (moving at %.2f rad/s), deceleration %.2f of the limit, %s %s, closest %.2f m, "
              "to not-known-free space %.3f m\n",
              c.scenario, c.code, stop->t - loss.off, speed_at_loss, worst_ratio, r.outcome.c_str(),
              r.time_to_goal ? std::to_string(*r.time_to_goal).c_str() : "-",
              std::min({r.min_clearance[0], r.min_clearance[1], r.min_clearance[2]}),
              r.min_unobserved_clearance.value_or(NAN));
  // After the resume: on again.
  EXPECT_FALSE(r.collided) << toJson(r).dump();
  if (c.reaches_goal) {
    EXPECT_EQ(r.outcome, "reached") << toJson(r).dump();
    ASSERT_TRUE(r.time_to_goal);
    EXPECT_GT(*r.time_to_goal, loss.resume);
  } else {
    double moved = 0;
    for (const Sample& x : r.samples) {
      if (x.t > loss.resume + 1.0) moved = std::max(moved, std::abs(x.qd[crane::kSlew]));
    }
    EXPECT_GT(moved, 0.05) << "the sticks did not drive again after the resume";
    EXPECT_EQ(r.samples.back().state, "moving");
  }
}

INSTANTIATE_TEST_SUITE_P(
    Shipped, Watchdog,
    ::testing::Values(
        Case{"watchdog_operator_link_lost", &OperatorEntry::heartbeat, "operator_link_lost", 0.5, false, true},
        Case{"watchdog_joystick_lost_auto", &OperatorEntry::joystick, "joystick_lost", 0.2, false, true},
        Case{"watchdog_joystick_lost_assist", &OperatorEntry::joystick, "joystick_lost", 0.2, false, false},
        Case{"watchdog_joint_feedback_lost", &OperatorEntry::joint_feedback, "joint_feedback_stale", 0.2, true, true}),
    [](const ::testing::TestParamInfo<Case>& info) { return std::string(info.param.scenario); });

// ---- injected faults ----------------------------------------------------------------------

// How long the valves stay neutral after the stop.
enum class Neutral { kNo, kToFaultEnd, kToResume, kToEnd };
// What the resume does.
enum class AfterResume { kMovesOn, kStopsAgain };

struct FaultCase {
  const char* scenario;
  const char* code;
  double limit_s;       // from the fault's onset (or, for the planner, the first plan) to the stop
  Neutral neutral;
  AfterResume after;
};

void PrintTo(const FaultCase& c, std::ostream* os) { *os << c.scenario; }

class InjectedFault : public ::testing::TestWithParam<FaultCase> {};

TEST_P(InjectedFault, EndsInItsStopReasonWithoutContactHoldsUntilTheResumeAndThenGoesOnOrStopsAgain) {
  const FaultCase c = GetParam();
  Scenario s;
  const ScenarioResult r = runShipped(c.scenario, &s);
  ASSERT_EQ(s.faults.size(), 1u);
  const Fault& fault = s.faults.front();
  double resume = -1;
  for (const OperatorEntry& e : s.operator_timeline) {
    if (e.resume) resume = e.t;
  }
  ASSERT_GT(resume, 0) << "the scenario has no resume";
  const crane::CraneModel m = crane::loadCraneModel(kCrane);
  // A planner that throws shows at the first plan (after the mapping second); every other
  // fault where it begins, with the crane moving.
  const bool planner = fault.kind == FaultKind::kPlannerThrows;
  const double onset = planner ? 1.0 : fault.t;
  if (!planner) {
    double speed = 0;
    for (const Sample& x : r.samples) {
      if (x.t <= onset) speed = x.qd.head<kActuated>().cwiseAbs().maxCoeff();
    }
    EXPECT_GT(speed, 0.05) << "the crane was not moving when the fault began";
  }
  const Sample* stop = firstStop(r, onset, c.code);
  ASSERT_NE(stop, nullptr) << "no " << c.code << " stop; " << toJson(r).dump();
  EXPECT_LE(stop->t - onset, c.limit_s + 1e-6) << "the stop came late";
  for (const Sample& x : r.samples) {
    if (x.t < stop->t) {
      EXPECT_TRUE(x.stop_reason.empty()) << "another stop first at t = " << x.t << ": " << x.stop_reason;
    }
  }
  // Valves neutral, or a braked stop within the acceleration limits.
  const double fault_end = fault.duration > 0 ? fault.t + fault.duration : s.duration;
  const double neutral_to = c.neutral == Neutral::kToFaultEnd ? fault_end
                            : c.neutral == Neutral::kToResume ? resume
                                                              : s.duration;
  if (c.neutral != Neutral::kNo) {
    // A dead bus carries no valve frame from its first instant; the others from the stop.
    const double neutral_from = fault.kind == FaultKind::kCanBusOff ? onset : stop->t;
    for (const Sample& x : r.samples) {
      if (x.t >= neutral_from - 1e-9 && x.t < neutral_to - 1e-9) {
        EXPECT_TRUE(x.valves_neutral) << "a valve open at t = " << x.t;
      }
    }
  } else {
    for (int j = 0; j < kActuated; ++j) {
      EXPECT_LE(maxAcceleration(r, stop->t, resume, j), 1.15 * m.limits[j].max_acceleration) << crane::kJointNames[j];
    }
  }
  // Held until the operator resumes.
  for (const Sample& x : r.samples) {
    if (x.t > stop->t && x.t < resume) {
      EXPECT_TRUE(x.state == "stopping" || x.state == "stopped") << x.state << " at t = " << x.t;
    }
  }
  EXPECT_FALSE(r.collided) << toJson(r).dump();
  double moved_after = 0;
  for (const Sample& x : r.samples) {
    if (x.t > resume + 1.0 && x.state == "moving") moved_after = std::max(moved_after, x.qd.head<kActuated>().cwiseAbs().maxCoeff());
  }
  if (c.after == AfterResume::kMovesOn) {
    EXPECT_GT(moved_after, 0.05) << "not moving again after the resume; " << toJson(r).dump();
  } else {
    for (const Sample& x : r.samples) {
      if (x.t <= resume + 0.2) continue;
      EXPECT_TRUE(x.state == "stopping" || x.state == "stopped") << x.state << " at t = " << x.t;
      EXPECT_EQ(x.stop_reason, c.code) << "at t = " << x.t;
    }
    EXPECT_EQ(moved_after, 0);
  }
  std::printf("%s: %s %.2f s after the onset (%s), %s, closest %.2f m\n", c.scenario, c.code, stop->t - onset,
              c.neutral != Neutral::kNo ? "valves neutral" : "braked", r.outcome.c_str(),
              std::min({r.min_clearance[0], r.min_clearance[1], r.min_clearance[2]}));
}

// Limits: server.json's watchdogs (lidar_s 0.3, joint_feedback_s 0.2, joint_check.frozen_s
// 0.5) and navigator.json's map_stale_s (1.0), each plus one control period (0.1 s) for the
// cycle that sees it; an impossible reading is caught in the cycle that reads it.
const FaultCase kFaultCases[] = {
    FaultCase{"fault_perception_stall", "map_stale", 1.0 + 0.2, Neutral::kNo, AfterResume::kMovesOn},
    FaultCase{"fault_planner_throws", "planner_failure", 0.1, Neutral::kNo, AfterResume::kMovesOn},
    FaultCase{"fault_joint_nan", "joint_feedback_invalid", 0.1, Neutral::kToResume, AfterResume::kMovesOn},
    FaultCase{"fault_joint_inf", "joint_feedback_invalid", 0.1, Neutral::kToResume, AfterResume::kMovesOn},
    FaultCase{"fault_joint_frozen", "joint_feedback_invalid", 0.5 + 0.2, Neutral::kToResume, AfterResume::kMovesOn},
    FaultCase{"fault_joint_jump", "joint_feedback_invalid", 0.1, Neutral::kToResume, AfterResume::kMovesOn},
    FaultCase{"fault_lidar_dropout", "lidar_stale", 0.3 + 0.1, Neutral::kNo, AfterResume::kMovesOn},
    FaultCase{"fault_can_bus_off", "joint_feedback_stale", 0.2 + 0.1, Neutral::kToFaultEnd, AfterResume::kMovesOn},
    FaultCase{"fault_clock_step_forward", "joint_feedback_stale", 0.1, Neutral::kToEnd, AfterResume::kStopsAgain},
    FaultCase{"fault_clock_step_back", "joint_feedback_stale", 0.1, Neutral::kToEnd, AfterResume::kStopsAgain}};

INSTANTIATE_TEST_SUITE_P(Shipped, InjectedFault, ::testing::ValuesIn(kFaultCases),
                         [](const ::testing::TestParamInfo<FaultCase>& info) { return std::string(info.param.scenario); });

TEST(InjectedFaults, EveryShippedFaultScenarioHasItsCaseAndItsReadmeRowAndEveryKindIsShipped) {
  std::ifstream in(kRoot + "/deploy/scenarios/README.md");
  std::stringstream readme;
  readme << in.rdbuf();
  std::set<FaultKind> kinds;
  for (const auto& e : std::filesystem::directory_iterator(kRoot + "/deploy/scenarios")) {
    const std::string name = e.path().stem().string();
    if (name.rfind("fault_", 0) != 0 || e.path().extension() != ".json") continue;
    EXPECT_NE(readme.str().find("| `" + name + "` |"), std::string::npos) << name << " has no README row";
    EXPECT_TRUE(std::any_of(std::begin(kFaultCases), std::end(kFaultCases),
                            [&](const FaultCase& c) { return name == c.scenario; }))
        << name << " has no test case";
    for (const Fault& f : loadScenarioFile(e.path().string()).faults) kinds.insert(f.kind);
  }
  for (FaultKind k : {FaultKind::kPerceptionStall, FaultKind::kPlannerThrows, FaultKind::kJointNan, FaultKind::kJointInf,
                      FaultKind::kJointFrozen, FaultKind::kJointJump, FaultKind::kLidarDropout, FaultKind::kCanBusOff,
                      FaultKind::kClockStep}) {
    EXPECT_TRUE(kinds.count(k)) << toString(k) << " has no shipped scenario";
  }
}

}  // namespace
}  // namespace craneassist::sim
