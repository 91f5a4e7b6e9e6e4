// The joystick modes' pieces (joystick.hpp) and the navigator's handling of them, against
// the controller model: stick shaping, the joint and tip references, the manual gate, the
// neutral interlock, goals outside auto, the enable button.
#include "control/assist/joystick.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "control/assist/navigator.hpp"
#include "control/crane/kinematics.hpp"
#include "control/crane/test/test_model.hpp"
#include "control/mpc/mpc_config.hpp"
#include "perception/scene_raster.hpp"

namespace craneassist::assist {
namespace {

using namespace craneassist::crane;
using crane::test::defaultCrane;

const std::string kConfigDir = std::string(CRANEASSIST_SOURCE_DIR) + "/deploy/config/";

NavigatorConfig shippedConfig() { return loadNavigatorConfig(kConfigDir + "navigator.json"); }
// The shipped MPC, bounded by its iteration caps instead of the wall clock (see
// navigator_test.cpp).
const mpc::MpcConfig& mpcConfig() {
  static const mpc::MpcConfig c = [] {
    mpc::MpcConfig m = mpc::loadMpcConfig(kConfigDir + "mpc.json");
    m.budget_ms = 1e9;
    return m;
  }();
  return c;
}

JointVectorD start() {
  JointVectorD q;
  q << 0.0, 0.5, -1.4, 0.6, 0.0, 0.0, 0.0;
  return q;
}

perception::GridSpec grid() {
  perception::GridSpec g;
  g.min_corner = Eigen::Vector3d(-10, -10, -0.5);
  g.resolution = 0.1;
  g.size = Eigen::Vector3i(200, 200, 80);
  return g;
}

std::shared_ptr<const perception::DistanceFieldSnapshot> field(const std::vector<perception::Box>& boxes) {
  perception::Scene scene;
  scene.ground_z = -5;
  scene.boxes = boxes;
  return perception::sceneSnapshot(scene, grid(), 3.0, 0.0);
}

OperatorInput sticks(std::array<double, 5> a, bool enable = false) {
  OperatorInput in;
  in.present = true;
  for (int j = 0; j < kActuated; ++j) in.axes[j] = a[j];
  in.enable = enable;
  return in;
}

TEST(Joystick, NeutralBandAndAbsentSticksAreNeutral) {
  const JoystickConfig c = shippedConfig().joystick;
  EXPECT_FALSE(deflected(c, sticks({c.neutral_band, 0, 0, 0, -c.neutral_band})));
  EXPECT_TRUE(deflected(c, sticks({0, 0, 0, 0, -1.5 * c.neutral_band})));
  OperatorInput absent = sticks({1, 1, 1, 1, 1});
  absent.present = false;
  EXPECT_FALSE(deflected(c, absent));
  EXPECT_EQ(shapedAxes(c, absent), ActuatedVectorD::Zero());
  const ActuatedVectorD a = shapedAxes(c, sticks({2.0, -0.5, 0.01, std::nan(""), 0}));
  EXPECT_DOUBLE_EQ(a[0], 1.0);
  EXPECT_DOUBLE_EQ(a[1], -0.5);
  EXPECT_DOUBLE_EQ(a[2], 0.0);
  EXPECT_DOUBLE_EQ(a[3], 0.0) << "NaN must never become a command";
}

TEST(Joystick, ManualIsTheValveMapAndAssistTheVelocityLimit) {
  const CraneModel& m = defaultCrane();
  ActuatedVectorD full = ActuatedVectorD::Constant(1.0);
  const ActuatedVectorD u = manualVelocities(m, full);
  const ActuatedVectorD v = assistVelocities(m, -full);
  for (int j = 0; j < kActuated; ++j) {
    EXPECT_DOUBLE_EQ(u[j], m.actuators[j].valve.full_velocity_positive) << kJointNames[j];
    EXPECT_DOUBLE_EQ(v[j], -m.limits[j].max_velocity) << kJointNames[j];
  }
  // Inside the valve's deadband nothing moves.
  const ActuatedVectorD small = manualVelocities(m, ActuatedVectorD::Constant(0.5 * m.actuators[0].valve.deadband));
  EXPECT_DOUBLE_EQ(small[0], 0.0);
}

TEST(Joystick, JointReferenceIntegratesTheSticksAndStopsAtTheLimits) {
  const CraneModel& m = defaultCrane();
  ActuatedVectorD q = start().head<kActuated>();
  q[kTelescope] = m.limits[kTelescope].max - 0.1;
  ActuatedVectorD v = ActuatedVectorD::Zero();
  v[kSlew] = 0.2;
  v[kTelescope] = 0.2;  // reaches its limit after 0.5 s
  const planning::CubicSpline s = jointReference(m, q, v, 0.1, 40);
  EXPECT_NEAR(s.duration(), 4.0, 1e-12);
  EXPECT_NEAR(s.position(0.0)[kSlew], q[kSlew], 1e-12);
  EXPECT_NEAR(s.position(2.0)[kSlew], q[kSlew] + 0.4, 1e-9);
  EXPECT_NEAR(s.position(4.0)[kTelescope], m.limits[kTelescope].max, 1e-9);
  for (double t = 0; t <= 4.0; t += 0.05) EXPECT_LE(s.position(t)[kTelescope], m.limits[kTelescope].max + 0.01);
}

TEST(Joystick, TipReferenceKeepsTheTipOnTheCommandedLine) {
  const CraneModel& m = defaultCrane();
  const JoystickConfig c = shippedConfig().joystick;
  const JointVectorD q = start();
  for (const auto& [radial, vertical] : std::vector<std::pair<double, double>>{{1, 0}, {-1, 0}, {0, 1}, {0.6, -0.8}}) {
    TipCommand cmd;
    cmd.radial = radial * 0.3;
    cmd.vertical = vertical * 0.3;
    const TipReference r = tipReference(m, c, q, cmd, 0.1, 30);
    const Eigen::Vector2d p0 = planeTip(m, q);
    const Eigen::Vector2d dir = Eigen::Vector2d(radial, vertical).normalized();
    double off = 0, along = 0;
    for (double t = 0; t <= 3.0 + 1e-9; t += 0.05) {
      JointVectorD qt = q;
      qt.head<kActuated>() = r.spline.position(t);
      const Eigen::Vector2d d = planeTip(m, qt) - p0;
      off = std::max(off, std::abs(d.x() * dir.y() - d.y() * dir.x()));
      along = std::max(along, d.dot(dir));
    }
    EXPECT_LT(off, 0.01) << "radial " << radial << " vertical " << vertical;
    EXPECT_GT(along, 0.3) << "radial " << radial << " vertical " << vertical << ": the tip hardly moved";
    EXPECT_NEAR(r.spline.position(3.0)[kSlew], q[kSlew], 1e-12) << "no slew was commanded";
  }
}

TEST(Joystick, ManualGateLetsFreeMotionThroughAndStopsItBeforeAWall) {
  const CraneModel& m = defaultCrane();
  const JoystickConfig c = shippedConfig().joystick;
  StateVectorD x = StateVectorD::Zero();
  x.head<kJoints>() = start();
  ActuatedVectorD slew = ActuatedVectorD::Zero();
  slew[kSlew] = m.limits[kSlew].max_velocity;

  // Free space: untouched.
  const GateResult free = manualGate(m, c, x, slew, field({}).get(), 0.1);
  EXPECT_DOUBLE_EQ(free.scale, 1.0);
  EXPECT_TRUE(free.braking_safe);

  // A wall just ahead of the grapple in the slew's direction (+y): held to zero.
  const Eigen::Vector3d g = tcpPosition(m, start());
  perception::Box wall{Eigen::Vector3d(g.x(), g.y() + 0.55, 2.0), Eigen::Vector3d(4.0, 0.2, 8.0), 0.0, 0.0};
  const auto near = field({wall});
  const GateResult held = manualGate(m, c, x, slew, near.get(), 0.1);
  EXPECT_LT(held.scale, 0.05);
  EXPECT_EQ(held.limiting_link, kGripperLink) << "the gripper is the link closing in";
  // Away from the wall: let through, though not at full scale: accelerating away at once
  // swings the load back towards the wall, which the rollout sees.
  const GateResult away = manualGate(m, c, x, -slew, near.get(), 0.1);
  EXPECT_GT(away.scale, 0.5);
  // Further off: slowed, not stopped.
  perception::Box far = wall;
  far.center.y() += 1.0;
  const GateResult slowed = manualGate(m, c, x, slew, field({far}).get(), 0.1);
  EXPECT_GT(slowed.scale, held.scale);
  EXPECT_LT(slowed.scale, 1.0);
  // No field: nothing is known to be clear.
  EXPECT_FALSE(manualGate(m, c, x, slew, nullptr, 0.1).braking_safe);
}

TEST(JoystickConfig, ErrorsNameTheField) {
  nlohmann::json j = nlohmann::json::parse(R"({"neutral_band": 0.03, "tip_slew_rate": 0.25, "tip_radial_speed": 0.5,
    "tip_vertical_speed": 0.5, "tip_rotator_rate": 0.6, "tip_joint_weights": [1, 0, 1], "tip_centering_gain": 0.2,
    "gate_stop_clearance": 0.15, "gate_slow_clearance": 0.8, "gate_reaction_s": 0.2, "gate_settle_s": 1.5,
    "release_track_scale": 0.1, "manual_ramp_s": 1.0, "manual_release_s": 1.0})");
  try {
    parseJoystickConfig(j, "navigator.joystick");
    FAIL() << "accepted a zero weight";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("navigator.joystick.tip_joint_weights[1]"), std::string::npos) << e.what();
  }
  j["tip_joint_weights"] = {1, 1, 1};
  j["gate_slow_clearance"] = 0.1;
  EXPECT_THROW(parseJoystickConfig(j, "navigator.joystick"), ConfigError);
}

