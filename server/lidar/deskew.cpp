#include "server/lidar/deskew.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

#include "control/crane/kinematics.hpp"

namespace craneassist::lidar {

void JointHistory::add(double stamp, const crane::JointVectorD& q) {
  std::lock_guard lock(mutex_);
  if (!samples_.empty() && stamp <= samples_.back().first) return;
  samples_.emplace_back(stamp, q);
  while (samples_.size() > 2 && samples_.front().first < stamp - keep_s_) samples_.pop_front();
}

std::optional<crane::JointVectorD> JointHistory::at(double t, double hold_s) const {
  std::lock_guard lock(mutex_);
  if (samples_.empty() || t < samples_.front().first || t > samples_.back().first + hold_s) return std::nullopt;
  if (t >= samples_.back().first) return samples_.back().second;
  const auto it = std::upper_bound(samples_.begin(), samples_.end(), t,
                                   [](double v, const auto& s) { return v < s.first; });
  const auto& [t1, q1] = *it;
  const auto& [t0, q0] = *(it - 1);
  const double w = (t - t0) / (t1 - t0);
  return crane::JointVectorD(q0 + w * (q1 - q0));
}

Eigen::Isometry3d sensorPose(const crane::CraneModel& model, const crane::SensorMount& mount,
                             const crane::JointVectorD& q) {
  const crane::BodyFrames<double> f = crane::bodyFrames(model, q);
  const Eigen::Matrix3d mount_rotation = crane::rotationZ(mount.rpy.z()) * crane::rotationY(mount.rpy.y()) *
                                         crane::rotationX(mount.rpy.x());
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.linear() = f.rotation[mount.body] * mount_rotation;
  pose.translation() = crane::pointInWorld(f, mount.body, mount.position);
  return pose;
}

std::optional<perception::PointCloud> toWorld(const LidarFrame& frame, const crane::CraneModel& model,
                                              const crane::SensorMount& mount, const JointHistory& joints,
                                              const DeskewSettings& settings, double frame_period_s) {
  const int n = settings.deskew ? std::max(2, settings.pose_samples) : 1;
  std::vector<Eigen::Vector3d> position(n);
  std::vector<Eigen::Quaterniond> rotation(n);
  for (int k = 0; k < n; ++k) {
    const double t = frame.service_t0 + (n == 1 ? 0.0 : frame_period_s * k / (n - 1));
    const std::optional<crane::JointVectorD> q = joints.at(t);
    if (!q) return std::nullopt;
    const Eigen::Isometry3d pose = sensorPose(model, mount, *q);
    position[k] = pose.translation();
    rotation[k] = Eigen::Quaterniond(pose.linear());
  }
  const auto poseAt = [&](float dt, Eigen::Matrix3d& R, Eigen::Vector3d& p) {
    if (n == 1) {
      R = rotation[0].toRotationMatrix();
      p = position[0];
      return;
    }
    const double u = std::clamp(static_cast<double>(dt) / frame_period_s, 0.0, 1.0) * (n - 1);
    const int k = std::min(static_cast<int>(u), n - 2);
    const double w = u - k;
    R = rotation[k].slerp(w, rotation[k + 1]).toRotationMatrix();
    p = (1 - w) * position[k] + w * position[k + 1];
  };
  perception::PointCloud cloud;
  cloud.stamp = frame.service_t0;
  cloud.received_at = frame.closed_at;
  cloud.origin = position[0];
  cloud.points.reserve(frame.points.size());
  Eigen::Matrix3d R;
  Eigen::Vector3d p;
  for (std::size_t i = 0; i < frame.points.size(); ++i) {
    poseAt(frame.point_dt[i], R, p);
    cloud.points.push_back((R * frame.points[i].cast<double>() + p).cast<float>());
  }
  if (settings.no_return_range <= 0) return cloud;  // no-returns dropped, as perception.json says
  cloud.free_ends.reserve(frame.no_returns.size());
  for (std::size_t i = 0; i < frame.no_returns.size(); ++i) {
    poseAt(frame.no_return_dt[i], R, p);
    cloud.free_ends.push_back((R * (settings.no_return_range * frame.no_returns[i].cast<double>()) + p).cast<float>());
  }
  return cloud;
}

}  // namespace craneassist::lidar
