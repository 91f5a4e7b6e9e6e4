#include "planning/vpsto_planner.hpp"

#include <array>
#include <atomic>
#include <thread>
#include <chrono>
#include <vector>
#include <cmath>

#include <gtest/gtest.h>

#include "control/crane/test/test_model.hpp"

#include "control/crane/hydraulics.hpp"
#include "control/crane/kinematics.hpp"
#include "perception/scene_raster.hpp"
#include "planning/ompl_baseline.hpp"
#include "planning/via_point_spline.hpp"

namespace craneassist::planning {
namespace {

using crane::test::defaultCrane;

perception::GridSpec defaultGrid() {
  return perception::GridSpec::around({-10, -10, -0.5}, {10, 10, 7.5}, 0.1);
}

crane::JointVectorD startPose() {
  crane::JointVectorD q;
  q << 0.0, 0.6, -1.6, 0.5, 0.0, 0.0, 0.0;
  return q;
}

// Limits checked from the spline's positions alone: central differences on a fine grid.
void expectWithinLimits(const crane::CraneModel& m, const CubicSpline& s) {
  const double h = 1e-3;
  double worst_v = 0, worst_a = 0, worst_q = 0;
  for (double t = h; t < s.duration() - h; t += 0.01) {
    const JointVector5 a = s.position(t - h), b = s.position(t), c = s.position(t + h);
    const JointVector5 v = (c - a) / (2 * h), acc = (c - 2 * b + a) / (h * h);
    for (int j = 0; j < crane::kActuated; ++j) {
      worst_v = std::max(worst_v, std::abs(v[j]) / m.limits[j].max_velocity);
      worst_a = std::max(worst_a, std::abs(acc[j]) / m.limits[j].max_acceleration);
    }
    crane::ActuatedVectorD qa = b, qd = v;
    worst_q = std::max(worst_q, crane::pumpFlow<double>(m, qa, qd) / m.pump_max_flow);
  }
  EXPECT_LE(worst_v, 1.0 + 1e-3);
  EXPECT_LE(worst_a, 1.0 + 1e-2);  // second differences carry O(h^2) error
  EXPECT_LE(worst_q, 1.0 + 1e-3);
}

double exactClearance(const crane::CraneModel& m, const perception::Scene& scene, const CubicSpline& s) {
  const SceneDistance exact(scene, 0.0);
  double worst = 1e9;
  for (double t = 0; t <= s.duration(); t += 0.01) {
    crane::JointVectorD q = crane::JointVectorD::Zero();
    q.head<crane::kActuated>() = s.position(t);
    const LinkClearance c = linkClearance(m, exact, q);
    worst = std::min(worst, *std::min_element(c.begin(), c.end()));
  }
  return worst;
}

TEST(Planner, FreeSpaceMovesAreWithinFifteenPercentOfTheTimeOptimalStraightLineBound) {
  // The bound: every joint on the same synchronised bang-coast-bang profile at its limits;
  // below the largest single-joint minimum time a limit must be violated. Moves where the
  // pump does not bind.
  const crane::CraneModel& m = defaultCrane();
  const SnapshotDistance field(perception::sceneSnapshot({}, defaultGrid(), 3.0, 0));
  JointVector5 v, a;
  for (int j = 0; j < crane::kActuated; ++j) {
    v[j] = m.limits[j].max_velocity;
    a[j] = m.limits[j].max_acceleration;
  }
  const std::vector<std::array<double, 5>> moves = {
      {1.2, 0.75, -1.6, 0.5, 0.8}, {-2.0, 0.8, -1.5, 0.4, -1.0}, {0.6, 0.9, -1.3, 0.7, 2.0}};
  for (const auto& move : moves) {
    crane::JointVectorD goal = startPose();
    for (int j = 0; j < crane::kActuated; ++j) goal[j] = move[j];
    // Bounded by its iterations, not by the wall clock: the plan's quality is the test, on
    // any machine and in the sanitizer builds (several times slower).
    PlannerOptions options;
    options.time_budget = 60.0;
    const PlanResult r = planToConfiguration(m, field, startPose(), goal, options);
    ASSERT_TRUE(r.ok) << r.message;
    const double bound = straightLineMinimumDuration(startPose().head<5>(), goal.head<5>(), v, a);
    // A true lower bound for any path: each joint's own rest-to-rest minimum time.
    double lower = 0;
    for (int j = 0; j < crane::kActuated; ++j) {
      JointVector5 only = startPose().head<5>();
      only[j] = goal[j];
      lower = std::max(lower, straightLineMinimumDuration(startPose().head<5>(), only, v, a));
    }
    EXPECT_GE(r.duration, lower * (1 - 1e-6));
    EXPECT_LE(r.duration, 1.15 * bound) << "bound " << bound;
    RecordProperty("duration_over_bound_slew_" + std::to_string(move[0]), std::to_string(r.duration / bound));
    expectWithinLimits(m, r.reference);
  }
}

TEST(Planner, GoalBehindAWallIsReachedOverItCollisionFreeOnTheExactGeometry) {
  const crane::CraneModel& m = defaultCrane();
  perception::Scene scene;
  scene.boxes.push_back({{4.8, 2.6, 1.4}, {0.5, 2.4, 2.8}, 0.55, 0.0});  // a wall across the way
  const SnapshotDistance field(perception::sceneSnapshot(scene, defaultGrid(), 3.0, 0));
  PlannerOptions options;
  const PlanResult r = planToPose(m, field, startPose(), {3.8, 5.2, 1.2, 0.0}, options);
  ASSERT_TRUE(r.ok) << r.message;
  expectWithinLimits(m, r.reference);
  EXPECT_GE(exactClearance(m, scene, r.reference), options.clearance - 0.03);
  // The goal was really reached (the reference ends at the IK target).
  crane::JointVectorD end = r.goal;
  end.head<crane::kActuated>() = r.reference.position(r.duration);
  const crane::GripperPose g = crane::gripperPose(m, end);
  EXPECT_NEAR(g.x, 3.8, 1e-3);
  EXPECT_NEAR(g.y, 5.2, 1e-3);
  EXPECT_NEAR(g.z, 1.2, 1e-3);
}

TEST(Planner, ARaisedCancelEndsThePlanWithCancelled) {
  const crane::CraneModel& m = defaultCrane();
  perception::Scene scene;
  scene.boxes.push_back({{4.8, 2.6, 1.4}, {0.5, 2.4, 2.8}, 0.55, 0.0});
  const SnapshotDistance field(perception::sceneSnapshot(scene, defaultGrid(), 3.0, 0));
  PlannerOptions options = budgetBoundSearch(30.0);
  std::atomic<bool> cancel{false};
  options.cancel = &cancel;
  std::chrono::steady_clock::time_point raised;
  std::thread canceller([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    raised = std::chrono::steady_clock::now();
    cancel.store(true);
  });
  const PlanResult r = planToPose(m, field, startPose(), {3.8, 5.2, 1.2, 0.0}, options);
  const double after_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - raised).count();
  canceller.join();
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.error, PlanError::kCancelled) << r.message;
  EXPECT_STREQ(toString(r.error), "cancelled");
  EXPECT_GT(r.evaluations, 0) << "it was planning when cancelled";
  // Functional, not a timing target (bench plan measures the latency): far inside the 30 s.
  EXPECT_LT(after_s, 1.0);
  // Raised before the start: nothing is planned.
  const PlanResult none = planToPose(m, field, startPose(), {3.8, 5.2, 1.2, 0.0}, options);
  EXPECT_EQ(none.error, PlanError::kCancelled);
}

