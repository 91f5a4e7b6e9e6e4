#include "server/lidar/simulated_firings.hpp"

namespace craneassist::lidar {

SimulatedFirings::SimulatedFirings(const crane::CraneModel& model, const perception::LidarMount& mount,
                                   perception::LidarConfig config, perception::Scene scene, JointsAt joints)
    : SimulatedFirings(model, mount, std::move(config),
                       [fixed = std::make_shared<const perception::Scene>(std::move(scene))] { return fixed; },
                       std::move(joints)) {}

SimulatedFirings::SimulatedFirings(const crane::CraneModel& model, const perception::LidarMount& mount,
                                   perception::LidarConfig config, SceneSource scene, JointsAt joints)
    : model_(model), config_(std::move(config)), scene_(std::move(scene)), joints_(std::move(joints)) {
  config_.points_per_frame = 96;
  lidar_ = std::make_unique<perception::SimulatedLidar>(model_, mount, config_);
  batch_ = 96;
}

std::vector<livox::Point> SimulatedFirings::operator()(double t0, std::size_t count) {
  if (count != batch_) {
    config_.points_per_frame = static_cast<int>(count);
    const perception::LidarMount mount = lidar_->mount();
    lidar_ = std::make_unique<perception::SimulatedLidar>(model_, mount, config_);
    batch_ = count;
  }
  const crane::JointVectorD q = joints_(t0);
  const std::shared_ptr<const perception::Scene> scene = scene_();
  const perception::PointCloud cloud = lidar_->scan(*scene, q, t0);
  const Eigen::Isometry3d to_sensor = lidar_->sensorPose(q).inverse();
  // The pattern's order within one packet (400 us at 240 kHz) is not kept by scan(): the
  // returns come first, then the no-returns. At 0.5 rad/s and 10 m that is 2 mm at most.
  std::vector<livox::Point> out;
  out.reserve(count);
  for (const Eigen::Vector3f& p : cloud.points) {
    const Eigen::Vector3d s = to_sensor * p.cast<double>();
    livox::Point pt;
    pt.returns[0].x = static_cast<float>(s.x());
    pt.returns[0].y = static_cast<float>(s.y());
    pt.returns[0].z = static_cast<float>(s.z());
    pt.returns[0].reflectivity = 60;
    out.push_back(pt);
  }
  for (const Eigen::Vector3f& e : cloud.free_ends) {
    const Eigen::Vector3d d = (to_sensor * e.cast<double>()).normalized();
    livox::Point pt;
    livox::Return& r = pt.returns[0];
    r.no_return = true;
    r.has_direction = true;
    r.dx = static_cast<float>(d.x());
    r.dy = static_cast<float>(d.y());
    r.dz = static_cast<float>(d.z());
    out.push_back(pt);
  }
  // A ray that ended below the sensor's minimum range gives nothing here: the packet is
  // that much shorter (never a no-return, which would claim free space where something
  // stands too close to be measured).
  return out;
}

}  // namespace craneassist::lidar
