// The global planner on its own thread: the control loop hands over a plan request and
// never waits; the worker plans on the latest distance field and leaves the answer (with
// the plan as skeleton points for the previews) for the control loop to pick up.
// A newer request replaces one not yet started; an answer for an old request is still
// delivered and the navigator ignores it (it matches answers to requests by id).
#pragma once

#include <condition_variable>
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

 private:
  void loop();

  const crane::CraneModel& model_;
  planning::PlannerOptions options_;
  FieldSource field_;
  int nice_;
  std::mutex mutex_;
  std::condition_variable wake_;
  std::optional<assist::PlanRequest> pending_;
  std::optional<PlannedAnswer> done_;
  bool running_ = false;
  std::thread thread_;
};

}  // namespace craneassist::server
