#include "server/bench/bench_edf.hpp"

#include <algorithm>
#include <chrono>

#include "perception/stopwatch.hpp"
#include <cmath>
#include <cstdio>
#include <memory>
#include <random>
#include <vector>

#include <dynamicEDT3D/dynamicEDT3D.h>

#include "perception/exact_edt.hpp"
#include "perception/perception_pipeline.hpp"
#include "perception/scene.hpp"
#include "perception/simulated_lidar.hpp"

namespace craneassist::bench {

using namespace craneassist::perception;

namespace {


// A forwarder's working yard: a truck, a log pile, trees, a pole.
Scene benchScene() {
  Scene s;
  s.ground_z = 0.0;
  s.boxes.push_back({{5.5, -4.0, 1.3}, {6.0, 2.4, 2.6}, 0.3, 0.0});   // truck with its bunk
  s.boxes.push_back({{7.0, 1.0, 0.45}, {1.6, 3.0, 0.9}, -0.2, 0.0});  // log pile
  s.boxes.push_back({{3.5, 5.5, 1.0}, {0.6, 2.0, 2.0}, 0.8, 0.0});    // stump / rock
  s.cylinders.push_back({{6.0, 3.5, 0.0}, 0.25, 7.0, 0.0});
  s.cylinders.push_back({{4.0, -0.8, 0.0}, 0.2, 6.0, 0.0});
  s.cylinders.push_back({{8.0, -1.5, 0.0}, 0.3, 8.0, 0.0});
  return s;
}

// The crane sweeping its working area: slew, boom, arm and telescope moving together.
crane::JointVectorD craneAt(double t) {
  crane::JointVectorD q;
  q << 0.45 * std::sin(0.35 * t), 0.55 + 0.2 * std::sin(0.5 * t), -1.6 + 0.35 * std::sin(0.42 * t + 1.0),
      0.9 + 0.6 * std::sin(0.3 * t), 0.5 * std::sin(0.6 * t), 0.0, 0.0;
  return q;
}

struct ErrorStats {
  double rmse = 0, max = 0;
  double rmse_unsaturated = 0;  // over the voxels whose exact distance is below the cap
};

// Distances in voxels, both sides saturated at `cap` voxels.
template <class Distance>
ErrorStats compare(const std::vector<float>& exact, std::int64_t count, double cap, Distance&& ours) {
  double sum2 = 0, worst = 0, sum2_near = 0;
  std::int64_t near = 0;
  for (std::int64_t i = 0; i < count; ++i) {
    const double e = std::min<double>(exact[i], cap);
    const double d = std::min<double>(ours(i), cap);
    sum2 += (d - e) * (d - e);
    worst = std::max(worst, std::abs(d - e));
    if (exact[i] < cap) {
      sum2_near += (d - e) * (d - e);
      ++near;
    }
  }
  return {std::sqrt(sum2 / count), worst, near ? std::sqrt(sum2_near / near) : 0.0};
}

// dynamicEDT3D over the grid, saturated at `cap` (m), holding `obstacles`.
std::unique_ptr<DynamicEDT3D> dynamicEdt(const GridSpec& grid, double cap, const std::vector<std::int64_t>& obstacles) {
  const int cells = static_cast<int>(std::ceil(cap / grid.resolution - 1e-9));
  auto edt = std::make_unique<DynamicEDT3D>(cells * cells);
  edt->initializeEmpty(grid.size.x(), grid.size.y(), grid.size.z(), true);
  for (std::int64_t index : obstacles) {
    const Eigen::Vector3i c = grid.cellAt(index);
    edt->occupyCell(c.x(), c.y(), c.z());
  }
  edt->update(true);
  return edt;
}

// Feeds the changes to it and updates: wall time, ms.
double feed(DynamicEDT3D& edt, const GridSpec& grid, const std::vector<OccupancyChange>& changes) {
  const auto start = std::chrono::steady_clock::now();
  for (const OccupancyChange& c : changes) {
    const Eigen::Vector3i cell = grid.cellAt(c.index);
    if (c.obstacle) edt.occupyCell(cell.x(), cell.y(), cell.z());
    else edt.clearCell(cell.x(), cell.y(), cell.z());
  }
  edt.update(true);
  return msSince(start);
}

}  // namespace

Report benchEdf(const crane::CraneModel& model, const PerceptionConfig& shipped, int scans) {
  // The occupied field alone (policy free), against which dynamicEDT3D is fed the same
  // changes.
  PerceptionConfig config = shipped;
  config.unknown_policy = UnknownPolicy::kFree;
  PerceptionPipeline pipeline(model, config);
  // The same scans through a pipeline that knows what has been seen (DESIGN.md "Observed
  // space"): the not-known-free field beside the occupied one, the crane's sweeps.
  PerceptionConfig observed_config = shipped;
  observed_config.unknown_policy = UnknownPolicy::kNotKnownFree;
  const auto build_start = std::chrono::steady_clock::now();
  PerceptionPipeline observed(model, observed_config);
  const double observed_build_ms = msSince(build_start);
  const GridSpec& grid = pipeline.grid();
  std::vector<SimulatedLidar> lidars = simulatedLidars(model, config);
  const Scene scene = benchScene();

  // dynamicEDT3D over the same grid, saturated at the same distance (in cells), and at the
  // observed pipeline's occupied cap (occupiedFieldCap: shorter under not_known_free), fed
  // that pipeline's changes: the peer of the observed step.
  const auto reference = dynamicEdt(grid, config.max_distance, pipeline.occupancy().initialObstacles());
  const double observed_cap = occupiedFieldCap(observed_config);
  const auto observed_reference = dynamicEdt(grid, observed_cap, observed.occupancy().initialObstacles());

  std::vector<double> lidar_ms, filter_ms, insert_ms, edf_ms, ref_ms, observed_ref_ms, snapshot_ms, step_ms, changes;
  std::vector<double> observed_step_ms, observed_unobserved_ms, observed_changes, observed_filter_ms,
      observed_insert_ms, observed_snapshot_ms, observed_occupied_ms;
  long crane_points = 0, crane_survived = 0, obstacle_points_lost = 0;
  const int warmup = static_cast<int>(std::ceil(1.0 / config.lidar_frame_period));  // the first second maps
  std::vector<std::uint8_t> kept;
  for (int k = 0; k < scans; ++k) {
    const double t = k * config.lidar_frame_period;
    const crane::JointVectorD q = craneAt(t);
    auto start = std::chrono::steady_clock::now();
    const std::vector<PointCloud> clouds = scanAll(lidars, scene, q, t);
    const double scan_ms = msSince(start);
    // Self-filter quality: crane points that survive, obstacle points lost.
    for (std::size_t l = 0; l < lidars.size(); ++l) {
      pipeline.selfFilter().craneMask(clouds[l], q, kept);
      const std::vector<std::uint8_t>& hit_crane = lidars[l].lastHitCrane();
      for (std::size_t i = 0; i < kept.size(); ++i) {
        if (hit_crane[i]) {
          ++crane_points;
          crane_survived += kept[i];
        } else {
          obstacle_points_lost += 1 - kept[i];
        }
      }
    }
    const PerceptionStepStats s = pipeline.process(clouds, q);
    const PerceptionStepStats so = observed.process(clouds, q);
    // The same changes into dynamicEDT3D.
    const auto& changed = pipeline.lastChanges();
    const double reference_ms = feed(*reference, grid, changed);
    const double observed_reference_ms = feed(*observed_reference, grid, observed.lastChanges());
    if ((k + 1) % 10 == 0 || k < 5) {
      std::fprintf(stderr,
                   "  scan %3d/%d: %5zu changes, field %6.2f ms, dynamicEDT3D %7.2f ms; observed: %6d changes, step %7.2f ms\n",
                   k + 1, scans, changed.size(), s.edf_ms, reference_ms, so.unobserved_changes, so.total_ms);
    }
    if (k < warmup) continue;
    lidar_ms.push_back(scan_ms);
    filter_ms.push_back(s.filter.crane_ms + s.filter.voxel_ms);
    insert_ms.push_back(s.insert_ms);
    edf_ms.push_back(s.edf_ms);
    snapshot_ms.push_back(s.snapshot_ms);
    step_ms.push_back(s.total_ms);
    ref_ms.push_back(reference_ms);
    observed_ref_ms.push_back(observed_reference_ms);
    changes.push_back(s.changes);
    observed_step_ms.push_back(so.total_ms);
    observed_unobserved_ms.push_back(so.unobserved_ms);
    observed_occupied_ms.push_back(so.edf.update_ms);
    observed_changes.push_back(so.unobserved_changes);
    observed_filter_ms.push_back(so.filter.crane_ms + so.filter.voxel_ms);
    observed_insert_ms.push_back(so.insert_ms);
    observed_snapshot_ms.push_back(so.snapshot_ms);
  }

  // Accuracy against the exact transform of the final obstacle set.
  std::vector<std::uint8_t> obstacles(grid.cellCount());
  for (std::int64_t i = 0; i < grid.cellCount(); ++i) obstacles[i] = pipeline.occupancy().isObstacle(i) ? 1 : 0;
  const std::vector<float> exact = exactDistanceTransform(grid.size, obstacles);
  const double cap = config.max_distance / config.resolution;
  const ErrorStats ours = compare(exact, grid.cellCount(), cap,
                                  [&](std::int64_t i) { return pipeline.field().distance(i) / config.resolution; });
  const ErrorStats theirs = compare(exact, grid.cellCount(), cap, [&](std::int64_t i) {
    const Eigen::Vector3i c = grid.cellAt(i);
    return static_cast<double>(reference->getDistance(c.x(), c.y(), c.z()));
  });

  // The unobserved field against the exact transform of its own cell set.
  std::vector<std::uint8_t> unobserved(grid.cellCount());
  for (std::int64_t i = 0; i < grid.cellCount(); ++i) unobserved[i] = observed.occupancy().isUnobserved(i) ? 1 : 0;
  const std::vector<float> exact_nkf = exactDistanceTransform(grid.size, unobserved);
  const double nkf_cap = observed.unobservedField()->maxDistance() / config.resolution;  // its own cap, voxels
  const ErrorStats nkf_error = compare(exact_nkf, grid.cellCount(), nkf_cap, [&](std::int64_t i) {
    return observed.unobservedField()->distance(i) / config.resolution;
  });

  // Queries: distance and gradient at random points in the crane's working volume.
  const auto snapshot = pipeline.snapshot();
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> xy(-9.5, 9.5), z(0.0, 7.0);
  std::vector<Eigen::Vector3d> points(4096);
  for (auto& p : points) p = {xy(rng), xy(rng), z(rng)};
  std::size_t next = 0;
  Eigen::Vector3d gradient;
  const double query_ns = nanosecondsPerCall(
      [&] {
        doNotOptimize(snapshot->distance(points[next++ & 4095], gradient));
        doNotOptimize(gradient);
      },
      200000);
  const auto observed_snapshot = observed.snapshot();
  const double observed_query_ns = nanosecondsPerCall(
      [&] {
        doNotOptimize(observed_snapshot->distance(points[next++ & 4095], gradient));
        doNotOptimize(gradient);
      },
      200000);

  Report r;
  r.add("edf_update_ms_p50", percentile(edf_ms, 0.5), "incremental field update per scan (FIESTA method), median");
  r.add("edf_update_ms_p95", percentile(edf_ms, 0.95), "... 95th percentile");
  r.add("dynamicedt3d_update_ms_p50", percentile(ref_ms, 0.5), "dynamicEDT3D fed the same changes, median");
  r.add("dynamicedt3d_update_ms_p95", percentile(ref_ms, 0.95), "... 95th percentile");
  r.add("edf_speedup_vs_dynamicedt3d", percentile(ref_ms, 0.5) / std::max(percentile(edf_ms, 0.5), 1e-9),
        "median update time ratio (target >= 5)");
  r.add("perception_step_ms_p50", percentile(step_ms, 0.5), "self-filter + OctoMap + field + snapshot, policy free (occupied only), median");
  r.add("perception_step_ms_p95", percentile(step_ms, 0.95), "... 95th percentile");
  r.add("self_filter_ms_p50", percentile(filter_ms, 0.5), "crane removal + voxel grid (PCL), median");
  r.add("octomap_insert_ms_p50", percentile(insert_ms, 0.5), "OctoMap insert + change extraction, median");
  r.add("snapshot_copy_ms_p50", percentile(snapshot_ms, 0.5), "publishing an immutable snapshot, median");
  r.add("lidar_scan_ms_p50", percentile(lidar_ms, 0.5), "one frame of every simulated LiDAR (not part of the step), median");
  r.add("changes_per_scan_p50", percentile(changes, 0.5), "cells whose obstacle state changed, median");
  r.add("edf_query_ns", query_ns, "one distance + gradient query (trilinear), random points");
  r.add("edf_not_known_free_query_ns", observed_query_ns,
        "effective distance + gradient under not_known_free (one per-cell minimum interpolated), target <= 50 ns");
  r.add("observed_perception_step_ms_p50", percentile(observed_step_ms, 0.5),
        "the step with the unobserved field and the crane's sweeps (every fitted sensor), median");
  r.add("observed_perception_step_ms_p95", percentile(observed_step_ms, 0.95), "... 95th percentile");
  r.add("observed_dynamicedt3d_update_ms_p50", percentile(observed_ref_ms, 0.5),
        "dynamicEDT3D fed the observed pipeline's changes, saturated at its occupied cap (" +
            std::to_string(observed_cap).substr(0, 4) + " m), median");
  r.add("observed_step_vs_dynamicedt3d", percentile(observed_step_ms, 0.5) / std::max(percentile(observed_ref_ms, 0.5), 1e-9),
        "the observed step's median over that dynamicEDT3D median, same run (target <= 0.45 with the shipped sensor set)");
  r.add("observed_step_vs_dynamicedt3d_full_cap", percentile(observed_step_ms, 0.5) / std::max(percentile(ref_ms, 0.5), 1e-9),
        "... over dynamicEDT3D at the full cap (edf.max_distance), for comparison");
  r.add("observed_self_filter_ms_p50", percentile(observed_filter_ms, 0.5), "of it, the self-filter (no-returns kept)");
  r.add("observed_octomap_insert_ms_p50", percentile(observed_insert_ms, 0.5),
        "of it, OctoMap insert, sweeps and change extraction");
  r.add("observed_occupied_field_ms_p50", percentile(observed_occupied_ms, 0.5),
        "of it, the occupied field's update (at the occupied cap)");
  r.add("observed_unobserved_field_ms_p50", percentile(observed_unobserved_ms, 0.5), "of it, the unobserved field's update");
  r.add("observed_snapshot_ms_p50", percentile(observed_snapshot_ms, 0.5), "of it, publishing the snapshot (both fields and their minimum)");
  r.add("observed_changes_per_scan_p50", percentile(observed_changes, 0.5), "cells whose unobserved state changed");
  r.add("observed_field_build_ms", observed_build_ms, "building both fields at start (the reach region unknown)");
  r.add("unobserved_rmse_voxels", nkf_error.rmse, "the unobserved field against the exact transform, RMS");
  r.add("unobserved_max_error_voxels", nkf_error.max, "... worst voxel");
  r.add("edf_bytes_per_voxel", pipeline.field().bytesPerVoxel(), "the incremental field's memory per voxel");
  r.add("edf_rmse_voxels", ours.rmse, "error against the exact transform, RMS over all voxels");
  r.add("edf_max_error_voxels", ours.max, "... worst voxel");
  r.add("edf_rmse_voxels_unsaturated", ours.rmse_unsaturated, "... RMS over voxels nearer than the cap only");
  r.add("dynamicedt3d_rmse_voxels", theirs.rmse, "dynamicEDT3D against the exact transform, RMS");
  r.add("dynamicedt3d_max_error_voxels", theirs.max, "... worst voxel");
  r.add("dynamicedt3d_rmse_voxels_unsaturated", theirs.rmse_unsaturated, "... RMS over voxels nearer than the cap only");
  r.add("self_filter_crane_points_survived", static_cast<double>(crane_survived),
        "crane points that passed the self-filter, all scans (of " + std::to_string(crane_points) + ")");
  r.add("self_filter_obstacle_points_lost", static_cast<double>(obstacle_points_lost),
        "non-crane points removed by the inflated crane, all scans");
  r.add("edf_cells", static_cast<double>(grid.cellCount()), "voxels in the mapped volume");
  return r;
}

}  // namespace craneassist::bench
