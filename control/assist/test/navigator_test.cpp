// The navigator's cycle against the controller model as the plant: goals, plans, stops
// and their reasons, re-planning when blocked, smooth deceleration.
#include "control/assist/navigator.hpp"

#include <gtest/gtest.h>

#include "control/crane/test/test_model.hpp"
#include "control/mpc/mpc_config.hpp"
#include "control/crane/collision_spheres.hpp"
#include "perception/distance_field.hpp"
#include "perception/distance_field_snapshot.hpp"
#include "perception/scene.hpp"
#include "perception/scene_raster.hpp"

namespace craneassist::assist {
namespace {

using namespace craneassist::crane;
using crane::test::defaultCrane;

// The shipped MPC, its solves bounded by their iteration caps instead of the wall-clock
// budget (as the scenario runner's deterministic runs): the tests judge what the navigator
// does with the solutions, on any machine and in the sanitizer builds.
const mpc::MpcConfig& mpcConfig() {
  static const mpc::MpcConfig c = [] {
    mpc::MpcConfig m = mpc::loadMpcConfig(std::string(CRANEASSIST_SOURCE_DIR) + "/deploy/config/mpc.json");
    m.budget_ms = 1e9;
    return m;
  }();
  return c;
}
NavigatorConfig shippedConfig() {
  return loadNavigatorConfig(std::string(CRANEASSIST_SOURCE_DIR) + "/deploy/config/navigator.json");
}
// The tests build their field once (a scene raster costs more than a cycle); only the
// staleness test keeps the shipped threshold.
NavigatorConfig navigatorConfig() {
  NavigatorConfig c = shippedConfig();
  c.map_stale_s = 1e9;
  return c;
}

perception::GridSpec grid() {
  perception::GridSpec g;
  g.min_corner = Eigen::Vector3d(-10, -10, -0.5);
  g.resolution = 0.1;
  g.size = Eigen::Vector3i(200, 200, 80);
  return g;
}

JointVectorD start() {
  JointVectorD q;
  q << 0.0, 0.5, -1.4, 0.6, 0.0, 0.0, 0.0;
  return q;
}

// Rest-to-rest cubic in slew from the start to `slew` over `duration`.
std::shared_ptr<const planning::CubicSpline> slewPlan(double slew, double duration) {
  planning::CubicSpline::Coefficients c = planning::CubicSpline::Coefficients::Zero();
  c.col(0) = start().head<kActuated>();
  c(kSlew, 2) = 3.0 * slew / (duration * duration);
  c(kSlew, 3) = -2.0 * slew / (duration * duration * duration);
  return std::make_shared<planning::CubicSpline>(planning::CubicSpline::fromPieces({0.0, duration}, {c}));
}

// The crane as its own controller model, 10 Hz, with a field rebuilt each cycle.
struct Loop {
  const CraneModel& m = defaultCrane();
  Navigator nav;
  StateVectorD x = StateVectorD::Zero();
  perception::Scene scene;
  std::shared_ptr<const perception::DistanceFieldSnapshot> field;
  double t = 0;
  double max_accel_ratio = 0;
  std::vector<PlanRequest> requests;