// The navigator in a joystick mode, the controller model as the plant.
struct Drive {
  const CraneModel& m = defaultCrane();
  Navigator nav{m, mpcConfig(), config()};
  static NavigatorConfig config() {
    NavigatorConfig c = shippedConfig();
    c.map_stale_s = 1e9;  // one field for the whole test
    return c;
  }
  StateVectorD x = StateVectorD::Zero();
  std::shared_ptr<const perception::DistanceFieldSnapshot> f = field({});
  double t = 0;
  Drive() { x.head<kJoints>() = start(); }
  CycleOutput step(const OperatorInput& op) {
    CycleInput in;
    in.time = t;
    in.q = x.head<kJoints>();
    in.qd = x.segment<kJoints>(kJoints);
    in.field = f;
    in.op = op;
    CycleOutput out = nav.cycle(in);
    x = discreteStep(m, x, out.command, 0.1);
    t += 0.1;
    return out;
  }
};

TEST(NavigatorJoystick, SticksHeldThroughAModeChangeActOnlyAfterNeutral) {
  Drive d;
  d.nav.setMode(Mode::kAssist);
  const OperatorInput full = sticks({1, 0, 0, 0, 0});
  for (int i = 0; i < 5; ++i) {
    const CycleOutput out = d.step(full);
    EXPECT_NE(out.status.state, NavigatorState::kMoving) << "moved on sticks held through the mode change";
  }
  d.step(sticks({0, 0, 0, 0, 0}));
  CycleOutput out;
  for (int i = 0; i < 10; ++i) out = d.step(full);
  EXPECT_EQ(out.status.state, NavigatorState::kMoving);
  EXPECT_EQ(out.status.mode, Mode::kAssist);
  EXPECT_GT(d.x[kSlew], 0.05);
}

