#include "server/lidar_scans.hpp"

#include <chrono>

#include "server/clock.hpp"
#include "server/log.hpp"

namespace craneassist::server {

LidarScans::LidarScans(const crane::CraneModel& model, std::vector<LidarSource> sources, const lidar::JointHistory& joints,
                       double no_return_range)
    : model_(model), sources_(std::move(sources)), joints_(joints), queue_max_(4 * std::max<std::size_t>(1, sources_.size())) {
  deskew_.no_return_range = no_return_range;
  last_cloud_.assign(sources_.size(), -1.0);
  for (std::size_t i = 0; i < sources_.size(); ++i) {
    auto sink = [this, i](lidar::LidarFrame&& f) { deliver(i, std::move(f)); };
    if (sources_[i].mount.model == crane::LidarModel::kMid360) {
      drivers_.push_back(std::make_unique<lidar::Livox2Driver>(sources_[i].driver2, std::move(sink)));
    } else {
      drivers_.push_back(std::make_unique<lidar::LivoxDriver>(sources_[i].driver, std::move(sink)));
    }
  }
}

LidarScans::~LidarScans() = default;

std::vector<IoAttachment*> LidarScans::attachments() {
  std::vector<IoAttachment*> out;
  for (auto& d : drivers_) out.push_back(d.get());
  return out;
}

void LidarScans::deliver(std::size_t source, lidar::LidarFrame&& frame) {
  const LidarSource& s = sources_[source];
  std::optional<perception::PointCloud> cloud =
      lidar::toWorld(frame, model_, s.mount, joints_, deskew_,
                     s.mount.model == crane::LidarModel::kMid360 ? s.driver2.frame_period_s : s.driver.frame_period_s);
  std::lock_guard lock(mutex_);
  if (!cloud) {
    if (counters_.without_joints++ == 0) {
      log::write(log::kWarning, "lidar", "%s: a frame without joint readings around its time is dropped (and every such frame after it)",
                 s.mount.name.c_str());
    }
    return;
  }
  if (queue_.size() >= queue_max_) {
    queue_.pop_front();
    ++counters_.dropped_old;
  }
  queue_.push_back(std::move(*cloud));
  ++counters_.clouds;
  last_cloud_[source] = serviceTime();
  ready_.notify_one();
}

std::optional<std::vector<perception::PointCloud>> LidarScans::next(double timeout_s) {
  std::unique_lock lock(mutex_);
  if (!ready_.wait_for(lock, std::chrono::duration<double>(timeout_s), [this] { return !queue_.empty(); })) return std::nullopt;
  std::vector<perception::PointCloud> out(std::make_move_iterator(queue_.begin()), std::make_move_iterator(queue_.end()));
  queue_.clear();
  return out;
}

std::string LidarScans::health() const {
  std::string out;
  for (std::size_t i = 0; i < drivers_.size(); ++i) {
    const lidar::LivoxStats st = drivers_[i]->stats();
    out += (i ? "; " : "") + sources_[i].mount.name + ": " + lidar::toString(st.state);
    if (!st.device.empty()) out += " " + st.device;
    out += ", " + std::to_string(st.lost) + " lost, " + std::to_string(st.corrupt + st.unknown_type) + " corrupt, " +
           std::to_string(st.foreign) + " foreign";
    if (!st.device_status.empty()) out += ", device: " + st.device_status;
  }
  const Counters c = counters();
  if (c.without_joints) out += "; " + std::to_string(c.without_joints) + " frames without joint readings";
  return out;
}

std::vector<assist::LidarStamp> LidarScans::stamps() const {
  std::lock_guard lock(mutex_);
  std::vector<assist::LidarStamp> out;
  for (std::size_t i = 0; i < sources_.size(); ++i) out.push_back({sources_[i].mount.name, last_cloud_[i]});
  return out;
}

std::vector<LidarHealth> LidarScans::links() const {
  std::vector<LidarHealth> out;
  for (std::size_t i = 0; i < drivers_.size(); ++i) {
    const lidar::LivoxStats st = drivers_[i]->stats();
    LidarHealth h;
    h.name = sources_[i].mount.name;
    h.state = lidar::toString(st.state);
    h.packets = st.packets;
    h.lost = st.lost;
    h.corrupt = st.corrupt + st.unknown_type + st.control_corrupt;
    h.foreign = st.foreign;
    h.reordered = st.reordered;
    h.device_status = st.device_status;
    out.push_back(std::move(h));
  }
  std::lock_guard lock(mutex_);
  for (std::size_t i = 0; i < out.size(); ++i) out[i].last_cloud = last_cloud_[i];
  return out;
}

LidarScans::Counters LidarScans::counters() const {
  std::lock_guard lock(mutex_);
  return counters_;
}

}  // namespace craneassist::server
