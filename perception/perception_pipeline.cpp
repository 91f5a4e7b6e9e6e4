#include "perception/perception_pipeline.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "perception/stopwatch.hpp"

#include "control/crane/collision_spheres.hpp"
#include "control/crane/types.hpp"

namespace craneassist::perception {

LidarMount lidarMount(const crane::SensorMount& mount) {
  LidarMount out;
  out.name = mount.name;
  out.body = mount.body;
  out.position = mount.position;
  out.rpy = mount.rpy;
  return out;
}

LidarConfig lidarConfig(const PerceptionConfig& c, const crane::SensorMount& mount, std::size_t index) {
  const LidarModelSpec& spec = lidarModelSpec(mount.model);
  LidarConfig out;
  out.model = mount.model;
  out.points_per_frame = static_cast<int>(std::lround(spec.points_per_second * c.lidar_frame_period));
  out.fov_horizontal = spec.fov_horizontal;
  out.fov_vertical = spec.fov_vertical;
  out.elevation_min = spec.elevation_min;
  out.elevation_max = spec.elevation_max;
  out.frame_period = c.lidar_frame_period;
  out.range_noise = c.lidar_range_noise;
  out.min_range = c.lidar_min_range;
  out.max_range = c.lidar_max_range;
  out.no_return_free_range = c.lidar_no_return_free_m;
  out.seed = c.lidar_seed + index;
  return out;
}

std::vector<SimulatedLidar> simulatedLidars(const crane::CraneModel& model, const PerceptionConfig& config) {
  std::vector<SimulatedLidar> out;
  out.reserve(model.lidar_mounts.size());
  for (std::size_t i = 0; i < model.lidar_mounts.size(); ++i) {
    if (model.lidar_mounts[i].enabled)
      out.emplace_back(model, lidarMount(model.lidar_mounts[i]), lidarConfig(config, model.lidar_mounts[i], i));
  }
  return out;
}

std::vector<PointCloud> scanAll(std::vector<SimulatedLidar>& lidars, const Scene& scene, const crane::JointVectorD& q,
                                double t) {
  std::vector<PointCloud> out;
  out.reserve(lidars.size());
  for (SimulatedLidar& lidar : lidars) out.push_back(lidar.scan(scene, q, t));
  return out;
}

ReachRegion reachRegion(const crane::CraneModel& m, double margin) {
  const double gripper_extent = m.rotator_offset - m.tcp.z() + 0.5;  // hanging parts below and around the tip
  const double reach = m.boom_pivot.head<2>().norm() + m.boom_length + m.arm_length +
                       m.limits[crane::kTelescope].max + gripper_extent;
  ReachRegion r;
  r.radius = reach + margin;
  r.z_max = m.boom_pivot.z() + m.boom_length + m.arm_length + m.limits[crane::kTelescope].max + margin;
  r.column_radius = m.collision.column_radius;
  r.column_top_z = m.collision.column_top_z;
  return r;
}

PerceptionPipeline::PerceptionPipeline(const crane::CraneModel& model, const PerceptionConfig& config)
    : config_(config),
      model_(model),
      grid_(GridSpec::around(config.map_min, config.map_max, config.resolution)),
      filter_(model, config.self_filter_inflation, config.resolution, config.max_range,
              config.unknown_policy == UnknownPolicy::kNotKnownFree),
      occupancy_(config, grid_, reachRegion(model, config.reach_margin)),
      field_(grid_, occupiedFieldCap(config)),
      buffers_(SnapshotBufferPool::make(static_cast<std::size_t>(grid_.cellCount()))) {
  for (std::int64_t index : occupancy_.initialObstacles()) field_.setOccupiedIndex(index, true);
  field_.update();
  if (occupancy_.tracksKnownFree()) {
    unobserved_field_ = std::make_unique<DistanceField>(grid_, config.unknown_max_distance);
    for (std::int64_t index : occupancy_.initialUnobserved()) unobserved_field_->setOccupiedIndex(index, true);
    unobserved_field_->update();
  }
  publish(0.0, nullptr);
}

PerceptionStepStats PerceptionPipeline::process(const PointCloud& scan, const crane::JointVectorD& q_measured) {
  return process(std::span<const PointCloud>(&scan, 1), q_measured);
}

PerceptionStepStats PerceptionPipeline::process(std::span<const PointCloud> scans,
                                                const crane::JointVectorD& q_measured) {
  const auto start = std::chrono::steady_clock::now();
  PerceptionStepStats stats;
  stats.sensors = static_cast<int>(scans.size());
  std::vector<PointCloud> filtered;
  filtered.reserve(scans.size());
  double stamp = 0;
  for (const PointCloud& scan : scans) {
    SelfFilterStats one;
    filtered.push_back(filter_.apply(scan, q_measured, &one));
    stats.filter.input += one.input;
    stats.filter.removed_crane += one.removed_crane;
    stats.filter.output += one.output;
    stats.filter.free_ends += one.free_ends;
    stats.filter.crane_ms += one.crane_ms;
    stats.filter.voxel_ms += one.voxel_ms;
    stamp = std::max(stamp, scan.stamp);
  }

  auto t = std::chrono::steady_clock::now();
  swept_.clear();
  if (unobserved_field_) {
    // Kept: the sphere padded by the self-filter's inflation (no sensor can see into that
    // band, its points count as the crane's). Granted anew (kInset): the sphere less the
    // inset, except at the first step, where the crane stands where it is and the whole
    // padded sphere is its own. kPadded grants the padded sphere at every step
    // (perception/README.md, "Unknown space").
    const bool first = !swept_once_;
    const bool padded = config_.sweep_grant == PerceptionConfig::SweepGrant::kPadded;
    const crane::SphereSet<double> spheres = crane::collisionSpheres(model_, q_measured);
    for (int link = 0; link < crane::kLinks; ++link) {
      for (int k = 0; k < spheres.count[link]; ++k) {
        const double r = spheres.radius[link][k];
        const double keep = r + config_.self_filter_inflation;
        swept_.push_back({spheres.center[link][k], keep, first || padded ? keep : r - config_.sweep_inset});
      }
    }
    swept_once_ = true;
  }
  const std::vector<OccupancyChange>& changes = occupancy_.insert(filtered, swept_, stamp);
  stats.insert_ms = msSince(t);
  stats.changes = static_cast<int>(changes.size());

  t = std::chrono::steady_clock::now();
  for (const OccupancyChange& c : changes) field_.setOccupiedIndex(c.index, c.obstacle);
  stats.edf = field_.update();
  if (unobserved_field_) {
    const auto tk = std::chrono::steady_clock::now();
    const std::vector<OccupancyChange>& unobserved = occupancy_.lastUnobservedChanges();
    stats.unobserved_changes = static_cast<int>(unobserved.size());
    for (const OccupancyChange& c : unobserved) unobserved_field_->setOccupiedIndex(c.index, c.obstacle);
    unobserved_field_->update();
    stats.unobserved_ms = msSince(tk);
  }
  stats.edf_ms = msSince(t);

  publish(stamp, &stats);
  stats.total_ms = msSince(start);
  return stats;
}

void PerceptionPipeline::publish(double stamp, PerceptionStepStats* stats) {
  const auto t = std::chrono::steady_clock::now();
  auto snapshot =
      std::make_shared<const DistanceFieldSnapshot>(field_, unobserved_field_.get(), config_.margin_relief, ++version_, stamp, buffers_);
  published_.store(std::move(snapshot));
  if (stats) stats->snapshot_ms = msSince(t);
}

}  // namespace craneassist::perception
