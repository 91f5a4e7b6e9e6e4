#include "perception/simulated_lidar.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "control/crane/kinematics.hpp"

namespace craneassist::perception {
namespace {

constexpr double kPi = std::numbers::pi;

// The rosette (see the header). Each beam sweeps a diameter of the disk (rim, centre,
// opposite rim) kSweepsPerSecond times a second; w1 + w2 = 2 pi kSweepsPerSecond. From
// one sweep to the next the petal turns by pi * kPrecession, where kPrecession =
// 1 / (8 + 1/golden ratio) has the continued fraction [0; 8, 1, 1, 1, ...]: badly
// approximable by rationals, so the sweep directions never repeat and fill the half-turn
// evenly, while the petals stay narrow (about 21 deg apart), like the Avia's.
constexpr int kBeams = 6;
constexpr double kSweepsPerSecond = 50.0;
const double kPrecession = 1.0 / (8.0 + (std::sqrt(5.0) - 1.0) / 2.0);
const double kRateSum = 2 * kPi * kSweepsPerSecond;            // w1 + w2, rad/s
const double kPrismRate1 = 0.5 * kRateSum * (1 + kPrecession);  // w1, about 27.9 Hz
const double kPrismRate2 = 0.5 * kRateSum * (1 - kPrecession);  // w2, about 22.1 Hz

// Visible geometry of the crane relative to its collision model (a conservative
// envelope); the hanging link has no collision radius of its own.
constexpr double kVisibleScale = 0.75;
constexpr double kVisibleGripperScale = 0.8;
constexpr double kLinkRadius = 0.06;

constexpr double kNoHit = std::numeric_limits<double>::infinity();

struct Capsule {
  Eigen::Vector3d a, b;  // segment end points, world frame
  double radius;
};
struct Sphere {
  Eigen::Vector3d center;
  double radius;
};

// The range to the first point where the ray origin + s * dir (dir a unit vector)
// enters the sphere, 0 when the origin is inside, kNoHit when it misses.
double raySphere(const Eigen::Vector3d& center, double radius, const Eigen::Vector3d& origin,
                 const Eigen::Vector3d& dir) {
  const Eigen::Vector3d oc = origin - center;
  const double c = oc.squaredNorm() - radius * radius;
  if (c <= 0) return 0;
  const double b = oc.dot(dir);
  if (b >= 0) return kNoHit;  // outside and moving away
  const double disc = b * b - c;
  if (disc < 0) return kNoHit;
  return -b - std::sqrt(disc);  // smaller root; > 0 because c > 0 and b < 0
}

// Capsule = points within `radius` of the segment [a, b]. Its surface is the side of the
// finite cylinder plus the two end hemispheres; the capsule is convex, so the entry
// point is the smallest positive root among the side (with its foot on the segment)
// and the end spheres.
double rayCapsule(const Capsule& cap, const Eigen::Vector3d& origin, const Eigen::Vector3d& dir) {
  const Eigen::Vector3d axis = cap.b - cap.a;
  const double length = axis.norm();
  if (length < 1e-12) return raySphere(cap.a, cap.radius, origin, dir);
  const Eigen::Vector3d u = axis / length;
  const Eigen::Vector3d oa = origin - cap.a;
  const double r2 = cap.radius * cap.radius;
  // Inside: the origin's distance to the segment is within the radius.
  const double foot = std::clamp(oa.dot(u), 0.0, length);
  if ((oa - foot * u).squaredNorm() <= r2) return 0;

  double best = kNoHit;
  // Side: |w + s d_perp|^2 = r^2 with the components perpendicular to the axis.
  const Eigen::Vector3d d_perp = dir - dir.dot(u) * u;
  const Eigen::Vector3d w = oa - oa.dot(u) * u;
  const double qa = d_perp.squaredNorm();
  if (qa > 1e-18) {
    const double qb = w.dot(d_perp);
    const double qc = w.squaredNorm() - r2;
    const double disc = qb * qb - qa * qc;
    if (disc >= 0) {
      const double s = (-qb - std::sqrt(disc)) / qa;  // entry into the infinite cylinder
      const double along = oa.dot(u) + s * dir.dot(u);
      if (s > 0 && along >= 0 && along <= length) best = s;
    }
  }
  if (best < kNoHit) return best;  // the side entry is the capsule's entry
  return std::min(raySphere(cap.a, cap.radius, origin, dir), raySphere(cap.b, cap.radius, origin, dir));
}

[[noreturn]] void invalid(const std::string& field, const std::string& problem) {
  throw std::invalid_argument(field + ": " + problem);
}

// The plastic number's reciprocal and its square as 64-bit fractions: n * kR2a mod 2^64
// is frac(n / g) * 2^64 exactly, for every n.
constexpr std::uint64_t kR2a = 0xC13FA9A902A6328Full;  // 1/g   = 0.7548776662466927...
constexpr std::uint64_t kR2b = 0x91E10DA5C79E7B1Cull;  // 1/g^2 = 0.5698402909980532...
constexpr double kTwoPow64 = 18446744073709551616.0;

void validate(const LidarConfig& c, const LidarMount& m) {
  if (c.points_per_frame <= 0) invalid("LidarConfig.points_per_frame", "must be > 0");
  if (!(c.frame_period > 0) || !std::isfinite(c.frame_period))
    invalid("LidarConfig.frame_period", "must be a finite number > 0");
  if (c.model == crane::LidarModel::kAvia) {
    if (!(c.fov_horizontal > 0 && c.fov_horizontal < kPi)) invalid("LidarConfig.fov_horizontal", "must be in (0, pi)");
    if (!(c.fov_vertical > 0 && c.fov_vertical < kPi)) invalid("LidarConfig.fov_vertical", "must be in (0, pi)");
  } else if (!(c.elevation_min >= -kPi / 2 && c.elevation_min < c.elevation_max && c.elevation_max <= kPi / 2)) {
    invalid("LidarConfig.elevation_min", "must be in [-pi/2, elevation_max) with elevation_max <= pi/2");
  }
  if (!(c.max_range > 0) || !std::isfinite(c.max_range))
    invalid("LidarConfig.max_range", "must be a finite number > 0");
  if (!(c.min_range >= 0 && c.min_range < c.max_range))
    invalid("LidarConfig.min_range", "must be >= 0 and < max_range");
  if (!(c.no_return_free_range >= 0 && c.no_return_free_range <= c.max_range))
    invalid("LidarConfig.no_return_free_range", "must be >= 0 and <= max_range");
  if (!(c.range_noise >= 0) || !std::isfinite(c.range_noise))
    invalid("LidarConfig.range_noise", "must be a finite number >= 0");
  if (m.body < 0 || m.body >= crane::kBodies) invalid("LidarMount.body", "must be a crane::Body");
  if (!m.position.allFinite()) invalid("LidarMount.position", "must be finite");
  if (!m.rpy.allFinite()) invalid("LidarMount.rpy", "must be finite");
}

// The crane's visible solids at q, world frame.
struct CraneGeometry {
  std::vector<Capsule> capsules;
  std::vector<Sphere> spheres;
};

CraneGeometry craneGeometry(const crane::CraneModel& m, const crane::JointVectorD& q) {
  const crane::BodyFrames<double> f = crane::bodyFrames(m, q);
  const crane::CollisionModel& c = m.collision;
  const Eigen::Vector3d arm_end = crane::pointInWorld(f, crane::kArmBody, Eigen::Vector3d(m.arm_length, 0, 0));
  CraneGeometry g;
  g.capsules = {
      {f.position[crane::kBoomBody], f.position[crane::kArmBody], kVisibleScale * c.boom_radius},
      {f.position[crane::kArmBody], arm_end, kVisibleScale * c.arm_radius},
      {arm_end, f.position[crane::kTelescopeBody], kVisibleScale * c.telescope_radius},
      {f.position[crane::kTelescopeBody], f.position[crane::kGripperBody], kLinkRadius},
  };
  for (const crane::CollisionSphere& s : c.gripper)
    g.spheres.push_back({crane::pointInWorld(f, s.body, s.center), kVisibleGripperScale * s.radius});
  return g;
}

double rayCrane(const CraneGeometry& g, const Eigen::Vector3d& origin, const Eigen::Vector3d& dir) {
  double best = kNoHit;
  for (const Capsule& cap : g.capsules) best = std::min(best, rayCapsule(cap, origin, dir));
  for (const Sphere& s : g.spheres) best = std::min(best, raySphere(s.center, s.radius, origin, dir));
  return best;
}

}  // namespace

const LidarModelSpec& lidarModelSpec(crane::LidarModel model) {
  static const LidarModelSpec kAvia{240000.0, 70.4 * kPi / 180, 77.2 * kPi / 180, 0, 0};
  static const LidarModelSpec kMid360{200000.0, 2 * kPi, 59.0 * kPi / 180, -7.0 * kPi / 180, 52.0 * kPi / 180};
  return model == crane::LidarModel::kMid360 ? kMid360 : kAvia;
}

SimulatedLidar::SimulatedLidar(const crane::CraneModel& model, const LidarMount& mount, const LidarConfig& config)
    : model_(model), mount_(mount), config_(config), rng_(config.seed) {
  validate(config_, mount_);
  mount_rotation_ = crane::rotationZ(mount_.rpy.z()) * crane::rotationY(mount_.rpy.y()) *
                    crane::rotationX(mount_.rpy.x());
}

Eigen::Isometry3d SimulatedLidar::sensorPose(const crane::JointVectorD& q) const {
  const crane::BodyFrames<double> f = crane::bodyFrames(model_, q);
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.linear() = f.rotation[mount_.body] * mount_rotation_;
  pose.translation() = crane::pointInWorld(f, mount_.body, mount_.position);
  return pose;
}

Eigen::Vector3d SimulatedLidar::patternDirection(std::uint64_t sample) const {
  if (config_.model == crane::LidarModel::kMid360) {
    const double u = static_cast<double>(sample * kR2a) / kTwoPow64;
    const double v = static_cast<double>(sample * kR2b) / kTwoPow64;
    const double azimuth = 2 * kPi * u - kPi;
    const double s_min = std::sin(config_.elevation_min), s_max = std::sin(config_.elevation_max);
    const double sin_e = s_min + v * (s_max - s_min);
    const double cos_e = std::sqrt(std::max(0.0, 1 - sin_e * sin_e));
    return {cos_e * std::cos(azimuth), cos_e * std::sin(azimuth), sin_e};
  }
  const double tau = static_cast<double>(sample) * (config_.frame_period / config_.points_per_frame);
  const double beam_angle = static_cast<double>(sample % kBeams) * kPi / kBeams;
  // Sum of the two prisms' circular motions, in the unit disk.
  const double a1 = kPrismRate1 * tau + beam_angle, a2 = -kPrismRate2 * tau + beam_angle;
  const double x = 0.5 * (std::cos(a1) + std::cos(a2));
  const double y = 0.5 * (std::sin(a1) + std::sin(a2));
  // Radius warp r -> (2/pi) asin(r) (its limit 2/pi at the centre).
  const double r = std::hypot(x, y);
  const double warp = r > 1e-12 ? (2 / kPi) * std::asin(std::min(r, 1.0)) / r : 2 / kPi;
  const double azimuth = 0.5 * config_.fov_horizontal * warp * x;
  const double elevation = 0.5 * config_.fov_vertical * warp * y;
  return {std::cos(elevation) * std::cos(azimuth), std::cos(elevation) * std::sin(azimuth), std::sin(elevation)};
}

bool SimulatedLidar::inFieldOfView(const Eigen::Vector3d& dir) const {
  const double elevation = std::asin(std::clamp(dir.z(), -1.0, 1.0));
  if (config_.model == crane::LidarModel::kMid360)
    return elevation >= config_.elevation_min && elevation <= config_.elevation_max;
  const double azimuth = std::atan2(dir.y(), dir.x());
  const double a = azimuth / (0.5 * config_.fov_horizontal), e = elevation / (0.5 * config_.fov_vertical);
  return a * a + e * e <= 1;
}

double SimulatedLidar::normalSample() {
  if (has_spare_normal_) {
    has_spare_normal_ = false;
    return spare_normal_;
  }
  // Two uniforms from the top 53 bits: u1 in (0, 1] (log stays finite), u2 in [0, 1).
  constexpr double kUnit = 1.0 / 9007199254740992.0;  // 2^-53
  const double u1 = (static_cast<double>(rng_() >> 11) + 1.0) * kUnit;
  const double u2 = static_cast<double>(rng_() >> 11) * kUnit;
  const double radius = std::sqrt(-2.0 * std::log(u1));
  spare_normal_ = radius * std::sin(2 * kPi * u2);
  has_spare_normal_ = true;
  return radius * std::cos(2 * kPi * u2);
}

PointCloud SimulatedLidar::scan(const Scene& scene, const crane::JointVectorD& q, double t) {
  const Eigen::Isometry3d pose = sensorPose(q);
  const Eigen::Vector3d origin = pose.translation();
  const Eigen::Matrix3d sensor_to_world = pose.linear();
  const CraneGeometry crane_geometry = craneGeometry(model_, q);

  PointCloud cloud;
  cloud.origin = origin;
  cloud.stamp = t;
  cloud.points.reserve(static_cast<std::size_t>(config_.points_per_frame));
  last_hit_crane_.clear();
  last_hit_crane_.reserve(static_cast<std::size_t>(config_.points_per_frame));

  for (int i = 0; i < config_.points_per_frame; ++i) {
    const Eigen::Vector3d dir = sensor_to_world * patternDirection(next_sample_ + static_cast<std::uint64_t>(i));
    double scene_range = kNoHit;
    double hit = 0;
    if (rayCast(scene, origin, dir, config_.max_range, t, hit)) scene_range = hit;
    const double crane_range = rayCrane(crane_geometry, origin, dir);
    const bool on_crane = crane_range <= scene_range;
    const double range = std::min(scene_range, crane_range);
    if (!(range <= config_.max_range)) {  // nothing hit: a no-return
      if (config_.no_return_free_range > 0)
        cloud.free_ends.push_back((origin + config_.no_return_free_range * dir).cast<float>());
      continue;
    }
    const double measured = range + config_.range_noise * normalSample();
    if (measured < config_.min_range || measured > config_.max_range) continue;
    cloud.points.push_back((origin + measured * dir).cast<float>());
    last_hit_crane_.push_back(on_crane ? 1 : 0);
  }
  next_sample_ += static_cast<std::uint64_t>(config_.points_per_frame);
  return cloud;
}

}  // namespace craneassist::perception
