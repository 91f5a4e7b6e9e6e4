// Settings of the perception pipeline (deploy/config/perception.json): the mapped volume,
// OctoMap's sensor model, the unknown-space policy, the distance field's saturation, the
// self-filter's inflation and the simulated LiDAR.
#pragma once

#include <cstdint>
#include <string>

#include <Eigen/Core>
#include <nlohmann/json_fwd.hpp>

namespace craneassist::perception {

// How never-observed space enters the distance field.
enum class UnknownPolicy {
  kFree,                  // only observed-occupied cells are obstacles
  kOccupiedWithinReach,   // unobserved cells within the crane's reach are obstacles too
  kNotKnownFree,          // a second field: distance to what is not known free (occupied, or within
                          // reach and neither observed free nor swept by the crane); the effective
                          // distance is the smaller of the two, the second relieved by margin_relief
};
const char* toString(UnknownPolicy policy);

struct PerceptionConfig {
  Eigen::Vector3d map_min{-10, -10, -0.5}, map_max{10, 10, 7.5};  // world, m; multiples of the resolution
  double resolution = 0.1;      // m
  double max_range = 15.0;      // m, rays are cut here when inserted into OctoMap
  double prob_hit = 0.7, prob_miss = 0.3, clamp_min = 0.12, clamp_max = 0.8;
  UnknownPolicy unknown_policy = UnknownPolicy::kFree;
  double reach_margin = 0.5;    // m beyond the crane's reach for kOccupiedWithinReach and kNotKnownFree
  double swept_free_s = 60.0;   // kNotKnownFree: space the crane's spheres swept stays known free this long
  double margin_relief = 0.1;   // kNotKnownFree: m by which not-known-free space may be approached closer than occupied
  // kNotKnownFree: what the crane's sweep vouches for (perception/README.md, "Unknown space").
  //   kPadded: every cell within a collision sphere padded by the self-filter's inflation,
  //     at the measured joints. A sphere pressing on unobserved space thus vouches for the
  //     band ahead of it, and a link can creep into space no sensor has seen (issue 14).
  //   kInset: the padded sphere is kept known free where it is so already; a cell becomes
  //     known free anew only `sweep_inset` inside a sphere. The first step grants the
  //     padded sphere (the crane stands where it is).
  enum class SweepGrant { kPadded, kInset };
  SweepGrant sweep_grant = SweepGrant::kPadded;
  double sweep_inset = 0.05;  // m, kInset
  // kNotKnownFree: m, the not-known-free field saturates here (at most max_distance). Its
  // consumers act within a metre of it (the MPC's margin, the planner's clearance, the
  // gate's slow-down band); a short cap keeps the field's update to the band where
  // newly observed space changes a distance anyone reads.
  double unknown_max_distance = 1.0;
  double max_distance = 3.0;    // m, the distance field saturates here (see occupiedFieldCap)
  double self_filter_inflation = 0.1;  // m added to every collision sphere's radius
  // Simulated LiDARs (every mount in crane.json; each model's point rate is its own).
  double lidar_frame_period = 0.1, lidar_range_noise = 0.01, lidar_min_range = 0.1, lidar_max_range = 200.0;
  // m along a ray without return that counts as observed free (0: none). A no-return is an
  // observation: the pulse found nothing to reflect from. 15 m is far inside what both
  // models detect even on dark targets (Avia 190 m, Mid-360 40 m at 10 % reflectivity).
  double lidar_no_return_free_m = 0;
  std::uint64_t lidar_seed = 1;
};

// m, where the occupied field saturates. Under kNotKnownFree the effective distance,
// min(occupied, unobserved + relief), never exceeds unknown_max_distance + margin_relief,
// so no consumer ever reads the occupied field beyond that: it is built only that far
// (its update then costs what a field of that reach costs). Otherwise max_distance.
double occupiedFieldCap(const PerceptionConfig& c);

PerceptionConfig parsePerceptionConfig(const nlohmann::json& j);   // throws crane::ConfigError naming the field
PerceptionConfig loadPerceptionConfig(const std::string& path);

}  // namespace craneassist::perception
