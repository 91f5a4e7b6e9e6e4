// A simulated Livox LiDAR mounted on the crane: the sensors the simulated backend and the
// scenario runner feed into perception in place of the real ones. Two models
// (crane::LidarModel), with their data-sheet figures:
//  - Avia: 70.4 deg x 77.2 deg about the optical axis, 240,000 points/s;
//  - Mid-360: 360 deg about the sensor's z axis, elevation -7 deg to +52 deg from its
//    x-y plane, 200,000 points/s.
//
// Avia scan pattern (a Risley-prism rosette, after the Avia's non-repetitive scanning): each
// of the sensor's 6 laser beams is deflected by two wedge prisms turning in opposite
// senses at incommensurate rates, so its direction in the unit disk is the sum of two
// circular motions, e^{i w1 tau} + e^{-i w2 tau} (halved), turned by a per-beam angle.
// That curve is a rose whose petals pass through the centre; its radius is then warped
// (r -> (2/pi) asin r) so that the radius grows at a constant rate along each petal,
// which makes the point density fall off as 1/r from the centre (densest on the axis,
// like the real sensor, without the pile-up a plain rosette has at the rim), and the
// disk is mapped to the elliptical field of view: azimuth = x * fov_horizontal / 2,
// elevation = y * fov_vertical / 2. The petals precess by an irrational fraction of a
// turn per sweep, so the pattern never repeats and the covered fraction of the field of
// view grows with integration time (about half of a 1 deg grid in one 0.1 s frame, all
// of it within 1 s). The pattern's own clock `tau` advances by frame_period per scan,
// whatever the scan time t: frames continue the pattern.
//
// Mid-360 scan pattern: the real sensor's pattern is non-repetitive and not published; it
// is modelled as the two-dimensional Kronecker (R2) sequence of the plastic number over
// (azimuth, sin elevation): sample n has u = frac(n / g), v = frac(n / g^2) with g the
// plastic number (computed in 64-bit fixed point, so it never loses precision), azimuth
// 2 pi u and sin(elevation) spread evenly between sin(-7 deg) and sin(52 deg). Rays then
// cover the band's solid angle evenly, never repeat, and a frame's holes are filled by the
// next frames, as with the real sensor.
//
// Sensor frame: x forward (the optical axis), y left, z up. A ray with azimuth a and
// elevation e has direction (cos e cos a, cos e sin a, sin e); the Avia's field of view is
// the ellipse (a / (fov_horizontal / 2))^2 + (e / (fov_vertical / 2))^2 <= 1, the
// Mid-360's the band elevation_min <= e <= elevation_max for every azimuth.
//
// What the rays hit: the scene at time t (Scene's rayCast, so obstacles with
// appear_at > t are invisible) and the crane's own visible geometry at q: capsules on the
// boom, the arm's outer section, the exposed telescope and the hanging link, and spheres
// on the rotator and grapple, all slimmer than the collision model (which is a
// conservative envelope) so that the self-filter has a margin to remove them. A ray's
// nearest hit at true range s gives the measured range s + N(0, range_noise^2); the
// point is kept when that lies within [min_range, max_range]. A nearer solid blocks the
// ray even when it is closer than min_range (the point is then dropped, as a real sensor
// blinded by a near object reports nothing). A ray that hits nothing within max_range is a
// no-return: with no_return_free_range > 0 it becomes a free end that far along the ray
// (the pulse went out and nothing reflected, see PointCloud::free_ends); with 0 it is
// dropped.
//
// Reproducible: one std::mt19937_64 seeded with config.seed drives the noise through a
// Box-Muller transform written here (not std::normal_distribution, whose output differs
// between standard libraries), so the same seed and the same sequence of scan() calls
// give bit-identical clouds on any platform.
//
// Not thread-safe (scan() advances the pattern and the generator); one perception or
// simulation thread owns a SimulatedLidar.
#pragma once

