// The paper's experiments as shipped scenarios (deploy/scenarios/), run through the whole
// pipeline (simulated Avia -> perception -> PFRC-VP-STO -> navigator with the MPC ->
// plant with its mismatch) and judged on the scene's true geometry.
#include <algorithm>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "control/sim/scenario_file.hpp"
#include "control/sim/scenario_runner.hpp"

namespace craneassist::sim {
namespace {

ScenarioResult run(const std::string& name, std::optional<perception::UnknownPolicy> policy = std::nullopt) {
  const std::string file = std::string(CRANEASSIST_SOURCE_DIR) + "/deploy/scenarios/" + name + ".json";
  RunOptions options;
  options.scenario_file = file;
  Scenario s = loadScenarioFile(file);
  if (policy) s.unknown_policy = policy;
  return runScenario(s, options);
}

double minClearance(const ScenarioResult& r) {
  return std::min({r.min_clearance[0], r.min_clearance[1], r.min_clearance[2]});
}

TEST(PaperScenarios, SwayFreeSinglePullIsDampedWithinThreeSeconds) {
  const ScenarioResult r = run("sway_free_single_pull");
  ASSERT_TRUE(r.mpc.has_value());
  ASSERT_TRUE(r.sway_settling_time.has_value()) << "never settled";
  EXPECT_LE(*r.sway_settling_time, 3.0);
  EXPECT_FALSE(r.collided);
  EXPECT_EQ(r.mpc->failures, 0);
}

TEST(PaperScenarios, SwayFreeTriplePullIsDampedWithinThreeSecondsOfTheLastPull) {
  const ScenarioResult r = run("sway_free_triple_pull");
  ASSERT_TRUE(r.sway_settling_time.has_value()) << "never settled";
  EXPECT_LE(*r.sway_settling_time, 3.0);
  EXPECT_FALSE(r.collided);
}

TEST(PaperScenarios, WithoutTheMpcBothPullsStillSwingAfterFifteenSeconds) {
  for (const char* name : {"sway_free_single_pull_mpc_off", "sway_free_triple_pull_mpc_off"}) {
    const ScenarioResult r = run(name);
    EXPECT_FALSE(r.mpc.has_value());
    EXPECT_TRUE(!r.sway_settling_time || *r.sway_settling_time > 15.0) << name;
  }
}

TEST(PaperScenarios, ReplanStopHaltsInFrontOfTheBoxWithBlockedByObstacle) {
  const ScenarioResult r = run("replan_stop");
  EXPECT_EQ(r.outcome, "stopped") << toJson(r).dump();
  ASSERT_TRUE(r.stop_reason.has_value());
  EXPECT_EQ(r.stop_reason->code, "blocked_by_obstacle");
  EXPECT_GT(minClearance(r), 0.0);
  ASSERT_TRUE(r.mpc.has_value());
  EXPECT_GE(r.mpc->plans, 2) << "stopped without re-planning first";
}

TEST(PaperScenarios, ReplanBypassSingleReachesTheGoalPastTheNewTree) {
  const ScenarioResult r = run("replan_bypass_single");
  EXPECT_EQ(r.outcome, "reached") << toJson(r).dump();
  EXPECT_FALSE(r.collided);
  EXPECT_GT(minClearance(r), 0.0);
  ASSERT_TRUE(r.mpc.has_value());
  EXPECT_GE(r.mpc->plans, 2) << "the README says it re-plans from where the MPC held off";
}

TEST(PaperScenarios, NarrowGapTouchesWithoutCollisionTermsAndIsReachedWithoutContactWithThem) {
  // The goal lies in a slot between two known stacks, 0.22 m from each for the gripper,
  // reached by a slew and a descent: tracking the plan, the gripper swinging behind the
  // slew clips the near stack's inner edge on the way down; with the collision terms the
  // MPC keeps it clear and still sets it down in the slot.
  const ScenarioResult off = run("narrow_gap_collision_off");
  EXPECT_TRUE(off.collided) << toJson(off).dump();
  const ScenarioResult on = run("narrow_gap");
  EXPECT_EQ(on.outcome, "reached") << toJson(on).dump();
  EXPECT_FALSE(on.collided);
  EXPECT_GT(minClearance(on), 0.0);
}

TEST(PaperScenarios, NarrowGapIsReachedWhenWhatNoSensorHasSeenIsNotFree) {
  // Under not_known_free (shipped, named here so that the test keeps saying it): the slot
  // lies 0.9 rad round from where the sensors look at the start; the crane slews towards
  // it through known-free space only, the column's LiDARs looking ahead, and sets the
  // gripper down in it.
  const ScenarioResult r = run("narrow_gap", perception::UnknownPolicy::kNotKnownFree);
  EXPECT_EQ(r.outcome, "reached") << toJson(r).dump();
  EXPECT_GT(minClearance(r), 0.0);
  ASSERT_TRUE(r.min_unobserved_clearance);
  EXPECT_GT(*r.min_unobserved_clearance, -0.05) << toJson(r).dump();
}

TEST(PaperScenarios, GapUnderTheArmIsPassedWithoutContact) {
  const ScenarioResult r = run("gap_under_arm");
  EXPECT_EQ(r.outcome, "reached") << toJson(r).dump();
  EXPECT_GT(minClearance(r), 0.0);
}

TEST(PaperScenarios, SwayNearObstacleTouchesWithoutCollisionTermsAndNotWithThem) {
  const ScenarioResult off = run("sway_near_obstacle_collision_off");
  EXPECT_TRUE(off.collided);
  const ScenarioResult on = run("sway_near_obstacle");
  EXPECT_FALSE(on.collided);
  EXPECT_GT(minClearance(on), 0.0);
  ASSERT_TRUE(on.sway_settling_time.has_value());
  // Measured 3.2 s with the column-top Avia in the boom's plane, which sees less of the
  // panel beside the gripper than the second side Avia did (2.3 s): README row.
  EXPECT_LE(*on.sway_settling_time, 3.5);
}

TEST(PaperScenarios, CloseObstacleStopTouchesWithoutCollisionTermsAndStopsClearWithThem) {
  // The goal lies 0.05 m from a box's face, approached head on: tracking it exactly with
  // the plant's mismatch and the swinging gripper touches the box; with the collision
  // terms the crane stops in front of it, the barrier's margin short of the goal.
  const ScenarioResult off = run("close_obstacle_stop_collision_off");
  EXPECT_TRUE(off.collided);
  const ScenarioResult on = run("close_obstacle_stop");
  EXPECT_FALSE(on.collided);
  EXPECT_GT(minClearance(on), 0.0);
  // As the README states: stopped with blocked_by_obstacle after the re-plans.
  EXPECT_EQ(on.outcome, "stopped") << toJson(on).dump();
  ASSERT_TRUE(on.stop_reason.has_value());
  EXPECT_EQ(on.stop_reason->code, "blocked_by_obstacle");
  ASSERT_TRUE(on.mpc.has_value());
  EXPECT_GE(on.mpc->replans, 1) << "stopped without a global re-plan";
}

TEST(PaperScenarios, ReplanBypassMultipleReachesTheGoalPastThreeNewTrees) {
  const ScenarioResult r = run("replan_bypass_multiple");
  EXPECT_EQ(r.outcome, "reached") << toJson(r).dump();
  EXPECT_GT(minClearance(r), 0.0);
  ASSERT_TRUE(r.mpc.has_value());
  EXPECT_GE(r.mpc->plans, 2) << "the README says it re-plans from where the MPC held off";
}

// Deterministic runs (the default, `scenario --deterministic`): the MPC and the planner are
// bounded by their iteration limits, not by the wall clock, so that two runs of the same
// file end alike on any machine and under any load. The file re-plans around an obstacle
// that appears mid-move: the planner, the perception pipeline and the MPC all take part.
// Only the measured solve times may differ.
TEST(DeterministicScenarios, TwoDeterministicRunsOfTheSameFileAreIdenticalButForTheSolveTimes) {
  const std::string file = std::string(CRANEASSIST_SOURCE_DIR) + "/deploy/scenarios/replan_bypass_single.json";
  const std::string trace_a = ::testing::TempDir() + "deterministic_a.csv";
  const std::string trace_b = ::testing::TempDir() + "deterministic_b.csv";
  auto comparable = [](const ScenarioResult& r) {
    nlohmann::json j = toJson(r);
    j.erase("wall_time");
    for (const char* k : {"solve_ms_p50", "solve_ms_p99", "solve_ms_max", "budget_overruns"}) j["mpc"].erase(k);
    return j;
  };
  auto runFile = [&](const std::string& trace) {
    RunOptions options;
    options.scenario_file = file;
    options.trace_csv = trace;
    return runScenario(loadScenarioFile(file), options);
  };
  const nlohmann::json a = comparable(runFile(trace_a));
  const nlohmann::json b = comparable(runFile(trace_b));
  EXPECT_EQ(a.dump(), b.dump());
  EXPECT_EQ(a["outcome"], "reached");
  EXPECT_GE(a["mpc"]["plans"].get<int>(), 2);  // it did re-plan

  // The traces, row by row, every column but the solve time.
  auto rows = [](const std::string& path) {
    std::ifstream in(path);
    std::vector<std::vector<std::string>> out;
    std::string line;
    while (std::getline(in, line)) {
      std::vector<std::string> cells;
      std::stringstream ss(line);
      std::string cell;
      while (std::getline(ss, cell, ',')) cells.push_back(cell);
      out.push_back(std::move(cells));
    }
    return out;
  };
  const auto ra = rows(trace_a), rb = rows(trace_b);
  ASSERT_GT(ra.size(), 2000u);
  ASSERT_EQ(ra.size(), rb.size());
  const auto& header = ra.front();
  const auto solve_col = std::find(header.begin(), header.end(), "solve_ms") - header.begin();
  ASSERT_LT(solve_col, static_cast<long>(header.size()));
  for (std::size_t i = 0; i < ra.size(); ++i) {
    ASSERT_EQ(ra[i].size(), rb[i].size()) << "row " << i;
    for (std::size_t c = 0; c < ra[i].size(); ++c) {
      if (static_cast<long>(c) == solve_col) continue;
      ASSERT_EQ(ra[i][c], rb[i][c]) << "row " << i << ", column " << header[c];
    }
  }
}

}  // namespace
}  // namespace craneassist::sim