TEST(Planner, GoalOutOfReachFailsFastWithGoalUnreachable) {
  const crane::CraneModel& m = defaultCrane();
  const SnapshotDistance field(perception::sceneSnapshot({}, defaultGrid(), 3.0, 0));
  const auto t0 = std::chrono::steady_clock::now();
  const PlanResult r = planToPose(m, field, startPose(), {13.0, 0.0, 1.5, 0.0});
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.error, PlanError::kGoalUnreachable);
  EXPECT_STREQ(toString(r.error), "goal_unreachable");
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 0.1);
}

TEST(Planner, GoalInsideAnObstacleFailsFastWithNoCollisionFreePath) {
  const crane::CraneModel& m = defaultCrane();
  perception::Scene scene;
  scene.boxes.push_back({{6.0, 0.0, 1.0}, {1.2, 1.2, 2.0}, 0.0, 0.0});
  const SnapshotDistance field(perception::sceneSnapshot(scene, defaultGrid(), 3.0, 0));
  const auto t0 = std::chrono::steady_clock::now();
  const PlanResult r = planToPose(m, field, startPose(), {6.0, 0.0, 1.5, 0.0});
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.error, PlanError::kNoCollisionFreePath) << r.message;
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 0.1);
  // The answer names the goal configuration, so that the caller can say what holds it.
  const crane::GripperPose g = crane::gripperPose(m, r.goal);
  EXPECT_NEAR(g.x, 6.0, 1e-3);
  EXPECT_NEAR(g.z, 1.5, 1e-3);
}

TEST(Planner, APlanThatCutsATrunkBetweenItsCollisionSamplesIsSearchedAgainDenselyNotReturned) {
  // Thin trunks along a long slew at reach, and a search that looks at the clearance at
  // only 6 instants: its best plans pass between them through a trunk's corner, which the
  // dense check finds; the second, dense search must come back clear of them.
  const crane::CraneModel& m = defaultCrane();
  perception::Scene scene;
  for (double a = 0.35; a < 1.3; a += 0.3)
    scene.cylinders.push_back({{5.2 * std::cos(a), 5.2 * std::sin(a), 0.0}, 0.12, 6.0, 0.0});
  const SnapshotDistance field(perception::sceneSnapshot(scene, defaultGrid(), 3.0, 0));
  PlannerOptions options;
  options.evaluation_points = 12;
  options.collision_stride = 2;
  options.time_budget = 20.0;  // the outcome, not the wall clock, is under test
  int dense = 0, repaired = 0;
  for (std::uint64_t seed = 1; seed <= 4; ++seed) {
    options.seed = seed;
    const PlanResult r = planToPose(m, field, startPose(), {0.9, 5.6, 1.6, 0.0}, options);
    dense += r.dense_search ? 1 : 0;
    repaired += r.dense_search && r.ok ? 1 : 0;
    if (!r.ok) {
      EXPECT_EQ(r.error, PlanError::kNoCollisionFreePath) << r.message;
      continue;
    }
    EXPECT_GE(exactClearance(m, scene, r.reference), 0.0) << "seed " << seed;
    EXPECT_GE(checkTrajectory(m, field, r.reference, options.sample_fraction).min_clearance, 0.0) << "seed " << seed;
  }
  EXPECT_GE(dense, 1) << "no coarse plan cut a trunk: the case does not test the dense search";
  EXPECT_GE(repaired, 1) << "the dense search found no clear plan where the coarse one cut a trunk";
}