  explicit Loop(const NavigatorConfig& config = navigatorConfig(), const std::vector<perception::Box>& boxes = {})
      : nav(m, mpcConfig(), config) {
    x.head<kJoints>() = start();
    scene.ground_z = -5;
    scene.boxes = boxes;
    field = perception::sceneSnapshot(scene, grid(), 3.0, 0.0);
  }
  CycleOutput step(const OperatorInput& op = {}) {
    CycleInput in;
    in.time = t;
    in.q = x.head<kJoints>();
    in.qd = x.segment<kJoints>(kJoints);
    in.field = field;
    in.op = op;
    CycleOutput out = nav.cycle(in);
    if (out.plan_request) requests.push_back(*out.plan_request);
    x = discreteStep(m, x, out.command, 0.1);
    for (int j = 0; j < kActuated; ++j) {
      max_accel_ratio = std::max(max_accel_ratio, std::abs(x[2 * kJoints + j]) / m.limits[j].max_acceleration);
    }
    t += 0.1;
    return out;
  }
};

GripperPose poseAt(double slew) {
  JointVectorD q = start();
  q[kSlew] = slew;
  return gripperPose(defaultCrane(), q);
}

TEST(Navigator, AGoalRequestsAPlanFromTheCurrentStateAndReachesItOnTheAnswer) {
  Loop loop;
  loop.nav.setGoal(poseAt(0.6));
  CycleOutput out = loop.step();
  ASSERT_TRUE(out.plan_request);
  EXPECT_EQ(out.status.state, NavigatorState::kPlanning);
  EXPECT_FALSE(out.plan_request->replan);
  EXPECT_LT((out.plan_request->start - start()).norm(), 1e-12);
  loop.nav.planAnswer({out.plan_request->id, true, slewPlan(0.6, 4.0), StopCode::kNoCollisionFreePath, "", std::nullopt});
  NavigatorState last = out.status.state;
  for (int i = 0; i < 80 && last != NavigatorState::kReached; ++i) last = loop.step().status.state;
  EXPECT_EQ(last, NavigatorState::kReached);
  const GripperPose g = gripperPose(defaultCrane(), loop.x.head<kJoints>());
  const GripperPose goal = poseAt(0.6);
  EXPECT_LT(std::hypot(g.x - goal.x, g.y - goal.y, g.z - goal.z), navigatorConfig().reached_tolerance);
  EXPECT_LT(loop.max_accel_ratio, 1.0 + 1e-6);
}

TEST(Navigator, APlannerFailureStopsWithThePlannersCode) {
  Loop loop;
  loop.nav.setGoal(poseAt(0.6));
  const CycleOutput out = loop.step();
  loop.nav.planAnswer({out.plan_request->id, false, nullptr, StopCode::kGoalUnreachable, "beyond reach", std::nullopt});
  NavigatorStatus st;
  for (int i = 0; i < 5; ++i) st = loop.step().status;
  EXPECT_EQ(st.state, NavigatorState::kStopped);
  ASSERT_TRUE(st.stop_reason);
  EXPECT_STREQ(toString(st.stop_reason->code), "goal_unreachable");
  EXPECT_NE(st.stop_reason->text.find("beyond reach"), std::string::npos);
}

TEST(Navigator, AnAnswerToAnOlderRequestIsIgnored) {
  Loop loop;
  loop.nav.setGoal(poseAt(0.6));
  const CycleOutput first = loop.step();
  loop.nav.setGoal(poseAt(-0.6));
  const CycleOutput second = loop.step();
  ASSERT_TRUE(second.plan_request);
  loop.nav.planAnswer({first.plan_request->id, true, slewPlan(0.6, 4.0), StopCode::kNoCollisionFreePath, "", std::nullopt});
  EXPECT_EQ(loop.step().status.state, NavigatorState::kPlanning);
}

TEST(Navigator, OperatorStopDeceleratesWithinTheLimitsAndEndsStopped) {
  Loop loop;
  loop.nav.setGoal(poseAt(1.2));
  const CycleOutput out = loop.step();
  loop.nav.planAnswer({out.plan_request->id, true, slewPlan(1.2, 4.0), StopCode::kNoCollisionFreePath, "", std::nullopt});
  for (int i = 0; i < 20; ++i) loop.step();  // at speed, half way
  ASSERT_GT(std::abs(loop.x[kJoints + kSlew]), 0.2);
  loop.nav.operatorStop();
  // Stopped means the joints still and the load settled (the MPC damps the swing the
  // braking excited): within 6 s of the stop at speed.
  NavigatorStatus st;
  int cycles = 0;
  for (; cycles < 60 && st.state != NavigatorState::kStopped; ++cycles) st = loop.step().status;
  std::printf("stopped %.1f s after the stop\n", 0.1 * cycles);
  EXPECT_EQ(st.state, NavigatorState::kStopped);
  for (int i = 0; i < 10; ++i) st = loop.step().status;  // and it stays at rest
  EXPECT_EQ(st.state, NavigatorState::kStopped);
  EXPECT_LT(loop.x.segment<kPassive>(kJoints + kActuated).cwiseAbs().maxCoeff(), navigatorConfig().stopped_sway_rate);
  ASSERT_TRUE(st.stop_reason);
  EXPECT_STREQ(toString(st.stop_reason->code), "operator_stop");
  EXPECT_LT(loop.max_accel_ratio, 1.0 + 1e-6);
  EXPECT_LT(std::abs(loop.x[kJoints + kSlew]), 0.02);
}

TEST(Navigator, AStaleMapStopsTheMove) {
  Loop loop(shippedConfig());  // the field was built at t = 0 and never again
  loop.nav.setGoal(poseAt(1.2));
  const CycleOutput out = loop.step();
  loop.nav.planAnswer({out.plan_request->id, true, slewPlan(1.2, 4.0), StopCode::kNoCollisionFreePath, "", std::nullopt});
  NavigatorStatus st;
  for (int i = 0; i < 60; ++i) st = loop.step().status;
  ASSERT_TRUE(st.stop_reason);
  EXPECT_STREQ(toString(st.stop_reason->code), "map_stale");
  EXPECT_EQ(st.state, NavigatorState::kStopped);
}

TEST(Navigator, ABlockedMoveReplansThenStopsWithBlockedByObstacle) {
  // A wall across the slewing path, half way.
  JointVectorD mid = start();
  mid[kSlew] = 0.6;
  const Eigen::Vector3d p = tcpPosition(defaultCrane(), mid);
  Loop loop(navigatorConfig(), {{Eigen::Vector3d(p.x(), p.y(), 2.0), Eigen::Vector3d(3.0, 0.4, 8.0), 0.6, 0.0}});
  loop.nav.setGoal(poseAt(1.2));
  NavigatorStatus st;
  for (int i = 0; i < 200; ++i) {
    const CycleOutput out = loop.step();
    st = out.status;
    // The "planner" insists on the same plan through the wall from wherever the crane is.
    if (out.plan_request) loop.nav.planAnswer({out.plan_request->id, true, slewPlan(1.2, 4.0), StopCode::kNoCollisionFreePath, "", std::nullopt});
  }
  ASSERT_EQ(loop.requests.size(), 1u + navigatorConfig().replan_tries);
  EXPECT_TRUE(loop.requests.back().replan);
  EXPECT_EQ(st.state, NavigatorState::kStopped);
  ASSERT_TRUE(st.stop_reason);
  EXPECT_STREQ(toString(st.stop_reason->code), "blocked_by_obstacle");
}

// A scene of boxes far above the ground of the navigator tests (ground_z -5).
perception::Scene boxScene(const std::vector<perception::Box>& boxes = {}) {
  perception::Scene s;
  s.ground_z = -5;
  s.boxes = boxes;
  return s;
}

// A field that knows observed space: `unobserved` never seen (not known free), `occupied`
// seen occupied (in both fields, as the perception's rule makes it).
std::shared_ptr<const perception::DistanceFieldSnapshot> observedField(const perception::Scene& unobserved,
                                                                       const perception::Scene& occupied) {
  perception::DistanceField occ(grid(), 3.0), nkf(grid(), 3.0);
  for (const std::int64_t i : perception::rasterizeScene(unobserved, grid(), 0.0)) nkf.setOccupiedIndex(i, true);
  for (const std::int64_t i : perception::rasterizeScene(occupied, grid(), 0.0)) {
    occ.setOccupiedIndex(i, true);
    nkf.setOccupiedIndex(i, true);
  }
  occ.update();
  nkf.update();
  return std::make_shared<const perception::DistanceFieldSnapshot>(occ, &nkf, 0.1, 1, 0.0);
}

// The wall of the blocked test: across the slewing path, half way to slew 1.2.
perception::Scene wallHalfWay() {
  JointVectorD mid = start();
  mid[kSlew] = 0.6;
  const Eigen::Vector3d p = tcpPosition(defaultCrane(), mid);
  return boxScene({{Eigen::Vector3d(p.x(), p.y(), 2.0), Eigen::Vector3d(3.0, 0.4, 8.0), 0.6, 0.0}});
}

// The least clearance of any collision sphere at q to the scene's true geometry.
double trueClearance(const perception::Scene& scene, const JointVectorD& q) {
  const crane::SphereSet<double> s = crane::collisionSpheres(defaultCrane(), q);
  double least = std::numeric_limits<double>::infinity();
  for (int link = 0; link < kLinks; ++link) {
    for (int k = 0; k < s.count[link]; ++k)
      least = std::min(least, perception::distanceToScene(scene, s.center[link][k], 0.0).distance - s.radius[link][k]);
  }
  return least;
}

TEST(Navigator, HeldBackByUnobservedSpaceItStopsWithUnobservedSpaceNamingTheLinkAndWhere) {
  // The wall of the test above, but never observed: the crane stops in front of it as in
  // front of an obstacle, and says that it is space no sensor has seen. The same wall seen
  // occupied is blocked_by_obstacle.
  const perception::Scene wall = wallHalfWay();
  const perception::Scene none = boxScene();
  for (const bool seen : {false, true}) {
    Loop loop;
    loop.field = seen ? observedField(none, wall) : observedField(wall, none);
    loop.nav.setGoal(poseAt(1.2));
    NavigatorStatus st;
    double min_clearance = 1e9;
    for (int i = 0; i < 200; ++i) {
      const CycleOutput out = loop.step();
      st = out.status;
      if (out.plan_request) loop.nav.planAnswer({out.plan_request->id, true, slewPlan(1.2, 4.0), StopCode::kNoCollisionFreePath, "", std::nullopt});
      min_clearance = std::min(min_clearance, trueClearance(wall, loop.x.head<kJoints>()));
    }
    EXPECT_EQ(st.state, NavigatorState::kStopped) << (seen ? "seen" : "unobserved");
    ASSERT_TRUE(st.stop_reason);
    EXPECT_GT(min_clearance, 0.0) << "the crane touched the wall";
    if (seen) {
      EXPECT_STREQ(toString(st.stop_reason->code), "blocked_by_obstacle");
    } else {
      EXPECT_STREQ(toString(st.stop_reason->code), "unobserved_space") << st.stop_reason->text;
      EXPECT_NE(st.stop_reason->text.find("would enter unobserved space near ("), std::string::npos) << st.stop_reason->text;
    }
  }
}

TEST(Navigator, TheJoystickGateHoldsAtTheBorderOfUnobservedSpaceAndSaysSo) {
  // Manual mode, full slew stick towards the wall of the tests above: never observed, the
  // gate holds the crane clear of it and names unobserved space as the reason; seen
  // occupied, the same hold names an obstacle. The crane never touches it.
  const perception::Scene wall = wallHalfWay();
  const perception::Scene none = boxScene();
  NavigatorConfig config = navigatorConfig();
  config.map_stale_s = 1e9;  // one field for the whole test
  for (const bool seen : {false, true}) {
    Loop loop(config);
    loop.field = seen ? observedField(none, wall) : observedField(wall, none);
    loop.nav.setMode(Mode::kManual);
    int held = 0, held_unobserved = 0;
    double min_clearance = 1e9;
    for (int i = 0; i < 120; ++i) {
      OperatorInput op;
      op.present = true;
      op.axes[kSlew] = i < 2 ? 0.0 : 1.0;  // neutral first: sticks held through the mode change act only after it
      const CycleOutput out = loop.step(op);
      if (out.status.gate < 0.5 && out.status.gate_link >= 0) {
        ++held;
        held_unobserved += out.status.gate_unobserved ? 1 : 0;
      }
      min_clearance = std::min(min_clearance, trueClearance(wall, loop.x.head<kJoints>()));
    }
    EXPECT_GT(held, 20) << (seen ? "seen" : "unobserved") << ": the gate never held";
    EXPECT_GT(min_clearance, 0.0) << (seen ? "seen" : "unobserved") << ": the crane touched the wall";
    if (seen) {
      EXPECT_EQ(held_unobserved, 0);
    } else {
      // While the MPC filters the held command, its least-clearance link may at moments be
      // another than the one at the wall.
      EXPECT_GE(held_unobserved, 0.9 * held) << held_unobserved << " of " << held;
    }
    EXPECT_LT(loop.x[kSlew], 0.6);
  }
}

TEST(Navigator, APlannerFailureWithTheGoalInUnobservedSpaceStopsWithUnobservedSpace) {
  // The planner found no path; its target configuration stands in space no sensor has
  // seen: that is the reason the operator is told. With the goal in known space the
  // planner's own code stays.
  JointVectorD goal_q = start();
  goal_q[kSlew] = 1.2;
  const Eigen::Vector3d tip = tcpPosition(defaultCrane(), goal_q);
  const perception::Scene around_goal = boxScene({{tip, Eigen::Vector3d(1.0, 1.0, 1.0), 0.0, 0.0}});
  const perception::Scene none = boxScene();
  for (const bool unobserved : {true, false}) {
    Loop loop;
    loop.field = unobserved ? observedField(around_goal, none) : observedField(none, none);
    loop.nav.setGoal(poseAt(1.2));
    const CycleOutput out = loop.step();
    PlanAnswer a{out.plan_request->id, false, nullptr, StopCode::kNoCollisionFreePath, "no path", goal_q};
    loop.nav.planAnswer(a);
    NavigatorStatus st;
    for (int i = 0; i < 5; ++i) st = loop.step().status;
    ASSERT_TRUE(st.stop_reason);
    EXPECT_STREQ(toString(st.stop_reason->code), unobserved ? "unobserved_space" : "no_collision_free_path") << st.stop_reason->text;
    if (unobserved) {
      EXPECT_NE(st.stop_reason->text.find("At the goal the gripper"), std::string::npos) << st.stop_reason->text;
    }
  }
}

TEST(Navigator, HeldAtUnobservedSpaceWithTheGoalInsideASeenObstacleItStopsBlockedByThatObstacle) {
  // The crane is held at the unobserved wall half way; re-planning from there fails because
  // the goal configuration stands inside a box a sensor has seen (a truck parked on the drop
  // point). The reason is the obstacle, not the unobserved space on the way. With the goal
  // clear the same failed re-plan stops with unobserved_space.
  JointVectorD goal_q = start();
  goal_q[kSlew] = 1.2;
  const Eigen::Vector3d tip = tcpPosition(defaultCrane(), goal_q);
  const perception::Scene wall = wallHalfWay();
  for (const bool goal_in_box : {true, false}) {
    Loop loop;
    loop.field = observedField(wall, goal_in_box ? boxScene({{tip, Eigen::Vector3d(1.0, 1.0, 1.0), 0.0, 0.0}}) : boxScene());
    loop.nav.setGoal(poseAt(1.2));
    NavigatorStatus st;
    int answered = 0;
    for (int i = 0; i < 300 && st.state != NavigatorState::kStopped; ++i) {
      const CycleOutput out = loop.step();
      st = out.status;
      if (!out.plan_request) continue;
      if (answered++ == 0) {
        loop.nav.planAnswer({out.plan_request->id, true, slewPlan(1.2, 4.0), StopCode::kNoCollisionFreePath, "", std::nullopt});
      } else {
        loop.nav.planAnswer({out.plan_request->id, false, nullptr, StopCode::kNoCollisionFreePath,
                             "the goal configuration is in collision", goal_q});
      }
    }
    EXPECT_GT(answered, 1) << "never re-planned";
    ASSERT_TRUE(st.stop_reason);
    EXPECT_STREQ(toString(st.stop_reason->code), goal_in_box ? "blocked_by_obstacle" : "unobserved_space")
        << st.stop_reason->text;
    EXPECT_LT(loop.x[kSlew], 0.6);
  }
}

// Rest-to-rest cubic in slew from the joints `from` to `slew` over `duration`.
std::shared_ptr<const planning::CubicSpline> slewPlanFrom(const JointVectorD& from, double slew, double duration) {
  planning::CubicSpline::Coefficients c = planning::CubicSpline::Coefficients::Zero();
  c.col(0) = from.head<kActuated>();
  const double d = slew - from[kSlew];
  c(kSlew, 2) = 3.0 * d / (duration * duration);
  c(kSlew, 3) = -2.0 * d / (duration * duration * duration);
  return std::make_shared<planning::CubicSpline>(planning::CubicSpline::fromPieces({0.0, duration}, {c}));
}

TEST(Navigator, AProvisionalPlanHeldAtUnobservedSpaceIsPlannedAgainFromThereOnceTheSensorsHaveLooked) {
  // The only way to the goal leads through a wall of space no sensor has seen; the planner
  // answers with a provisional path through it. The crane follows it up to the border and
  // is held there (never inside). Plans again from there: when the sensors have seen the
  // space free meanwhile, the new plan is not provisional and the goal is reached; when the
  // space stays unobserved, the look re-plans run out and the stop says unobserved_space.
  const perception::Scene wall = wallHalfWay();
  const perception::Scene none = boxScene();
  const int looks = navigatorConfig().look_tries;
  for (const bool seen_later : {true, false}) {
    Loop loop;
    loop.field = observedField(wall, none);
    loop.nav.setGoal(poseAt(1.2));
    NavigatorStatus st;
    double min_clearance = 1e9;
    int answered = 0, provisional_seen = 0;
    bool wall_seen_free = false;
    for (int i = 0; i < 400 && st.state != NavigatorState::kReached && st.state != NavigatorState::kStopped; ++i) {
      const CycleOutput out = loop.step();
      st = out.status;
      provisional_seen += st.provisional ? 1 : 0;
      if (out.plan_request) {
        const bool first = answered++ == 0;
        if (!first && seen_later) {  // the sensors looked: the wall was free space
          loop.field = observedField(none, none);
          wall_seen_free = true;
        }
        PlanAnswer a{out.plan_request->id, true, slewPlanFrom(out.plan_request->start, 1.2, 4.0), StopCode::kNoCollisionFreePath, "", std::nullopt};
        a.provisional = first || !seen_later;
        loop.nav.planAnswer(a);
      }
      // Clear of the unobserved wall for as long as it was unobserved.
      if (!wall_seen_free) min_clearance = std::min(min_clearance, trueClearance(wall, loop.x.head<kJoints>()));
    }
    EXPECT_GT(provisional_seen, 0) << "the status never said the plan was provisional";
    if (seen_later) {
      EXPECT_EQ(st.state, NavigatorState::kReached);
      EXPECT_EQ(answered, 2) << "one look re-plan from the border";
      EXPECT_EQ(st.looks, 1);
      EXPECT_FALSE(st.provisional);
      EXPECT_GT(min_clearance, 0.0) << "entered the unobserved wall before it was seen free";
    } else {
      EXPECT_EQ(st.state, NavigatorState::kStopped);
      EXPECT_EQ(answered, 1 + looks);
      EXPECT_EQ(st.looks, looks);
      EXPECT_GT(min_clearance, 0.0) << "the crane entered unobserved space";
      ASSERT_TRUE(st.stop_reason);
      EXPECT_STREQ(toString(st.stop_reason->code), "unobserved_space") << st.stop_reason->text;
      EXPECT_NE(st.stop_reason->text.find("Looked again " + std::to_string(looks) + " times."), std::string::npos)
          << st.stop_reason->text;
    }
  }
}

TEST(Navigator, APlanEndingInsideANewObstacleEndsBlockedOnceTheCraneStandsShortOfTheGoal) {
  // The goal itself is behind a wall (a truck parked on the drop point): the progress can
  // run to the plan's end (the tracking error stays bounded), so only "at the end, standing,
  // short of the goal" tells that there is no way forward.
  JointVectorD wall_at = start();
  wall_at[kSlew] = 0.5;
  const Eigen::Vector3d p = tcpPosition(defaultCrane(), wall_at);
  Loop loop(navigatorConfig(), {{Eigen::Vector3d(p.x(), p.y(), 2.0), Eigen::Vector3d(3.0, 0.4, 8.0), 0.5, 0.0}});
  loop.nav.setGoal(poseAt(0.6));
  NavigatorStatus st;
  for (int i = 0; i < 200; ++i) {
    const CycleOutput out = loop.step();
    st = out.status;
    if (out.plan_request) loop.nav.planAnswer({out.plan_request->id, true, slewPlan(0.6, 3.0), StopCode::kNoCollisionFreePath, "", std::nullopt});
  }
  EXPECT_EQ(loop.requests.size(), 1u + navigatorConfig().replan_tries);
  EXPECT_EQ(st.state, NavigatorState::kStopped);
  ASSERT_TRUE(st.stop_reason);
  EXPECT_STREQ(toString(st.stop_reason->code), "blocked_by_obstacle");
  EXPECT_LT(loop.x[kSlew], 0.5);
}

TEST(Navigator, ConfigErrorsNameTheField) {
  nlohmann::json j = nlohmann::json::parse(R"({"map_stale_s": 1, "blocked_progress_rate": 0.1, "blocked_time_s": 1.5, "blocked_approach": 0.03,
    "replan_tries": 2.5, "reached_tolerance": 0.1, "joint_limit_tolerance": 0.05, "stopped_velocity": 0.02, "stopped_sway_rate": 0.05, "goal_integral_gain": 0.3, "goal_integral_limit": 0.03, "goal_integral_deadzone": 0.002})");
  try {
    parseNavigatorConfig(j);
    FAIL() << "accepted a fractional replan_tries";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("navigator.replan_tries"), std::string::npos) << e.what();
  }
}

