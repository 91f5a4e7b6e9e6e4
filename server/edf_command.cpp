#include "server/edf_command.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "perception/distance_field.hpp"
#include "perception/distance_field_snapshot.hpp"
#include "perception/point_cloud_io.hpp"
#include "perception/voxel_grid.hpp"

namespace craneassist::server {

using namespace craneassist::perception;

int runEdfCommand(const EdfCommand& c) {
  if (!(c.resolution > 0) || !std::isfinite(c.resolution)) throw std::invalid_argument("--resolution must be > 0");
  if (!(c.max_distance > 0) || !std::isfinite(c.max_distance)) throw std::invalid_argument("--max-distance must be > 0");
  const PointCloud occupied = readPointCloud(c.occupied_file);

  // Bounds: given, or the points' bounding box padded by the maximum distance.
  Eigen::Vector3d lo, hi;
  if (!c.bounds.empty()) {
    if (c.bounds.size() != 6) throw std::invalid_argument("--bounds takes six numbers: xmin ymin zmin xmax ymax zmax");
    lo = {c.bounds[0], c.bounds[1], c.bounds[2]};
    hi = {c.bounds[3], c.bounds[4], c.bounds[5]};
    if ((lo.array() >= hi.array()).any()) throw std::invalid_argument("--bounds: each min must be below its max");
  } else {
    lo = Eigen::Vector3d::Constant(1e300);
    hi = Eigen::Vector3d::Constant(-1e300);
    for (const Eigen::Vector3f& p : occupied.points) {
      lo = lo.cwiseMin(p.cast<double>());
      hi = hi.cwiseMax(p.cast<double>());
    }
    lo.array() -= c.max_distance;
    hi.array() += c.max_distance + c.resolution;
  }
  const GridSpec grid = GridSpec::around(lo, hi, c.resolution);
  if (!grid.valid()) throw std::invalid_argument("the grid would have too many cells for this resolution and extent");

  DistanceField field(grid, c.max_distance);
  int outside = 0;
  for (const Eigen::Vector3f& p : occupied.points) {
    const Eigen::Vector3i cell = grid.cellOf(p.cast<double>());
    if (grid.contains(cell)) field.setOccupied(cell, true);
    else ++outside;
  }
  const DistanceFieldUpdate update = field.update();
  const DistanceFieldSnapshot snapshot(field, 1, 0.0);
  if (outside > 0) std::fprintf(stderr, "craneassist edf: %d occupied points outside --bounds ignored\n", outside);

  if (c.query_file.empty()) {
    nlohmann::ordered_json j;
    j["cells"] = grid.cellCount();
    j["size"] = {grid.size.x(), grid.size.y(), grid.size.z()};
    j["min_corner"] = {grid.min_corner.x(), grid.min_corner.y(), grid.min_corner.z()};
    j["resolution"] = grid.resolution;
    j["occupied_points"] = occupied.points.size();
    j["update_ms"] = update.update_ms;
    j["bytes_per_voxel"] = field.bytesPerVoxel();
    std::printf("%s\n", j.dump().c_str());
    return 0;
  }
  const std::vector<Eigen::Vector3d> queries = readPointList(c.query_file);
  for (const Eigen::Vector3d& q : queries) std::printf("%.6f\n", snapshot.distance(q));
  return 0;
}

}  // namespace craneassist::server
