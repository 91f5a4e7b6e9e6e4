// The global planner on its own thread: the control loop hands over a plan request and
// never waits; the worker plans on the latest distance field and leaves the answer (with
// the plan as skeleton points for the previews) for the control loop to pick up.
// A newer request replaces one not yet started and cancels one running (it ends within
// one candidate's evaluation, PlannerOptions::cancel); `cancel()` ends a running plan that
// nobody waits for any more (a stop, a mode change). A cancelled plan delivers no answer;
// an answer for an old request that finished is still delivered and the navigator ignores
// it (it matches answers to requests by id).
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>

#include "control/assist/navigator.hpp"
#include "perception/distance_field_snapshot.hpp"
#include "planning/vpsto_planner.hpp"
#include "protocol/messages.hpp"

namespace craneassist::server {

struct PlannedAnswer {
  assist::PlanAnswer answer;
  std::shared_ptr<const protocol::Reference> preview;  // ok answers only
  double planning_ms = 0;
};

using FieldSource = std::function<std::shared_ptr<const perception::DistanceFieldSnapshot>()>;

// A point for the previews, rounded to the millimetre (drawing needs no more, and the
// shortest decimal of a rounded value is a third of the bytes on the wire).
protocol::Point previewPoint(const Eigen::Vector3d& p);

// Skeleton points (welcome's skeleton_points: boom pivot, arm pivot, telescope tip,
// grapple centre) at q.
std::vector<protocol::Point> skeletonPoints(const crane::CraneModel& model, const crane::JointVectorD& q);
// The plan as frames every `step` seconds, the gripper hanging at rest.
protocol::Reference referencePreview(const crane::CraneModel& model, const planning::CubicSpline& plan,
                                     std::uint64_t plan_id, const crane::GripperPose& goal, double step = 0.1);

class PlannerWorker {
 public:
  // `nice`: the thread's nice value (0 = as the process).
  PlannerWorker(const crane::CraneModel& model, const planning::PlannerOptions& options, FieldSource field,
                int nice = 0);
  ~PlannerWorker();
  void start();
  void stop();

  void request(const assist::PlanRequest& request);  // any thread, never blocks for long
  std::optional<PlannedAnswer> take();              // any thread, non-blocking
  // Ends the running plan, if any, and drops one not yet started; any thread, non-blocking.
  void cancel();
  // Before start(): called on the planner thread as each plan begins, inside the planner's
  // exception guard (the simulated backend's planner_throws fault throws from it).
  void setFaultHook(std::function<void()> hook) { fault_hook_ = std::move(hook); }

  struct Stats {
    std::uint64_t plans = 0;          // finished with an answer
    std::uint64_t cancelled = 0;      // ended by a cancellation
    double cancel_ms_last = 0;        // from the cancellation to the planner thread free again
    double cancel_ms_max = 0;
    std::uint64_t failures = 0;       // plans that threw: answered planner_failure
  };
  Stats stats() const;

 private:
  void loop();

  const crane::CraneModel& model_;
  planning::PlannerOptions options_;
  FieldSource field_;
  int nice_;
  std::function<void()> fault_hook_;
  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::optional<assist::PlanRequest> pending_;
  std::optional<PlannedAnswer> done_;
  bool running_ = false;
  bool busy_ = false;                                // a plan runs
  std::atomic<bool> cancel_{false};                  // raised for the running plan
  std::chrono::steady_clock::time_point cancel_at_;  // when it was raised
  Stats stats_;
  std::thread thread_;
};

}  // namespace craneassist::server
