#include "perception/self_filter.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "perception/stopwatch.hpp"

#include <pcl/filters/voxel_grid.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include "control/crane/collision_spheres.hpp"

namespace craneassist::perception {

SelfFilter::SelfFilter(const crane::CraneModel& model, double inflation, double voxel_size, double max_range,
                       bool keep_no_returns)
    : model_(model), inflation_(inflation), voxel_size_(voxel_size), max_range_(max_range),
      keep_no_returns_(keep_no_returns) {}

void SelfFilter::craneMask(const PointCloud& cloud, const crane::JointVectorD& q,
                           std::vector<std::uint8_t>& kept) const {
  const crane::SphereSet<double> s = crane::collisionSpheres(model_, q);
  // Inflated spheres as floats, and their bounding box as a cheap first test.
  std::vector<Eigen::Vector4f> spheres;  // centre, squared radius
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(1e30f), hi = Eigen::Vector3f::Constant(-1e30f);
  for (int link = 0; link < crane::kLinks; ++link) {
    for (int k = 0; k < s.count[link]; ++k) {
      const Eigen::Vector3f c = s.center[link][k].cast<float>();
      const float r = static_cast<float>(s.radius[link][k] + inflation_);
      spheres.emplace_back(c.x(), c.y(), c.z(), r * r);
      lo = lo.cwiseMin(c - Eigen::Vector3f::Constant(r));
      hi = hi.cwiseMax(c + Eigen::Vector3f::Constant(r));
    }
  }
  kept.assign(cloud.points.size(), 1);
  for (std::size_t i = 0; i < cloud.points.size(); ++i) {
    const Eigen::Vector3f& p = cloud.points[i];
    if ((p.array() < lo.array()).any() || (p.array() > hi.array()).any()) continue;
    for (const Eigen::Vector4f& sphere : spheres) {
      if ((p - sphere.head<3>()).squaredNorm() <= sphere.w()) {
        kept[i] = 0;
        break;
      }
    }
  }
}

PointCloud SelfFilter::apply(const PointCloud& cloud, const crane::JointVectorD& q, SelfFilterStats* stats) const {
  auto start = std::chrono::steady_clock::now();
  std::vector<std::uint8_t> kept;
  craneMask(cloud, q, kept);
  PointCloud out;
  out.origin = cloud.origin;
  out.stamp = cloud.stamp;
  // Points beyond the maximum range only clear free space: pull them onto a sphere just
  // past it, so that the voxel grid thins them out as well (and its indices stay small).
  pcl::PointCloud<pcl::PointXYZ>::Ptr kept_points(new pcl::PointCloud<pcl::PointXYZ>);
  kept_points->reserve(cloud.points.size());
  const Eigen::Vector3f origin = cloud.origin.cast<float>();
  std::vector<Eigen::Vector3f> beyond_points;
  int removed = 0;
  for (std::size_t i = 0; i < cloud.points.size(); ++i) {
    if (!kept[i]) {
      ++removed;
      continue;
    }
    Eigen::Vector3f p = cloud.points[i];
    const float range = (p - origin).norm();
    if (range > max_range_) {  // only clears space up to the range: thinned as no-returns are
      p = origin + (p - origin) * (static_cast<float>(max_range_) / range);
      beyond_points.push_back(p);
      continue;
    }
    kept_points->push_back(pcl::PointXYZ(p.x(), p.y(), p.z()));
  }
  // No-returns (the input's free ends) and rays beyond the range: far out, thinned on a grid
  // of kNoReturnLeafVoxels voxels.
  pcl::PointCloud<pcl::PointXYZ>::Ptr no_returns(new pcl::PointCloud<pcl::PointXYZ>);
  no_returns->reserve(cloud.free_ends.size() + beyond_points.size());
  for (const Eigen::Vector3f& p : beyond_points) no_returns->push_back(pcl::PointXYZ(p.x(), p.y(), p.z()));
  for (const Eigen::Vector3f& e : cloud.free_ends) {
    if (!keep_no_returns_) break;
    const float range = (e - origin).norm();
    const Eigen::Vector3f p = range > max_range_ ? Eigen::Vector3f(origin + (e - origin) * (static_cast<float>(max_range_) / range)) : e;
    no_returns->push_back(pcl::PointXYZ(p.x(), p.y(), p.z()));
  }
  // Rays that ended on the crane: free up to where they entered the first inflated sphere.
  pcl::PointCloud<pcl::PointXYZ>::Ptr free_points(new pcl::PointCloud<pcl::PointXYZ>);
  if (removed > 0) {
    const crane::SphereSet<double> s = crane::collisionSpheres(model_, q);
    std::vector<Eigen::Vector4f> spheres;  // centre, inflated radius
    for (int link = 0; link < crane::kLinks; ++link) {
      for (int k = 0; k < s.count[link]; ++k) {
        const Eigen::Vector3f c = s.center[link][k].cast<float>();
        spheres.emplace_back(c.x(), c.y(), c.z(), static_cast<float>(s.radius[link][k] + inflation_));
      }
    }
    for (std::size_t i = 0; i < cloud.points.size(); ++i) {
      if (kept[i]) continue;
      const Eigen::Vector3f d = cloud.points[i] - origin;
      const float range = d.norm();
      if (!(range > 0)) continue;
      const Eigen::Vector3f dir = d / range;
      float entry = range;
      for (const Eigen::Vector4f& sphere : spheres) {
        const Eigen::Vector3f oc = origin - sphere.head<3>();
        const float c = oc.squaredNorm() - sphere.w() * sphere.w();
        if (c <= 0) {  // the sensor itself inside an inflated sphere: nothing to clear
          entry = 0;
          break;
        }
        const float b = oc.dot(dir);
        const float disc = b * b - c;
        if (b >= 0 || disc < 0) continue;
        entry = std::min(entry, -b - std::sqrt(disc));
      }
      const float end = entry;
      if (end < static_cast<float>(voxel_size_)) continue;
      const Eigen::Vector3f e = origin + dir * std::min(end, static_cast<float>(max_range_));
      free_points->push_back(pcl::PointXYZ(e.x(), e.y(), e.z()));
    }
  }
  const double crane_ms = msSince(start);
  start = std::chrono::steady_clock::now();
  const auto thin = [](const pcl::PointCloud<pcl::PointXYZ>::Ptr& in, std::vector<Eigen::Vector3f>& to, float leaf) {
    if (in->empty()) return;
    pcl::VoxelGrid<pcl::PointXYZ> grid;
    grid.setInputCloud(in);
    grid.setLeafSize(leaf, leaf, leaf);
    pcl::PointCloud<pcl::PointXYZ> down;
    grid.filter(down);
    to.reserve(to.size() + down.size());
    for (const pcl::PointXYZ& p : down) to.emplace_back(p.x, p.y, p.z);
  };
  const float leaf = static_cast<float>(voxel_size_);
  thin(kept_points, out.points, leaf);
  thin(free_points, out.free_ends, leaf);
  thin(no_returns, out.free_ends, leaf * kNoReturnLeafVoxels);
  if (stats) {
    stats->input = static_cast<int>(cloud.points.size());
    stats->removed_crane = removed;
    stats->output = static_cast<int>(out.points.size());
    stats->free_ends = static_cast<int>(out.free_ends.size());
    stats->crane_ms = crane_ms;
    stats->voxel_ms = msSince(start);
  }
  return out;
}

}  // namespace craneassist::perception
