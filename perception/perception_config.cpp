#include "perception/perception_config.hpp"

#include <algorithm>
#include <cmath>

#include "control/crane/json_reader.hpp"

namespace craneassist::perception {

using config::fail;
using config::Reader;

const char* toString(UnknownPolicy policy) {
  switch (policy) {
    case UnknownPolicy::kFree: return "free";
    case UnknownPolicy::kOccupiedWithinReach: return "occupied_within_reach";
    case UnknownPolicy::kNotKnownFree: break;
  }
  return "not_known_free";
}

namespace {

double probability(Reader& r, const std::string& key) {
  const double p = r.number(key);
  if (!(p > 0 && p < 1)) fail(r.pathOf(key), "must be a probability strictly between 0 and 1");
  return p;
}

}  // namespace

double occupiedFieldCap(const PerceptionConfig& c) {
  if (c.unknown_policy != UnknownPolicy::kNotKnownFree) return c.max_distance;
  return std::min(c.max_distance, c.unknown_max_distance + c.margin_relief);
}

PerceptionConfig parsePerceptionConfig(const nlohmann::json& j) {
  Reader root(j, "perception");
  PerceptionConfig c;
  {
    Reader m(root.at("map"), root.pathOf("map"));
    c.map_min = m.vector<3>("min");
    c.map_max = m.vector<3>("max");
    c.resolution = m.positive("resolution");
    c.max_range = m.positive("max_range");
    for (int i = 0; i < 3; ++i) {
      if (!(c.map_min[i] < c.map_max[i])) fail(m.pathOf("min"), "must be below map.max on every axis");
      // OctoMap's voxels are aligned to multiples of the resolution: so are the map's.
      for (double v : {c.map_min[i], c.map_max[i]}) {
        const double cells = v / c.resolution;
        if (std::abs(cells - std::round(cells)) > 1e-6) {
          fail(m.pathOf(v == c.map_min[i] ? "min" : "max"), "must be a multiple of the resolution");
        }
      }
    }
  }
  {
    Reader o(root.at("occupancy"), root.pathOf("occupancy"));
    c.prob_hit = probability(o, "prob_hit");
    c.prob_miss = probability(o, "prob_miss");
    c.clamp_min = probability(o, "clamp_min");
    c.clamp_max = probability(o, "clamp_max");
    if (c.prob_hit <= 0.5) fail(o.pathOf("prob_hit"), "must be above 0.5 (a hit must raise the occupancy)");
    if (c.prob_miss >= 0.5) fail(o.pathOf("prob_miss"), "must be below 0.5 (a miss must lower the occupancy)");
    if (!(c.clamp_min < 0.5 && c.clamp_max > 0.5)) fail(o.pathOf("clamp_min"), "clamps must straddle 0.5");
  }
  {
    Reader u(root.at("unknown"), root.pathOf("unknown"));
    const std::string policy = u.string("policy");
    if (policy == "free") c.unknown_policy = UnknownPolicy::kFree;
    else if (policy == "occupied_within_reach") c.unknown_policy = UnknownPolicy::kOccupiedWithinReach;
    else if (policy == "not_known_free") c.unknown_policy = UnknownPolicy::kNotKnownFree;
    else fail(u.pathOf("policy"), "must be \"free\", \"occupied_within_reach\" or \"not_known_free\", got \"" + policy + "\"");
    c.reach_margin = u.nonNegative("reach_margin");
    c.swept_free_s = u.nonNegative("swept_free_s");
    c.margin_relief = u.nonNegative("margin_relief");
    if (u.has("sweep_grant")) {
      const std::string grant = u.string("sweep_grant");
      if (grant == "padded") c.sweep_grant = PerceptionConfig::SweepGrant::kPadded;
      else if (grant == "inset") c.sweep_grant = PerceptionConfig::SweepGrant::kInset;
      else fail(u.pathOf("sweep_grant"), "must be \"padded\" or \"inset\", got \"" + grant + "\"");
    }
    if (u.has("sweep_inset")) c.sweep_inset = u.nonNegative("sweep_inset");
    c.unknown_max_distance = u.positive("max_distance");
  }
  {
    Reader e(root.at("edf"), root.pathOf("edf"));
    c.max_distance = e.positive("max_distance");
    if (c.unknown_max_distance > c.max_distance) fail(root.pathOf("unknown") + ".max_distance", "must not exceed edf.max_distance");
  }
  {
    Reader s(root.at("self_filter"), root.pathOf("self_filter"));
    c.self_filter_inflation = s.nonNegative("inflation");
  }
  {
    Reader l(root.at("lidar"), root.pathOf("lidar"));
    c.lidar_frame_period = l.positive("frame_period");
    c.lidar_range_noise = l.nonNegative("range_noise");
    c.lidar_min_range = l.nonNegative("min_range");
    c.lidar_max_range = l.positive("max_range");
    if (!(c.lidar_min_range < c.lidar_max_range)) fail(l.pathOf("min_range"), "must be below max_range");
    c.lidar_no_return_free_m = l.nonNegative("no_return_free_m");
    if (c.lidar_no_return_free_m > c.lidar_max_range) fail(l.pathOf("no_return_free_m"), "must not exceed max_range");
    const double seed = l.nonNegative("seed");
    if (seed != std::floor(seed)) fail(l.pathOf("seed"), "must be a whole number");
    c.lidar_seed = static_cast<std::uint64_t>(seed);
  }
  root.finish();
  return c;
}

PerceptionConfig loadPerceptionConfig(const std::string& path) {
  const nlohmann::json j = config::readJsonFile(path, "perception");
  try {
    return parsePerceptionConfig(j);
  } catch (const crane::ConfigError& e) {
    throw crane::ConfigError(path + ": " + e.what());
  }
}

}  // namespace craneassist::perception
