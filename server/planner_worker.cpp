#include "server/planner_worker.hpp"

#include <sys/resource.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "control/crane/dynamics.hpp"
#include "control/crane/kinematics.hpp"
#include "perception/stopwatch.hpp"
#include "planning/collision_checker.hpp"
#include "server/log.hpp"

namespace craneassist::server {

using namespace craneassist::crane;

protocol::Point previewPoint(const Eigen::Vector3d& p) {
  return {std::round(p.x() * 1e3) / 1e3, std::round(p.y() * 1e3) / 1e3, std::round(p.z() * 1e3) / 1e3};
}

std::vector<protocol::Point> skeletonPoints(const CraneModel& model, const JointVectorD& q) {
  const BodyFrames<double> f = bodyFrames(model, q);
  const Eigen::Vector3d grapple = pointInWorld(f, kGripperBody, model.tcp);
  std::vector<protocol::Point> out;
  for (const Eigen::Vector3d& p : {f.position[kBoomBody], f.position[kArmBody], f.position[kTelescopeBody], grapple}) {
    out.push_back(previewPoint(p));
  }
  return out;
}

protocol::Reference referencePreview(const CraneModel& model, const planning::CubicSpline& plan, std::uint64_t plan_id,
                                     const GripperPose& goal, double step) {
  protocol::Reference r;
  r.plan_id = plan_id;
  r.duration = plan.duration();
  r.goal = {goal.x, goal.y, goal.z, goal.yaw};
  const int n = std::max(1, static_cast<int>(std::ceil(plan.duration() / step)));
  for (int k = 0; k <= n; ++k) {
    const double t = std::round(std::min(k * step, plan.duration()) * 1e3) / 1e3;
    JointVectorD q;
    q.head<kActuated>() = plan.evaluate(t).position;
    q.tail<kPassive>() = passiveEquilibrium(model, q.head<kActuated>());
    r.frames.push_back({t, skeletonPoints(model, q)});
  }
  return r;
}

PlannerWorker::PlannerWorker(const CraneModel& model, const planning::PlannerOptions& options, FieldSource field,
                             int nice)
    : model_(model), options_(options), field_(std::move(field)), nice_(nice) {}

PlannerWorker::~PlannerWorker() { stop(); }

void PlannerWorker::start() {
  std::lock_guard lock(mutex_);
  if (running_) return;
  running_ = true;
  thread_ = std::thread([this] { loop(); });
}

void PlannerWorker::stop() {
  {
    std::lock_guard lock(mutex_);
    if (!running_) return;
    running_ = false;
  }
  wake_.notify_all();
  thread_.join();
}

void PlannerWorker::request(const assist::PlanRequest& request) {
  {
    std::lock_guard lock(mutex_);
    pending_ = request;
    if (busy_ && !cancel_.load()) {
      cancel_at_ = std::chrono::steady_clock::now();
      cancel_.store(true);
    }
  }
  wake_.notify_one();
}

void PlannerWorker::cancel() {
  std::lock_guard lock(mutex_);
  pending_.reset();
  if (busy_ && !cancel_.load()) {
    cancel_at_ = std::chrono::steady_clock::now();
    cancel_.store(true);
  }
}

PlannerWorker::Stats PlannerWorker::stats() const {
  std::lock_guard lock(mutex_);
  return stats_;
}

std::optional<PlannedAnswer> PlannerWorker::take() {
  std::lock_guard lock(mutex_);
  std::optional<PlannedAnswer> out = std::move(done_);
  done_.reset();
  return out;
}

void PlannerWorker::loop() {
  // Linux applies nice values per thread (PRIO_PROCESS with the thread's id).
  if (nice_ != 0 && setpriority(PRIO_PROCESS, static_cast<id_t>(gettid()), nice_) != 0) {
    log::write(log::kWarning, "planner", "nice %d refused: %s", nice_, std::strerror(errno));
  }
  std::unique_lock lock(mutex_);
  for (;;) {
    wake_.wait(lock, [&] { return pending_.has_value() || !running_; });
    if (!running_) return;
    const assist::PlanRequest request = *pending_;
    pending_.reset();
    busy_ = true;
    cancel_.store(false);
    lock.unlock();

    const auto start = std::chrono::steady_clock::now();
    PlannedAnswer out;
    out.answer.id = request.id;
    const auto field = field_();
    if (!field) {
      out.answer.ok = false;
      out.answer.error_code = assist::StopCode::kMapStale;
      out.answer.error_message = "No distance field yet.";
    } else {
      planning::PlannerOptions options = options_;
      options.cancel = &cancel_;
      // A planner that throws (a bug, an allocation that fails) must not end the process:
      // the answer is planner_failure and the thread takes the next request.
      planning::PlanResult r;
      bool threw = false;
      try {
        if (fault_hook_) fault_hook_();
        r = planning::planObserved(model_, field, request.start, request.goal, options);
      } catch (const std::exception& e) {
        threw = true;
        out.answer.ok = false;
        out.answer.error_code = assist::StopCode::kPlannerFailure;
        out.answer.error_message = std::string("(").append(e.what()).append(")");
        log::write(log::kError, "planner", "plan %llu threw: %s", static_cast<unsigned long long>(request.id), e.what());
      }
      if (!threw && r.error == planning::PlanError::kCancelled) {
        lock.lock();
        busy_ = false;
        const double ms = perception::msSince(cancel_at_);
        ++stats_.cancelled;
        stats_.cancel_ms_last = ms;
        stats_.cancel_ms_max = std::max(stats_.cancel_ms_max, ms);
        log::write(log::kInfo, "planner", "plan %llu cancelled (ended %.1f ms after the cancellation)",
                   static_cast<unsigned long long>(request.id), ms);
        continue;
      }
      if (!threw) {
        out.answer.ok = r.ok;
        out.answer.provisional = r.provisional;
        if (!r.ok) out.answer.error_code = assist::stopCodeOf(r.error);
        out.answer.error_message = r.message;
        if (r.error == planning::PlanError::kNoCollisionFreePath) out.answer.goal_joints = r.goal;
        if (r.ok) {
          auto spline = std::make_shared<planning::CubicSpline>(r.reference);
          out.answer.reference = spline;
          out.preview = std::make_shared<protocol::Reference>(referencePreview(model_, *spline, request.id, request.goal));
        }
      }
    }
    out.planning_ms = perception::msSince(start);
    if (!out.answer.ok) {
      const auto& q = request.start;
      log::write(log::kInfo, "planner", "failed plan from q = [%.4f %.4f %.4f %.4f %.4f %.4f %.4f] to (%.2f, %.2f, %.2f, %.2f)",
                 q[0], q[1], q[2], q[3], q[4], q[5], q[6], request.goal.x, request.goal.y, request.goal.z,
                 request.goal.yaw);
    }
    log::write(log::kInfo, "planner", "plan %llu%s: %s in %.0f ms%s%s", static_cast<unsigned long long>(request.id),
               request.replan ? " (re-plan)" : "", out.answer.ok ? "ok" : assist::toString(out.answer.error_code),
               out.planning_ms, out.answer.ok ? "" : ": ", out.answer.ok ? "" : out.answer.error_message.c_str());
    lock.lock();
    busy_ = false;
    ++stats_.plans;
    if (out.answer.error_code == assist::StopCode::kPlannerFailure && !out.answer.ok) ++stats_.failures;
    done_ = std::move(out);
  }
}

}  // namespace craneassist::server
