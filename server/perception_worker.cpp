#include "server/perception_worker.hpp"

#include <algorithm>
#include <chrono>

#include "perception/stopwatch.hpp"
#include "protocol/messages.hpp"
#include "server/clock.hpp"
#include "server/log.hpp"
#include "server/realtime.hpp"

namespace craneassist::server {
namespace {
constexpr double kSlowStepFrames = 3;  // a step longer than this many frame periods is logged
}  // namespace

PerceptionWorker::PerceptionWorker(Backend& backend, const perception::PerceptionConfig& config, double map_preview_hz,
                                   std::size_t map_voxels_max)
    : backend_(backend), pipeline_(backend.model(), config), map_period_(1.0 / map_preview_hz),
      map_voxels_max_(map_voxels_max) {}

PerceptionWorker::~PerceptionWorker() { stop(); }

void PerceptionWorker::start() {
  if (running_.exchange(true)) return;
  thread_ = std::thread([this] { loop(); });
  server::setRealtimePriority(thread_, realtime_priority_, "perception");
}

void PerceptionWorker::stop() {
  if (!running_.exchange(false)) return;
  thread_.join();
}

PerceptionStats PerceptionWorker::stats() const {
  std::lock_guard lock(stats_mutex_);
  return stats_;
}

void PerceptionWorker::loop() {
  while (running_.load()) {
    std::optional<std::vector<perception::PointCloud>> scans = backend_.nextScans(0.2);
    if (!scans || scans->empty()) continue;
    double stamp = 0;
    for (const perception::PointCloud& cloud : *scans) stamp = std::max(stamp, cloud.stamp);
    // The self-filter places the crane where the joints were read; at 500 Hz feedback the
    // reading is at most a few ms from the scan.
    const JointFeedback fb = backend_.joints();
    if (!jointsUsable(fb)) {
      std::lock_guard lock(stats_mutex_);
      ++stats_.skipped_untrusted_joints;
      continue;
    }
    const auto start = std::chrono::steady_clock::now();
    const perception::PerceptionStepStats step = pipeline_.process(*scans, fb.q);
    const double ms = perception::msSince(start);
    const double published = serviceTime();
    if (scan_tap_) scan_tap_(*scans);
    // Frames are skipped while a step runs; one that takes several frame periods ages the
    // map towards map_stale, so it is worth a line.
    if (ms > kSlowStepFrames * 1000.0 * pipeline_.config().lidar_frame_period) {
      log::write(log::kWarning, "perception",
                 "slow step: %.0f ms (insert %.0f, fields %.0f, of which unobserved %.0f; %d and %d cells changed)", ms,
                 step.insert_ms, step.edf_ms, step.unobserved_ms, step.changes, step.unobserved_changes);
    }
    if (map_radius_.load() > 0 && stamp - last_map_ >= map_period_ - 1e-6) {
      last_map_ = stamp;
      buildMap(stamp);
    }
    std::lock_guard lock(stats_mutex_);
    ++stats_.scans;
    if (step_ms_.size() >= window_) step_ms_.erase(step_ms_.begin());
    step_ms_.push_back(ms);
    stats_.step_ms_p50 = perception::percentile(step_ms_, 0.5);
    stats_.step_ms_max = perception::percentile(step_ms_, 1.0);
    bool live = false;
    for (const perception::PointCloud& cloud : *scans) {
      if (cloud.received_at <= 0) continue;
      live = true;
      if (delivery_ms_.size() >= window_) delivery_ms_.erase(delivery_ms_.begin());
      delivery_ms_.push_back(1e3 * (published - cloud.received_at));
      ++stats_.delivered;
    }
    if (live) {
      stats_.delivery_ms_p50 = perception::percentile(delivery_ms_, 0.5);
      stats_.delivery_ms_p95 = perception::percentile(delivery_ms_, 0.95);
      stats_.delivery_ms_max = perception::percentile(delivery_ms_, 1.0);
    }
  }
}

void PerceptionWorker::guardJoints(const assist::JointCheckConfig& config, std::function<bool()> loop_trusts) {
  joint_gate_.emplace(backend_.model(), config);
  loop_trusts_ = std::move(loop_trusts);
}

bool PerceptionWorker::jointsUsable(const JointFeedback& fb) {
  // Before any reading the backend's resting pose stands in, as it always has (the
  // simulated crane's start, the replay's zeros): a replay without joint feedback still maps.
  if (fb.stamp < 0) return true;
  if (!joint_gate_) return fb.q.allFinite();
  std::string why;
  if (joint_gate_->admit(fb.stamp, fb.q, fb.sway_measured, !loop_trusts_ || loop_trusts_(), &why)) return true;
  if (!why.empty()) log::write(log::kWarning, "perception", "step skipped: %s", why.c_str());
  return false;
}

void PerceptionWorker::buildMap(double stamp) {
  // Occupied cells of the field within the radius, the ground layer left out (the display
  // draws the ground plane itself).
  const perception::GridSpec& g = pipeline_.grid();
  const perception::DistanceField& field = pipeline_.field();
  const double radius = map_radius_.load();
  const double ground_top = backend_.groundZ() + 1.5 * g.resolution;
  protocol::MapVoxels m;
  const auto snapshot = pipeline_.snapshot();
  m.version = snapshot ? snapshot->version() : 0;
  m.stamp = stamp;
  m.resolution = g.resolution;
  for (int z = 0; z < g.size.z() && !m.truncated; ++z) {
    const double cz = g.min_corner.z() + (z + 0.5) * g.resolution;
    if (cz < ground_top) continue;
    for (int y = 0; y < g.size.y() && !m.truncated; ++y) {
      const double cy = g.min_corner.y() + (y + 0.5) * g.resolution;
      for (int x = 0; x < g.size.x(); ++x) {
        if (!field.occupied(g.index(x, y, z))) continue;
        const double cx = g.min_corner.x() + (x + 0.5) * g.resolution;
        if (cx * cx + cy * cy > radius * radius) continue;
        if (m.centres.size() >= map_voxels_max_) {
          m.truncated = true;
          break;
        }
        m.centres.push_back({static_cast<float>(cx), static_cast<float>(cy), static_cast<float>(cz)});
      }
    }
  }
  map_.store(std::make_shared<const MapMessage>(
      MapMessage{++map_seq_, std::make_shared<const std::string>(protocol::mapJson(m))}));
}

}  // namespace craneassist::server