TEST(NavigatorJoystick, GoalsAreForAutoModeOnly) {
  Drive d;
  d.nav.setMode(Mode::kManual);
  EXPECT_FALSE(d.nav.setGoal({5, 2, 2, 0}));
  d.nav.setMode(Mode::kAuto);
  EXPECT_TRUE(d.nav.setGoal({5, 2, 2, 0}));
}

TEST(NavigatorJoystick, AutoWaitsForTheEnableButtonWhereItIsRequired) {
  Drive d;
  d.nav.setEnableRequired(true);
  ASSERT_TRUE(d.nav.setGoal({5, 2, 2, 0}));
  const CycleOutput out = d.step(sticks({0, 0, 0, 0, 0}, false));
  EXPECT_FALSE(out.plan_request.has_value()) << "planned without the enable button";
  ASSERT_TRUE(out.status.stop_reason.has_value());
  EXPECT_STREQ(toString(out.status.stop_reason->code), "enable_released");
  const CycleOutput again = d.step(sticks({0, 0, 0, 0, 0}, true));
  EXPECT_TRUE(d.step(sticks({0, 0, 0, 0, 0}, true)).plan_request.has_value() || again.plan_request.has_value())
      << "holding the enable again did not go on";
}

}  // namespace
}  // namespace craneassist::assist
