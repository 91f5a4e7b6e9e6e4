// What a simulated LiDAR device sends: the simulated sensor's rays (perception's
// SimulatedLidar, its own pattern and noise) over a scene, with the crane at the joints a
// callback gives for each instant, turned into the device's firings in its own frame: a
// return where a ray hit something (the crane itself included, as a real sensor sees it),
// a no-return with its direction where it met nothing within range.
#pragma once

#include <functional>
#include <memory>
#include <vector>

#include "control/crane/parameters.hpp"
#include "perception/scene.hpp"
#include "perception/simulated_lidar.hpp"
#include "server/lidar/livox_protocol.hpp"

namespace craneassist::lidar {

using JointsAt = std::function<crane::JointVectorD(double device_t)>;
// The scene as it stands now (a simulated yard where obstacles appear); never null.
using SceneSource = std::function<std::shared_ptr<const perception::Scene>()>;

class SimulatedFirings {
 public:
  // `scene` and the sensor as perception simulates it; `config.points_per_frame` is ignored
  // (the device asks for a packet's worth at a time).
  SimulatedFirings(const crane::CraneModel& model, const perception::LidarMount& mount,
                   perception::LidarConfig config, perception::Scene scene, JointsAt joints);
  // The same over a scene that changes: `scene` is asked once per packet.
  SimulatedFirings(const crane::CraneModel& model, const perception::LidarMount& mount,
                   perception::LidarConfig config, SceneSource scene, JointsAt joints);
  // `count` consecutive firings from device time t0 (the crane at its joints at t0); fewer
  // when rays ended below the minimum range.
  std::vector<livox::Point> operator()(double t0, std::size_t count);

 private:
  crane::CraneModel model_;
  perception::LidarConfig config_;
  SceneSource scene_;
  JointsAt joints_;
  std::unique_ptr<perception::SimulatedLidar> lidar_;
  std::size_t batch_ = 0;
};

}  // namespace craneassist::lidar
