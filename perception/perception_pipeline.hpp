// One perception step per scan: self-filter -> OctoMap -> incremental distance field ->
// an immutable snapshot for the control loop and the planner.
//
// Threads: process() runs on the perception thread; snapshot() may be called from any
// thread at any time and returns the latest published version (an atomic shared_ptr):
// a reader keeps its version for a whole query batch while the next scan is integrated,
// and no lock is held across queries.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "control/crane/parameters.hpp"
#include "perception/distance_field.hpp"
#include "perception/distance_field_snapshot.hpp"
#include "perception/occupancy_map.hpp"
#include "perception/perception_config.hpp"
#include "perception/self_filter.hpp"
#include "perception/simulated_lidar.hpp"
#include "perception/shared_slot.hpp"

namespace craneassist::perception {

struct PerceptionStepStats {
  SelfFilterStats filter;   // summed over the sensors
  int sensors = 0;
  double insert_ms = 0;     // OctoMap insert + change extraction
  double edf_ms = 0;        // distance field update (both fields under not_known_free)
  double unobserved_ms = 0;     // of that, the unobserved field's update
  int unobserved_changes = 0;   // cells whose unobserved state changed
  double snapshot_ms = 0;   // copy into the published snapshot
  double total_ms = 0;
  int changes = 0;          // cells whose obstacle state changed
  DistanceFieldUpdate edf;
};

// A simulated LiDAR's mount and settings from crane.json and perception.json: the model's
// field of view and point rate, perception.json's frame period, noise and ranges, and a
// seed of its own per mount (lidar.seed + index).
LidarMount lidarMount(const crane::SensorMount& mount);
LidarConfig lidarConfig(const PerceptionConfig& config, const crane::SensorMount& mount, std::size_t index);
// One simulated LiDAR per enabled mount of the crane, in crane.json's order.
std::vector<SimulatedLidar> simulatedLidars(const crane::CraneModel& model, const PerceptionConfig& config);
// One frame of every LiDAR at (q, t), in the same order.
std::vector<PointCloud> scanAll(std::vector<SimulatedLidar>& lidars, const Scene& scene, const crane::JointVectorD& q,
                                double t);

// The region within which unknown space counts as occupied under kOccupiedWithinReach.
ReachRegion reachRegion(const crane::CraneModel& model, double margin);

class PerceptionPipeline {
 public:
  // `model` must outlive the pipeline (the self-filter and the sweep read it).
  PerceptionPipeline(const crane::CraneModel& model, const PerceptionConfig& config);

  // One perception step: every sensor's frame of one instant (each with its own origin)
  // self-filtered and inserted into the one map, then both fields updated once.
  PerceptionStepStats process(std::span<const PointCloud> scans, const crane::JointVectorD& q_measured);
  PerceptionStepStats process(const PointCloud& scan, const crane::JointVectorD& q_measured);

  std::shared_ptr<const DistanceFieldSnapshot> snapshot() const { return published_.load(); }

  const GridSpec& grid() const { return grid_; }
  const OccupancyMap& occupancy() const { return occupancy_; }
  const std::vector<OccupancyChange>& lastChanges() const { return occupancy_.lastChanges(); }
  const DistanceField& field() const { return field_; }
  // The distance to unobserved space (policy not_known_free), else null; the distance to
  // what is not known free is its per-cell minimum with field().
  const DistanceField* unobservedField() const { return unobserved_field_.get(); }
  const SelfFilter& selfFilter() const { return filter_; }
  const PerceptionConfig& config() const { return config_; }
  // Arrays the published snapshots have drawn from their pool so far (they are reused).
  std::size_t snapshotArrays() const { return buffers_->arrays(); }

 private:
  void publish(double stamp, PerceptionStepStats* stats);

  PerceptionConfig config_;
  const crane::CraneModel& model_;
  GridSpec grid_;
  SelfFilter filter_;
  OccupancyMap occupancy_;
  DistanceField field_;
  std::unique_ptr<DistanceField> unobserved_field_;
  std::vector<SweptSphere> swept_;
  bool swept_once_ = false;
  std::shared_ptr<SnapshotBufferPool> buffers_;
  std::uint64_t version_ = 0;
  SharedSlot<DistanceFieldSnapshot> published_;
};

}  // namespace craneassist::perception