TEST(Planner, SameSeedGivesTheSameTrajectory) {
  const crane::CraneModel& m = defaultCrane();
  perception::Scene scene;
  scene.boxes.push_back({{5.0, 1.8, 2.0}, {0.8, 1.2, 4.0}, 0.3, 0.0});
  const SnapshotDistance field(perception::sceneSnapshot(scene, defaultGrid(), 3.0, 0));
  PlannerOptions options;
  options.time_budget = 30;  // stop by convergence, not by the clock, so that runs are comparable
  const PlanResult a = planToPose(m, field, startPose(), {5.5, 3.5, 1.5, 0.0}, options);
  const PlanResult b = planToPose(m, field, startPose(), {5.5, 3.5, 1.5, 0.0}, options);
  ASSERT_TRUE(a.ok && b.ok);
  EXPECT_EQ(a.duration, b.duration);
  EXPECT_EQ(a.reference.toJson().dump(), b.reference.toJson().dump());
}

TEST(Planner, StartsMarginallyOutsideALimitOrInContactOrAtTheGoalArePlanned) {
  const crane::CraneModel& m = defaultCrane();
  const SnapshotDistance open(perception::sceneSnapshot({}, defaultGrid(), 3.0, 0));
  crane::JointVectorD start = startPose();
  start[crane::kTelescope] = -0.0005;  // noise at the end stop
  const PlanResult noisy = planToPose(m, open, start, {5.0, 3.0, 1.5, 0.0});
  EXPECT_TRUE(noisy.ok) << noisy.message;
  // The gripper resting on a log pile: leave it, even though the start is in contact.
  const crane::GripperPose rest = crane::gripperPose(m, startPose());
  perception::Scene pile;
  pile.boxes.push_back({{rest.x, rest.y, 0.25}, {1.2, 2.0, 0.5}, 0.0, 0.0});
  const SnapshotDistance piled(perception::sceneSnapshot(pile, defaultGrid(), 3.0, 0));
  const PlanResult lifted = planToPose(m, piled, startPose(), {5.0, 3.0, 1.8, 0.0});
  EXPECT_TRUE(lifted.ok) << lifted.message;
  // Already at the goal: a reference that holds, at once.
  crane::JointVectorD here = startPose();
  const PlanResult hold = planToConfiguration(m, open, here, here);
  ASSERT_TRUE(hold.ok);
  EXPECT_LT(hold.planning_time, 0.05);
  EXPECT_EQ(hold.reference.position(0.05), here.head<5>());
}

TEST(Planner, AStartOrGoalExactlyOnALimitIsNotAViolationByRounding) {
  // Seen in the service: the crane standing at (5.5, 0, 2.0) (IK puts the telescope near
  // its end stop) asked for (4.0, 2.5, 1.5); the basis reproduced a joint exactly on its
  // (widened) limit 1e-17 beyond it, every candidate carried a joint-limit penalty of
  // about 1e-33, and the planner reported no collision-free path in open space.
  const crane::CraneModel& m = defaultCrane();
  const SnapshotDistance open(perception::sceneSnapshot({}, defaultGrid(), 3.0, 0));
  crane::JointVectorD start;
  start << -0.0002, 0.7991, -1.5241, 0.0197, -0.0004, 0.0, 0.0;
  const PlanResult r = planToPose(m, open, start, {4.0, 2.5, 1.5, 0.0});
  EXPECT_TRUE(r.ok) << r.message;
}

TEST(OmplBaseline, FindsAPathAroundTheSameObstacleWithinTheSameLimits) {
  const crane::CraneModel& m = defaultCrane();
  perception::Scene scene;
  scene.boxes.push_back({{5.0, 1.8, 2.0}, {0.8, 1.2, 4.0}, 0.3, 0.0});
  const SnapshotDistance field(perception::sceneSnapshot(scene, defaultGrid(), 3.0, 0));
  crane::JointVectorD goal = startPose();
  goal[crane::kSlew] = 0.9;
  const PlanResult r = planWithOmpl(m, field, startPose(), goal);
  ASSERT_TRUE(r.ok) << r.message;
  expectWithinLimits(m, r.reference);
  EXPECT_GE(r.min_clearance, 0.0);
}

}  // namespace
}  // namespace craneassist::planning
