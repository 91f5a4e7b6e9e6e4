#include "control/sim/scenario_runner.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "control/crane/dynamics.hpp"
#include "control/crane/inverse_kinematics.hpp"
#include "control/crane/kinematics.hpp"

namespace craneassist::sim {
namespace {

std::string shipped(const std::string& name) {
  return std::string(CRANEASSIST_SOURCE_DIR) + "/deploy/scenarios/" + name + ".json";
}

ScenarioResult runFile(const std::string& file, const std::string& trace = "") {
  RunOptions options;
  options.scenario_file = file;
  options.trace_csv = trace;
  return runScenario(loadScenarioFile(file), options);
}

nlohmann::json fileJson(const std::string& file) {
  std::ifstream in(file);
  return nlohmann::json::parse(in);
}

ScenarioResult runJson(const nlohmann::json& j) {
  RunOptions options;
  options.scenario_file = shipped("sway_free_single_pull_mpc_off");
  return runScenario(parseScenario(j), options);
}

TEST(SwayScenarios, UncontrolledCraneStillSwingsFifteenSecondsAfterASinglePull) {
  const ScenarioResult r = runFile(shipped("sway_free_single_pull_mpc_off"));
  EXPECT_EQ(r.outcome, "timeout");
  EXPECT_FALSE(r.collided);
  EXPECT_TRUE(!r.sway_settling_time || *r.sway_settling_time > 15.0);
  EXPECT_NEAR(r.simulated_time, 30.0, 1e-6);
}

TEST(SwayScenarios, SinglePullAmplitudeMatchesTheRectangularPulseResponseOfThePendulum) {
  // A force F for tau seconds on a pendulum at rest leaves it swinging with amplitude
  // 2 (F d / (m g l)) |sin(omega tau / 2)|, d the lever of F about the pivot, m g l the
  // gravity stiffness and omega = sqrt(m g l / I_pivot); computed from crane.json here.
  const crane::CraneModel m = crane::loadCraneModel(std::string(CRANEASSIST_SOURCE_DIR) + "/deploy/config/crane.json");
  const auto& cross = m.bodies[crane::kCrossBody];
  const auto& link = m.bodies[crane::kLinkBody];
  const auto& grip = m.bodies[crane::kGripperBody];
  const double d_cross = -cross.com.z(), d_link = -link.com.z(), d_grip = m.rotator_offset - grip.com.z();
  const double mgl = m.gravity * (cross.mass * d_cross + link.mass * d_link + grip.mass * d_grip);
  const double inertia = cross.inertia.y() + cross.mass * d_cross * d_cross + link.inertia.y() +
                         link.mass * d_link * d_link + grip.inertia.y() + grip.mass * d_grip * d_grip;
  const double omega = std::sqrt(mgl / inertia);
  const double force = 300, tau = 0.5;
  const double expected = 2 * force * d_grip / mgl * std::abs(std::sin(omega * tau / 2));
  const ScenarioResult r = runFile(shipped("sway_free_single_pull_mpc_off"));
  EXPECT_NEAR(r.sway_max_amplitude, expected, 0.05 * expected);
}

TEST(SwayScenarios, ThreePullsAtResonanceBuildUpTheSwing) {
  const ScenarioResult single = runFile(shipped("sway_free_single_pull_mpc_off"));
  const ScenarioResult triple = runFile(shipped("sway_free_triple_pull_mpc_off"));
  // Three in-phase pulls of 250 N against one of 300 N: about 2.5 times the swing.
  EXPECT_GT(triple.sway_max_amplitude, 2.0 * single.sway_max_amplitude);
  EXPECT_TRUE(!triple.sway_settling_time || *triple.sway_settling_time > 15.0);
}

TEST(SwayScenarios, WithoutDisturbancesTheHangingGripperIsSettledFromTheStart) {
  auto j = fileJson(shipped("sway_free_single_pull_mpc_off"));
  j.erase("disturbances");
  const ScenarioResult r = runJson(j);
  ASSERT_TRUE(r.sway_settling_time.has_value());
  EXPECT_EQ(*r.sway_settling_time, 0.0);
  EXPECT_LT(r.sway_max_amplitude, 1e-6);
}

TEST(ScenarioRunner, StartGivenAsGripperPoseIsSolvedByInverseKinematics) {
  auto j = fileJson(shipped("sway_free_single_pull_mpc_off"));
  j["start"] = {{"ee", {5.0, 3.0, 1.5, 0.2}}};
  j["duration"] = 2.0;
  j.erase("disturbances");
  const std::string trace = testing::TempDir() + "/ee_start_trace.csv";
  RunOptions options;
  options.scenario_file = shipped("sway_free_single_pull_mpc_off");
  options.trace_csv = trace;
  const ScenarioResult r = runScenario(parseScenario(j), options);
  EXPECT_FALSE(r.collided);
  // The trace's first row holds the start configuration: its gripper is at the pose.
  std::ifstream in(trace);
  std::string header, row;
  std::getline(in, header);
  std::getline(in, row);
  EXPECT_EQ(header.rfind("t,q_slew,q_boom", 0), 0u) << header;
  std::stringstream cells(row);
  std::string cell;
  std::getline(cells, cell, ',');
  crane::JointVectorD q;
  for (int i = 0; i < crane::kJoints; ++i) {
    std::getline(cells, cell, ',');
    q[i] = std::stod(cell);
  }
  const crane::CraneModel m = crane::loadCraneModel(std::string(CRANEASSIST_SOURCE_DIR) + "/deploy/config/crane.json");
  const crane::GripperPose pose = crane::gripperPose(m, q);
  EXPECT_NEAR(pose.x, 5.0, 1e-4);
  EXPECT_NEAR(pose.y, 3.0, 1e-4);
  EXPECT_NEAR(pose.z, 1.5, 1e-4);
  EXPECT_NEAR(pose.yaw, 0.2, 1e-4);
}

TEST(ScenarioRunner, ABoxThroughTheGripperIsACollisionOnTheTrueGeometry) {
  auto j = fileJson(shipped("sway_free_single_pull_mpc_off"));
  j["duration"] = 1.0;
  j.erase("disturbances");
  // The file's start puts the grapple centre at (5.5, 0, 2.0).
  j["scene"]["boxes"] = {{{"center", {5.5, 0.0, 2.0}}, {"size", {0.4, 0.4, 0.4}}}};
  const ScenarioResult r = runJson(j);
  EXPECT_TRUE(r.collided);
  EXPECT_EQ(r.outcome, "collided");
  EXPECT_LT(r.min_clearance[2], 0.0);
}

TEST(ScenarioRunner, TheOperatorTimelineIsRefusedWithAReasonUntilItLands) {
  auto j = fileJson(shipped("sway_free_single_pull_mpc_off"));
  j["operator"] = {{{"t", 0.0}, {"mode", "assist"}, {"axes", {0.0, 0.5, 0.0, 0.0, 0.0}}, {"enable", true}}};
  try {
    runJson(j);
    FAIL();
  } catch (const ScenarioError& e) {
    EXPECT_NE(std::string(e.what()).find("scenario.operator"), std::string::npos) << e.what();
  }
}

TEST(BlindTracking, PlansOnTheMapAndTracksToTheGoalButLeavesTheGripperSwinging) {
  // The whole pipeline without the MPC: mapping, the global plan after 1 s, the actuators
  // following it. The tip arrives; the fast, undamped move leaves a large swing (what the
  // MPC is for), so the grapple is not held at the goal.
  const ScenarioResult r = runFile(shipped("blind_tracking_open"));
  EXPECT_FALSE(r.collided);
  EXPECT_FALSE(r.stop_reason.has_value());
  ASSERT_TRUE(r.final_tip_error.has_value());
  // Within 0.1 m: the plant's extra valve deadband swallows the last small corrections
  // of the blind position feedback (the mismatch the MPC will have to live with).
  EXPECT_LT(*r.final_tip_error, 0.1);
  EXPECT_GT(r.sway_max_amplitude, 0.2);
  EXPECT_FALSE(r.sway_settling_time.has_value());
}

TEST(BlindTracking, AnUnreachableGoalStopsWithGoalUnreachable) {
  auto j = fileJson(shipped("blind_tracking_open"));
  j["goal"] = {{"ee", {14.0, 0.0, 1.5, 0.0}}};
  j["duration"] = 2.0;
  const ScenarioResult r = runJson(j);
  EXPECT_EQ(r.outcome, "stopped");
  ASSERT_TRUE(r.stop_reason.has_value());
  EXPECT_EQ(r.stop_reason->code, "goal_unreachable");
}

TEST(ScenarioRunner, StartOutsideTheJointLimitsIsRefused) {
  auto j = fileJson(shipped("sway_free_single_pull_mpc_off"));
  j["start"] = {{"q", {0.0, 2.0, -1.6, 0.5, 0.0, 0.0, 0.0}}};
  try {
    runJson(j);
    FAIL();
  } catch (const ScenarioError& e) {
    EXPECT_NE(std::string(e.what()).find("scenario.start.q[1]: boom"), std::string::npos) << e.what();
  }
}

TEST(ScenarioRunner, ResultJsonHasTheFieldsOfTheContract) {
  const nlohmann::ordered_json j = toJson(runFile(shipped("sway_free_single_pull_mpc_off")));
  for (const char* key : {"name", "outcome", "stop_reason", "collided", "time_to_goal", "final_ee_error",
                          "min_clearance", "sway", "pump_flow", "mpc"}) {
    EXPECT_TRUE(j.contains(key)) << key;
  }
  EXPECT_TRUE(j["sway"].contains("max_amplitude"));
  EXPECT_TRUE(j["sway"].contains("settling_time"));
  EXPECT_TRUE(j["min_clearance"].contains("gripper"));
  EXPECT_TRUE(j["stop_reason"].is_null());
}

}  // namespace
}  // namespace craneassist::sim
