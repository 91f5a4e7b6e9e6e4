// The crane backend's live point clouds: one Livox driver per configured mount (server/lidar),
// each frame put into the world with the crane's pose at every point's time (deskew, from
// the joint readings the CAN side records), queued for the perception worker.
//
// The drivers are IoAttachments: the service runs them on a LiDAR I/O thread of their own.
// A frame whose time the joint readings do not cover (stale or missing feedback) is dropped
// and counted, never placed at a guessed pose. At most `queue_max` clouds wait; beyond, the
// oldest goes (counted): perception always gets the newest.
#pragma once

#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "control/assist/lidar_stamp.hpp"
#include "control/crane/parameters.hpp"
#include "perception/point_cloud.hpp"
#include "server/io_attachment.hpp"
#include "server/lidar_health.hpp"
#include "server/lidar/deskew.hpp"
#include "server/lidar/livox2_driver.hpp"
#include "server/lidar/livox_driver.hpp"

namespace craneassist::server {

// One live LiDAR: its mount, and its driver's settings by the mount's model (the Avia speaks
// the Livox SDK 1 protocol, the Mid-360 SDK 2).
struct LidarSource {
  crane::SensorMount mount;
  lidar::LivoxSettings driver;    // an Avia's
  lidar::Livox2Settings driver2;  // a Mid-360's
};

class LidarScans {
 public:
  LidarScans(const crane::CraneModel& model, std::vector<LidarSource> sources, const lidar::JointHistory& joints,
             double no_return_range);
  ~LidarScans();

  std::vector<IoAttachment*> attachments();
  // Every cloud queued, after waiting at most timeout_s for the first; nullopt if none came.
  std::optional<std::vector<perception::PointCloud>> next(double timeout_s);
  // "column_avia_left: sampling 192.168.1.3 (...), 0 lost; ..." for health.
  std::string health() const;

  // Each sensor's last cloud (serviceTime() when it was queued; -1: none yet).
  std::vector<assist::LidarStamp> stamps() const;
  // Each sensor's link: its driver's state and counters, its last cloud.
  std::vector<LidarHealth> links() const;

  struct Counters {
    std::uint64_t clouds = 0, without_joints = 0, dropped_old = 0;
  };
  Counters counters() const;

 private:
  void deliver(std::size_t source, lidar::LidarFrame&& frame);

  crane::CraneModel model_;
  std::vector<LidarSource> sources_;
  const lidar::JointHistory& joints_;
  lidar::DeskewSettings deskew_;
  std::vector<std::unique_ptr<lidar::LidarLink>> drivers_;
  mutable std::mutex mutex_;
  std::condition_variable ready_;
  std::deque<perception::PointCloud> queue_;
  std::size_t queue_max_;
  Counters counters_;
  std::vector<double> last_cloud_;  // per source
};

}  // namespace craneassist::server