#include <cstdint>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "control/crane/parameters.hpp"
#include "control/crane/types.hpp"
#include "perception/point_cloud.hpp"
#include "perception/scene.hpp"

namespace craneassist::perception {

// A model's data-sheet figures.
struct LidarModelSpec {
  double points_per_second;
  double fov_horizontal, fov_vertical;  // Avia: full angles, rad
  double elevation_min, elevation_max;  // Mid-360: rad
};
const LidarModelSpec& lidarModelSpec(crane::LidarModel model);

struct LidarConfig {
  crane::LidarModel model = crane::LidarModel::kAvia;
  int points_per_frame = 24000;  // rays per frame (all beams together)
  double frame_period = 0.1;     // s
  double fov_horizontal = 70.4 * std::numbers::pi / 180;  // Avia: full angle, rad
  double fov_vertical = 77.2 * std::numbers::pi / 180;    // Avia: full angle, rad
  double elevation_min = -7.0 * std::numbers::pi / 180;   // Mid-360: rad
  double elevation_max = 52.0 * std::numbers::pi / 180;   // Mid-360: rad
  double min_range = 0.1, max_range = 200.0;              // m
  double range_noise = 0.01;                              // sigma, m
  double no_return_free_range = 0;                        // m; 0: no-returns are dropped
  std::uint64_t seed = 1;
};

// Where the sensor sits: a pose in one of the crane's bodies (crane::Body). The sensor
// frame's orientation is Rz(yaw) Ry(pitch) Rx(roll) of rpy = (roll, pitch, yaw) relative
// to that body, so a positive pitch tilts the optical axis (+x) down. The default looks
// forward along the column's x (the boom's plane), 20 deg down, from 3.2 m up.
struct LidarMount {
  std::string name = "lidar";
  int body = crane::kColumnBody;
  Eigen::Vector3d position{0, 0, 3.2};  // m, in the body's frame
  Eigen::Vector3d rpy{0, 0.35, 0};      // rad
};

class SimulatedLidar {
 public:
  // Throws std::invalid_argument naming the field when the config or the mount is out
  // of range (e.g. "LidarConfig.min_range: must be >= 0 and < max_range").
  SimulatedLidar(const crane::CraneModel& model, const LidarMount& mount, const LidarConfig& config);

  // Sensor-to-world pose at joint configuration q.
  Eigen::Isometry3d sensorPose(const crane::JointVectorD& q) const;

  // One frame of config.points_per_frame rays continuing the pattern, cast against the
  // scene at time t and the crane at q. Points in the world frame, origin = the sensor's
  // position, stamp = t.
  PointCloud scan(const Scene& scene, const crane::JointVectorD& q, double t);

  // Per point of the last scan (same order): 1 when the ray hit the crane itself. For
  // measuring the self-filter.
  const std::vector<std::uint8_t>& lastHitCrane() const { return last_hit_crane_; }

  const LidarConfig& config() const { return config_; }
  const LidarMount& mount() const { return mount_; }

  // Unit direction, in the sensor frame, of the pattern's ray number `sample` (counted
  // from the sensor's start; scan() fires points_per_frame consecutive samples).
  Eigen::Vector3d patternDirection(std::uint64_t sample) const;

  // Whether the sensor-frame direction `dir` (unit) lies in the field of view.
  bool inFieldOfView(const Eigen::Vector3d& dir) const;

 private:
  double normalSample();  // N(0, 1), Box-Muller; the second value of each pair is kept

  crane::CraneModel model_;
  LidarMount mount_;
  LidarConfig config_;
  Eigen::Matrix3d mount_rotation_;  // sensor-to-body
  std::uint64_t next_sample_ = 0;   // the pattern's clock, in rays
  std::mt19937_64 rng_;
  double spare_normal_ = 0;
  bool has_spare_normal_ = false;
  std::vector<std::uint8_t> last_hit_crane_;
};

}  // namespace craneassist::perception
