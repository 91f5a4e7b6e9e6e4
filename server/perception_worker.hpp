// The perception thread: each scan from the backend goes through the pipeline
// (self-filter, OctoMap, incremental distance field) and is published as a snapshot for
// the control loop and the planner. It also builds the occupied-voxel preview for the
// `map` stream, at most map_preview_hz and only while someone subscribes.
#pragma once

#include <algorithm>
#include <atomic>
#include <functional>
#include <memory>
#include <optional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "control/assist/joint_check.hpp"
#include "perception/perception_config.hpp"
#include "perception/perception_pipeline.hpp"
#include "server/backend.hpp"
#include "perception/shared_slot.hpp"

namespace craneassist::server {

struct PerceptionStats {
  std::uint64_t scans = 0;
  double step_ms_p50 = 0, step_ms_max = 0;  // over the last 100 scans
  // Live sensors only: from a frame's last packet to the published snapshot that holds it
  // (queueing behind a running step included), over the last 100 such frames; 0 = none.
  // (100: setStatsWindow.)
  std::uint64_t skipped_untrusted_joints = 0;  // steps skipped: no plausible joint reading (guardJoints)
  std::uint64_t delivered = 0;
  double delivery_ms_p50 = 0, delivery_ms_p95 = 0, delivery_ms_max = 0;
};

// One `map` message, numbered: each build gets the next `seq` (from 1), so a reader tells
// a new map from the one it sent by number, never by address.
struct MapMessage {
  std::uint64_t seq = 0;
  std::shared_ptr<const std::string> text;  // JSON
};

class PerceptionWorker {
 public:
  PerceptionWorker(Backend& backend, const perception::PerceptionConfig& config, double map_preview_hz,
                   std::size_t map_voxels_max);
  ~PerceptionWorker();
  // SCHED_FIFO priority of the thread (0: normal), taken at start().
  void setRealtimePriority(int priority) { realtime_priority_ = priority; }
  // How many of the latest steps and deliveries the statistics span (100), before start().
  void setStatsWindow(std::size_t n) { window_ = std::max<std::size_t>(n, 1); }
  // Before start(): the joint reading a step places the crane at (self-filter, and the
  // sweep that makes the crane's volume known free) must be plausible on its own
  // (assist::JointCheck::assess: finite, in range, no jump from the last one used) and
  // trusted by the control loop (`loop_trusts`: no joint_feedback_invalid latched). A
  // step without such a reading is skipped and counted: the map ages rather than sweep
  // the crane's volume where the crane is not.
  void guardJoints(const assist::JointCheckConfig& config, std::function<bool()> loop_trusts);
  // Before start(): shown every step's clouds once they are in the map (a recording takes
  // them at its own rate); runs on the perception thread, so it must be quick.
  void setScanTap(std::function<void(const std::vector<perception::PointCloud>&)> tap) { scan_tap_ = std::move(tap); }
  void start();
  void stop();

  std::shared_ptr<const perception::DistanceFieldSnapshot> field() const { return pipeline_.snapshot(); }
  // The latest `map` message; null before the first.
  std::shared_ptr<const MapMessage> mapMessage() const { return map_.load(); }
  // Horizontal radius around the column the map preview covers; 0 stops building it.
  void wantMap(double radius) { map_radius_.store(radius); }
  PerceptionStats stats() const;

 private:
  void loop();
  void buildMap(double stamp);
  bool jointsUsable(const JointFeedback& fb);  // the perception thread's

  Backend& backend_;
  perception::PerceptionPipeline pipeline_;
  double map_period_;
  std::size_t map_voxels_max_;
  std::atomic<double> map_radius_{0};
  perception::SharedSlot<MapMessage> map_;
  std::uint64_t map_seq_ = 0;  // the perception thread's
  double last_map_ = -1e9;
  int realtime_priority_ = 0;
  std::optional<assist::PerceptionJointGate> joint_gate_;  // the perception thread's (guardJoints)
  std::function<bool()> loop_trusts_;
  std::function<void(const std::vector<perception::PointCloud>&)> scan_tap_;
  std::atomic<bool> running_{false};
  std::thread thread_;
  mutable std::mutex stats_mutex_;
  PerceptionStats stats_;
  std::vector<double> step_ms_;
  std::vector<double> delivery_ms_;
  std::size_t window_ = 100;
};

}  // namespace craneassist::server
