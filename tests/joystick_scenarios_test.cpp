// The joystick modes in closed loop (issue 8): the whole pipeline of the scenario runner
// (simulated Avia -> perception -> navigator with the MPC -> plant with its mismatch),
// driven by an operator timeline, judged on the scene's true geometry.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include <nlohmann/json.hpp>

#include "control/crane/kinematics.hpp"
#include "control/crane/parameters.hpp"
#include "control/sim/scenario_file.hpp"
#include "control/sim/scenario_runner.hpp"

namespace craneassist::sim {
namespace {

using crane::kActuated;

const std::string kCrane = std::string(CRANEASSIST_SOURCE_DIR) + "/deploy/config/crane.json";

Scenario base(const std::string& name, double duration) {
  Scenario s;
  s.name = name;
  s.crane_path = kCrane;
  s.duration = duration;
  s.start.ee = std::array<double, 4>{5.5, 0.0, 2.0, 0.0};
  s.has_operator = true;
  return s;
}

OperatorEntry sticks(double t, std::array<double, 5> axes, std::optional<OperatorMode> mode = std::nullopt) {
  OperatorEntry e;
  e.t = t;
  e.mode = mode;
  e.axes = axes;
  return e;
}

ScenarioResult run(const Scenario& s) {
  RunOptions options;
  options.scenario_file = kCrane;
  return runScenario(s, options);
}

double minClearance(const ScenarioResult& r) {
  return std::min({r.min_clearance[0], r.min_clearance[1], r.min_clearance[2]});
}

// A tree in the slew's path: 0.6 rad around from the gripper's start at the gripper's
// radius, 6 m high, so the telescope and the gripper would meet it. (A wall along a radius
// is no test here: the LiDAR on the column sees its side face edge-on, so the map holds its
// end face only; a tree is seen from the crane as it is.)
perception::Cylinder treeInTheSlewsPath() {
  const double a = 0.6, r = 5.5;
  perception::Cylinder c;
  c.base = Eigen::Vector3d(r * std::cos(a), r * std::sin(a), 0.0);
  c.radius = 0.25;
  c.height = 6.0;
  return c;
}

class FullStickTowardATree : public ::testing::TestWithParam<OperatorMode> {};

TEST_P(FullStickTowardATree, NeverTouchesItAndComesToRestClearOfIt) {
  Scenario s = base(std::string("full_stick_") + toString(GetParam()), 12.0);
  s.scene.cylinders.push_back(treeInTheSlewsPath());
  // The first second maps the scene (the runner's mapping time); then 10 s of full slew.
  s.operator_timeline = {sticks(0.0, {0, 0, 0, 0, 0}, GetParam()), sticks(1.5, {1.0, 0, 0, 0, 0})};
  const ScenarioResult r = run(s);
  ASSERT_FALSE(r.samples.empty());
  EXPECT_FALSE(r.collided) << toJson(r).dump();
  EXPECT_GT(minClearance(r), 0.0) << toJson(r).dump();
  // It moved towards the wall, and stands at the end although the stick is still full.
  const Sample& last = r.samples.back();
  EXPECT_GT(last.q[crane::kSlew], 0.15) << "the assist held the crane back from the start";
  for (const Sample& x : r.samples) {
    if (x.t < s.duration - 1.0) continue;
    EXPECT_LT(std::abs(x.qd[crane::kSlew]), 0.03) << "still slewing at t = " << x.t;
  }
  EXPECT_LT(last.gate, 0.5) << "the status does not show the assist holding the stick back";
}

INSTANTIATE_TEST_SUITE_P(Modes, FullStickTowardATree,
                         ::testing::Values(OperatorMode::Manual, OperatorMode::Assist, OperatorMode::Tip),
                         [](const auto& info) { return std::string(toString(info.param)); });

class FastSlewReleased : public ::testing::TestWithParam<OperatorMode> {};

TEST_P(FastSlewReleased, SwayIsAtRestWithinThreeSecondsOfTheRelease) {
  Scenario s = base(std::string("slew_release_") + toString(GetParam()), 10.0);
  s.operator_timeline = {sticks(0.0, {0, 0, 0, 0, 0}, GetParam()), sticks(1.5, {1.0, 0, 0, 0, 0}),
                         sticks(4.0, {0, 0, 0, 0, 0})};
  const ScenarioResult r = run(s);
  EXPECT_FALSE(r.collided);
  EXPECT_GT(r.sway_max_amplitude, 0.03) << "the slew did not excite the load; the test shows nothing";
  ASSERT_TRUE(r.sway_settling_time.has_value()) << toJson(r).dump();
  EXPECT_LE(*r.sway_settling_time, 3.0) << toJson(r).dump();
}

INSTANTIATE_TEST_SUITE_P(Modes, FastSlewReleased,
                         ::testing::Values(OperatorMode::Manual, OperatorMode::Assist, OperatorMode::Tip),
                         [](const auto& info) { return std::string(toString(info.param)); });

Scenario tipRadialOut() {
  Scenario s = base("tip_radial_out", 9.0);
  s.start.ee = std::array<double, 4>{3.8, 0.0, 2.5, 0.0};
  s.operator_timeline = {sticks(0.0, {0, 0, 0, 0, 0}, OperatorMode::Tip), sticks(1.5, {0, 1.0, 0, 0, 0}),
                         sticks(7.0, {0, 0, 0, 0, 0})};
  return s;
}

TEST(TipControl, MovesTheTipOnAStraightLineOverTwoMetres) {
  // Tip control's geometry, on a map that counts unobserved space free: from a cold map the
  // space radially behind the hanging gripper (its own shadow, seen from the column) is
  // unobserved, and under not_known_free the MPC leaves the line to get past it (the test
  // below).
  Scenario s = tipRadialOut();
  s.unknown_policy = perception::UnknownPolicy::kFree;
  const ScenarioResult r = run(s);
  ASSERT_FALSE(r.samples.empty());
  // The line: from the tip where the stick was pushed, horizontally away from the slew axis.
  const Sample* first = nullptr;
  for (const Sample& x : r.samples) {
    if (x.t >= 1.5 - 1e-9) {
      first = &x;
      break;
    }
  }
  ASSERT_NE(first, nullptr);
  Eigen::Vector3d dir = first->tip;
  dir.z() = 0;
  dir.normalize();
  double along_max = 0, off_tip = 0, off_grapple = 0;
  bool past_two_metres = false;
  for (const Sample& x : r.samples) {
    if (x.t < first->t) continue;
    const Eigen::Vector3d d = x.tip - first->tip;
    const double along = d.dot(dir);
    if (along > 2.0) {
      past_two_metres = true;
      break;
    }
    along_max = std::max(along_max, along);
    off_tip = std::max(off_tip, (d - along * dir).norm());
    const Eigen::Vector3d g = x.grapple - first->grapple;
    off_grapple = std::max(off_grapple, (g - g.dot(dir) * dir).norm());
  }
  EXPECT_TRUE(past_two_metres) << "the tip travelled only " << along_max << " m";
  EXPECT_LE(off_tip, 0.05) << "tip off the line";
  EXPECT_LE(off_grapple, 0.05) << "grapple off the line";
  RecordProperty("tip_off_line_m", std::to_string(off_tip));
  RecordProperty("grapple_off_line_m", std::to_string(off_grapple));
  std::printf("tip off the line: %.4f m, grapple: %.4f m over %.2f m\n", off_tip, off_grapple, along_max);
}

TEST(TipControl, FromAColdMapTheGrippersOwnShadowIsNeverEntered) {
  // The same push under not_known_free: the gripper hides the space radially behind it from
  // both column LiDARs, so no link may go there until some sensor has seen it. The crane
  // moves, never touches, and never stands in space that was not known free.
  Scenario s = tipRadialOut();
  s.unknown_policy = perception::UnknownPolicy::kNotKnownFree;
  const ScenarioResult r = run(s);
  ASSERT_FALSE(r.samples.empty());
  EXPECT_GT(minClearance(r), 0.0);
  ASSERT_TRUE(r.min_unobserved_clearance);
  EXPECT_GT(*r.min_unobserved_clearance, -0.05) << "a link went into unobserved space";
  double travelled = 0;
  for (const Sample& x : r.samples) travelled = std::max(travelled, (x.tip - r.samples.front().tip).norm());
  EXPECT_GT(travelled, 0.5) << "the crane refused to move at all";
  std::printf("from a cold map: tip moved %.2f m, least clearance %.3f m, to unobserved space %.3f m\n", travelled,
              minClearance(r), *r.min_unobserved_clearance);
}

TEST(AutoMode, EnableReleasedMidMoveStopsSmoothlyAndHoldingAgainGoesOn) {
  Scenario s = base("auto_enable", 26.0);
  s.start.ee = std::array<double, 4>{5.0, -3.0, 2.0, 0.0};
  s.goal_ee = std::array<double, 4>{5.0, 3.0, 2.0, 0.0};
  const auto enableAt = [](double t, bool enable) {
    OperatorEntry e;
    e.t = t;
    e.enable = enable;
    return e;
  };
  OperatorEntry hold = enableAt(0.0, true);
  hold.mode = OperatorMode::Auto;
  const OperatorEntry release = enableAt(4.0, false), again = enableAt(10.0, true);
  s.operator_timeline = {hold, release, again};
  const ScenarioResult r = run(s);
  const crane::CraneModel m = crane::loadCraneModel(kCrane);
  bool stopped = false;
  double slew_at_release = 0, slew_before = 0;
  for (std::size_t i = 1; i < r.samples.size(); ++i) {
    const Sample& a = r.samples[i - 1];
    const Sample& b = r.samples[i];
    if (b.t < 4.0) slew_before = std::abs(b.qd[crane::kSlew]);
    if (b.t >= 4.0 && b.t < 10.0) {
      if (a.t < 4.0) slew_at_release = slew_before;
      for (int j = 0; j < kActuated; ++j) {
        const double accel = std::abs(b.qd[j] - a.qd[j]) / (b.t - a.t);
        EXPECT_LE(accel, 1.15 * m.limits[j].max_acceleration) << crane::kJointNames[j] << " at t = " << b.t;
      }
      stopped = stopped || b.state == "stopped";
      if (b.state == "stopping" || b.state == "stopped") {
        EXPECT_EQ(b.stop_reason, "enable_released") << "t = " << b.t;
      }
    }
  }
  EXPECT_GT(slew_at_release, 0.05) << "the crane was not moving when the enable was released";
  EXPECT_TRUE(stopped) << "never came to rest after the release";
  EXPECT_EQ(r.outcome, "reached") << toJson(r).dump();
  EXPECT_FALSE(r.collided);
}

}  // namespace
}  // namespace craneassist::sim
