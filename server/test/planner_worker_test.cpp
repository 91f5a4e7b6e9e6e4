// The planner thread: a cancellation or a newer request ends a running plan, a cancelled
// plan delivers no answer, and the next request is planned at once.
#include <gtest/gtest.h>

#include <chrono>
#include <thread>

#include "control/crane/test/test_model.hpp"
#include "perception/scene_raster.hpp"
#include "server/planner_worker.hpp"

namespace craneassist::server {
namespace {

using Clock = std::chrono::steady_clock;

assist::PlanRequest requestTo(std::uint64_t id, const crane::GripperPose& goal) {
  assist::PlanRequest r;
  r.id = id;
  r.start << 0.0, 0.6, -1.6, 0.5, 0.0, 0.0, 0.0;
  r.goal = goal;
  return r;
}

std::optional<PlannedAnswer> waitForAnswer(PlannerWorker& w, double seconds) {
  const auto until = Clock::now() + std::chrono::duration<double>(seconds);
  while (Clock::now() < until) {
    if (std::optional<PlannedAnswer> a = w.take()) return a;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return std::nullopt;
}

class Worker : public ::testing::Test {
 protected:
  Worker()
      : field_(perception::sceneSnapshot({}, perception::GridSpec::around({-10, -10, -0.5}, {10, 10, 7.5}, 0.1), 3.0, 0)) {}
  std::shared_ptr<const perception::DistanceFieldSnapshot> field_;
};

TEST_F(Worker, ACancelEndsTheRunningPlanWithoutAnAnswer) {
  PlannerWorker w(crane::test::defaultCrane(), planning::budgetBoundSearch(30.0), [&] { return field_; });
  w.start();
  w.request(requestTo(1, {5.0, 3.0, 1.5, 0.0}));
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  w.cancel();
  // Ended long before the 30 s budget (bench plan measures how soon), and no answer.
  const auto until = Clock::now() + std::chrono::seconds(2);
  while (w.stats().cancelled == 0 && Clock::now() < until) std::this_thread::sleep_for(std::chrono::milliseconds(2));
  const PlannerWorker::Stats s = w.stats();
  EXPECT_EQ(s.cancelled, 1u);
  EXPECT_EQ(s.plans, 0u);
  EXPECT_GT(s.cancel_ms_last, 0.0);
  EXPECT_FALSE(w.take());
  w.stop();
}

TEST_F(Worker, ANewerRequestCancelsTheRunningOneAndIsAnswered) {
  planning::PlannerOptions o = planning::budgetBoundSearch(30.0);
  PlannerWorker w(crane::test::defaultCrane(), o, [&] { return field_; });
  w.start();
  w.request(requestTo(1, {5.0, 3.0, 1.5, 0.0}));
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  // Out of reach: answered at once with goal_unreachable, whatever the budget.
  w.request(requestTo(2, {13.0, 0.0, 1.5, 0.0}));
  const std::optional<PlannedAnswer> a = waitForAnswer(w, 2.0);
  ASSERT_TRUE(a);
  EXPECT_EQ(a->answer.id, 2u);
  EXPECT_FALSE(a->answer.ok);
  EXPECT_EQ(a->answer.error_code, assist::StopCode::kGoalUnreachable);
  EXPECT_EQ(w.stats().cancelled, 1u);
  w.stop();
}

TEST_F(Worker, ACancelWithNothingRunningCancelsNothingLater) {
  planning::PlannerOptions o;  // the shipped budget
  PlannerWorker w(crane::test::defaultCrane(), o, [&] { return field_; });
  w.start();
  w.cancel();
  w.request(requestTo(3, {5.0, 3.0, 1.5, 0.0}));
  const std::optional<PlannedAnswer> a = waitForAnswer(w, 5.0);
  ASSERT_TRUE(a);
  EXPECT_EQ(a->answer.id, 3u);
  EXPECT_TRUE(a->answer.ok) << a->answer.error_message;
  EXPECT_EQ(w.stats().cancelled, 0u);
  w.stop();
}

}  // namespace
}  // namespace craneassist::server
