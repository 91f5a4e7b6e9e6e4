// A point cloud as the perception pipeline passes it around: world-frame points of one
// scan, the sensor position the rays started from (free space lies between `origin` and
// each point, which the occupancy map needs) and the scan's time.
//
// A plain value type on purpose: no PCL here, so that headers which pass clouds around
// stay cheap to compile. PCL appears only where files are read and written
// (point_cloud_io.cpp) and in the self-filter's implementation.
#pragma once

#include <vector>

#include <Eigen/Core>

namespace craneassist::perception {

struct PointCloud {
  std::vector<Eigen::Vector3f> points;               // world frame, m
  // Ends of rays that only clear space (world frame, m): the ray crossed free space up to
  // here and no obstacle lies before it. Two sources: a ray that returned from the crane
  // itself (the self-filter cuts it where it entered the crane's inflated envelope), and a
  // no-return (the pulse met nothing it could reflect from within the sensor's range; the
  // sensor side puts the end at its no_return_free_range).
  std::vector<Eigen::Vector3f> free_ends;
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();  // sensor position, world frame (rays start here)
  double stamp = 0;                                  // s, time of the scan
  // s, when the last of the scan's data reached the service (its clock; a live sensor's
  // last packet). 0: not from the network (the simulated sensors, a replay).
  double received_at = 0;
};

}  // namespace craneassist::perception