TEST(ProgressWindow, SpikesAboveTheThresholdDoNotHideAStandstillButSteadyProgressIsNotBlocked) {
  // 1.5 s at 0.1 s, threshold 0.2: held, with taudot 0.7 one cycle in five and 0.05 else
  // (mean 0.18), the window judges blocked once full, which a per-cycle test never would.
  ProgressWindow held(1.5, 0.1, 0.2);
  double tau = 0;
  int first_blocked = -1;
  for (int i = 0; i < 40 && first_blocked < 0; ++i) {
    tau += 0.1 * (i % 5 == 0 ? 0.7 : 0.05);
    if (held.blocked(tau)) first_blocked = i;
  }
  EXPECT_EQ(first_blocked, 15) << "blocked as soon as the window spans 1.5 s, not before";
  // Progress at 0.25 (above the threshold) with the same spikes' pattern is never blocked.
  ProgressWindow moving(1.5, 0.1, 0.2);
  tau = 0;
  for (int i = 0; i < 100; ++i) {
    tau += 0.1 * (i % 5 == 0 ? 0.45 : 0.1875);
    EXPECT_FALSE(moving.blocked(tau)) << "cycle " << i;
  }
  // After a reset the window fills again before it judges.
  held.reset();
  for (int i = 0; i < 15; ++i) EXPECT_FALSE(held.blocked(tau));
  EXPECT_TRUE(held.blocked(tau));
}

TEST(AtRest, NeedsTheJointsStillAndTheLoadSettledTheOneDefinitionForEveryUser) {
  const NavigatorConfig c = navigatorConfig();
  JointVectorD qd = JointVectorD::Zero();
  EXPECT_TRUE(atRest(c, qd));
  qd[kSlew] = 1.5 * c.stopped_velocity;
  EXPECT_FALSE(jointsStill(c, qd));
  EXPECT_FALSE(atRest(c, qd));
  qd.setZero();
  qd[kJoints - 1] = 1.5 * c.stopped_sway_rate;  // a sway rate: the load still swinging
  EXPECT_TRUE(jointsStill(c, qd));
  EXPECT_FALSE(loadSettled(c, qd));
  EXPECT_FALSE(atRest(c, qd)) << "a swinging load is not at rest, however still the joints";
  EXPECT_TRUE(loadSettled(c, qd, 2.0)) << "nearly settled, the integral action's looser test";
}

}  // namespace
}  // namespace craneassist::assist
