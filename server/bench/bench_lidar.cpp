#include "server/bench/bench_lidar.hpp"

#include <cmath>
#include <fstream>
#include <stdexcept>
#include <cstdio>
#include <mutex>
#include <set>
#include <thread>
#include <vector>

#include <time.h>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/udp.hpp>
#include <nlohmann/json.hpp>

#include "control/crane/parameters.hpp"
#include "perception/perception_config.hpp"
#include "perception/perception_pipeline.hpp"
#include "perception/scene.hpp"
#include "perception/stopwatch.hpp"
#include "server/clock.hpp"
#include "server/io_thread.hpp"
#include "server/lidar/livox2_device_sim.hpp"
#include "server/lidar/livox2_driver.hpp"
#include "server/lidar/livox_device_sim.hpp"
#include "server/lidar/deskew.hpp"
#include "server/lidar/livox_driver.hpp"
#include "server/lidar/simulated_firings.hpp"

namespace craneassist::bench {

namespace {

double threadCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

// Firings over a room of 8 m around the sensor; every tenth meets nothing.
std::vector<lidar::livox::Point> roomFirings(double t0, std::size_t n, double interval) {
  std::vector<lidar::livox::Point> out(n);
  for (std::size_t i = 0; i < n; ++i) {
    const double t = t0 + interval * static_cast<double>(i);
    const double az = std::fmod(t * 41.0, 1.2) - 0.6, el = std::fmod(t * 13.0, 1.3) - 0.65;
    lidar::livox::Return& r = out[i].returns[0];
    r.has_direction = true;
    r.dx = static_cast<float>(std::cos(el) * std::cos(az));
    r.dy = static_cast<float>(std::cos(el) * std::sin(az));
    r.dz = static_cast<float>(std::sin(el));
    r.no_return = static_cast<std::uint64_t>(std::llround(t / interval)) % 10 == 0;
    const float range = r.no_return ? 0.0f : static_cast<float>(8.0 / std::max(0.3, std::cos(az) * std::cos(el)));
    r.x = range * r.dx;
    r.y = range * r.dy;
    r.z = range * r.dz;
    r.reflectivity = 30;
  }
  return out;
}


}  // namespace

namespace {

perception::Scene readScene(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot read " + path);
  return perception::parseScene(nlohmann::json::parse(in), path);
}

// The error of returns put into the world against where they were measured, m: deskewed /
// at the frame's start pose. One second of frames during a 0.5 rad/s slew.
struct SkewErrors {
  std::vector<double> on, off;
  std::vector<double> off_near;  // returns within 15 m of the sensor: the crane's working volume
  // The map's view: the voxels (perception.json's resolution) the returns within the map's
  // volume fall in, and how many of them lie more than one voxel from every voxel of the
  // returns where they were measured.
  std::size_t voxels_truth = 0, voxels_on = 0, voxels_off = 0, wrong_on = 0, wrong_off = 0;
};

// Voxel keys of points inside [lo, hi) at `res`.
std::set<std::array<int, 3>> voxelsOf(const std::vector<Eigen::Vector3d>& pts, double res, const Eigen::Vector3d& lo,
                                      const Eigen::Vector3d& hi) {
  std::set<std::array<int, 3>> out;
  for (const Eigen::Vector3d& p : pts) {
    if ((p.array() < lo.array()).any() || (p.array() >= hi.array()).any()) continue;
    out.insert({static_cast<int>(std::floor(p.x() / res)), static_cast<int>(std::floor(p.y() / res)),
                static_cast<int>(std::floor(p.z() / res))});
  }
  return out;
}

// Voxels of `test` with no voxel of `truth` among their 27 neighbours.
std::size_t voxelsOff(const std::set<std::array<int, 3>>& test, const std::set<std::array<int, 3>>& truth) {
  std::size_t n = 0;
  for (const auto& v : test) {
    bool near = false;
    for (int dx = -1; dx <= 1 && !near; ++dx)
      for (int dy = -1; dy <= 1 && !near; ++dy)
        for (int dz = -1; dz <= 1 && !near; ++dz) near = truth.count({v[0] + dx, v[1] + dy, v[2] + dz}) > 0;
    n += !near;
  }
  return n;
}
SkewErrors skewErrors(const crane::CraneModel& model, const perception::PerceptionConfig& pc, const perception::Scene& scene) {
  const crane::SensorMount& mount = model.lidar_mounts.at(0);
  const auto q = [](double t) {
    crane::JointVectorD j = crane::JointVectorD::Zero();
    j[crane::kSlew] = -0.5 + 0.5 * t;
    j[crane::kBoom] = 0.6;
    j[crane::kArm] = -1.6;
    j[crane::kTelescope] = 0.5;
    return j;
  };
  lidar::JointHistory joints(5.0);
  for (int k = 0; k <= 200; ++k) joints.add(0.01 * k, q(0.01 * k));  // 100 Hz readings
  lidar::SimulatedFirings firings(model, perception::lidarMount(mount), perception::lidarConfig(pc, mount, 0), scene, q);
  const double interval = 1.0 / 240000.0, period = 0.1;
  SkewErrors e;
  std::vector<Eigen::Vector3d> all_truth, all_on, all_off;
  for (int frame = 0; frame < 10; ++frame) {
    lidar::LidarFrame f;
    f.service_t0 = 0.5 + period * frame;
    std::vector<Eigen::Vector3d> truth;
    std::vector<bool> near;
    for (int packet = 0; packet < 250; ++packet) {
      const double t = f.service_t0 + packet * 96 * interval;
      const Eigen::Isometry3d pose = lidar::sensorPose(model, mount, q(t));
      const std::vector<lidar::livox::Point> pts = firings(t, 96);
      for (std::size_t i = 0; i < pts.size(); ++i) {
        const lidar::livox::Return& r = pts[i].returns[0];
        if (r.no_return) continue;
        const Eigen::Vector3f p(r.x, r.y, r.z);
        f.points.push_back(p);
        // The simulator measures a packet's rays at one pose (its first firing's): that is
        // the time the deskew is given, so that what is compared is the deskew alone.
        f.point_dt.push_back(static_cast<float>(t - f.service_t0));
        truth.push_back(pose * p.cast<double>());
        near.push_back(p.norm() <= 15.0f);
      }
    }
    lidar::DeskewSettings on, off;
    off.deskew = false;
    const auto a = lidar::toWorld(f, model, mount, joints, on, period);
    const auto b = lidar::toWorld(f, model, mount, joints, off, period);
    if (!a || !b) continue;
    for (std::size_t i = 0; i < truth.size(); ++i) {
      e.on.push_back((a->points[i].cast<double>() - truth[i]).norm());
      e.off.push_back((b->points[i].cast<double>() - truth[i]).norm());
      if (near[i]) e.off_near.push_back(e.off.back());
      all_truth.push_back(truth[i]);
      all_on.push_back(a->points[i].cast<double>());
      all_off.push_back(b->points[i].cast<double>());
    }
  }
  const auto t = voxelsOf(all_truth, pc.resolution, pc.map_min, pc.map_max);
  const auto on = voxelsOf(all_on, pc.resolution, pc.map_min, pc.map_max);
  const auto off = voxelsOf(all_off, pc.resolution, pc.map_min, pc.map_max);
  e.voxels_truth = t.size();
  e.voxels_on = on.size();
  e.voxels_off = off.size();
  e.wrong_on = voxelsOff(on, t);
  e.wrong_off = voxelsOff(off, t);
  return e;
}

// The Mid-360's driver (SDK 2) against its simulated device on loopback at 200 000
// points/s for `seconds`: the driver thread's CPU time, packets lost.
void mid360Loopback(Report& r, double seconds) {
  std::mutex mutex;
  double cpu_first = -1, cpu_last = -1, wall_first = -1, wall_last = -1;
  std::size_t frames = 0;
  lidar::Livox2Settings s;
  s.name = "bench_mid360";
  s.serial = "47MDL9T0020193";
  s.detection_target = "127.0.0.12";
  s.detection_port = s.cmd_port = s.push_port = s.point_port = s.imu_port = 0;
  lidar::Livox2Driver driver(s, [&](lidar::LidarFrame&&) {
    const double now = server::serviceTime();
    std::lock_guard lock(mutex);
    const double cpu = threadCpuSeconds();
    if (cpu_first < 0) {
      cpu_first = cpu;
      wall_first = now;
      return;
    }
    cpu_last = cpu;
    wall_last = now;
    ++frames;
  });
  server::IoThread host("lidar", 0);
  host.attach(driver);
  host.start();
  lidar::Device2SimSettings d;
  d.address = s.detection_target;
  d.serial = s.serial;
  const double interval = d.point_interval_s;
  lidar::Livox2DeviceSim device(d, [interval](double t0, std::size_t n) { return roomFirings(t0, n, interval); });
  server::IoThread dev("device", 0);
  dev.attach(device);
  dev.start();
  std::fprintf(stderr, "  the Mid-360's driver and device (SDK 2) on loopback, 200 000 points/s (%.0f s) ...\n", seconds);
  const double wait_until = server::serviceTime() + 10;
  while (driver.stats().state != lidar::LinkState::kSampling && server::serviceTime() < wait_until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  const bool connected = driver.stats().state == lidar::LinkState::kSampling;
  std::this_thread::sleep_for(std::chrono::duration<double>(seconds + 0.5));
  device.setSilent(true);
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  const lidar::DeviceSimStats dev_end = device.stats();
  const lidar::LivoxStats at_end = driver.stats();
  dev.stop();
  host.stop();
  std::lock_guard lock(mutex);
  const double wall = wall_last - wall_first;
  r.add("lidar_mid360_connected", connected ? 1 : 0, "1: the SDK 2 driver detected, configured and started the device");
  r.add("lidar_mid360_driver_cpu_percent", wall > 0 ? 100.0 * (cpu_last - cpu_first) / wall : 0,
        "the driver's I/O thread, % of one core, at 200 000 points/s (one Mid-360)");
  r.add("lidar_mid360_packets_sent", static_cast<double>(dev_end.packets_sent), "by the device since it was configured");
  r.add("lidar_mid360_packets_lost", static_cast<double>(dev_end.packets_sent) - static_cast<double>(at_end.packets),
        "sent but not received (target 0)");
  r.add("lidar_mid360_gaps_counted", static_cast<double>(at_end.lost), "packets the driver counted lost from the time stamps");
  r.add("lidar_mid360_frames", static_cast<double>(frames), "0.1 s frames delivered");
}

}  // namespace

Report benchLidar(double seconds, const std::string& crane_file, const std::string& perception_file,
                  const std::string& scene_file) {
  std::mutex mutex;
  std::vector<double> latency_ms;
  std::size_t frames = 0, points = 0;
  double cpu_first = -1, cpu_last = -1, wall_first = -1, wall_last = -1;
  const double warmup_s = 1.0;
  double started = -1;

  lidar::LivoxSettings s;
  s.name = "bench_avia";
  s.broadcast_code = "0TFDG3U99101431";
  s.cmd_port = 0;
  s.data_port = 0;
  s.discovery_port = lidar::freeUdpPort();
  lidar::LivoxDriver driver(s, [&](lidar::LidarFrame&& f) {
    const double now = server::serviceTime();
    std::lock_guard lock(mutex);
    if (started < 0 || now - started < warmup_s) return;
    const double cpu = threadCpuSeconds();
    if (cpu_first < 0) {
      cpu_first = cpu;
      wall_first = now;
      return;
    }
    cpu_last = cpu;
    wall_last = now;
    ++frames;
    points += f.points.size();
    latency_ms.push_back(1e3 * (now - (f.service_t0 + s.frame_period_s)));
  });
  server::IoThread host("lidar", 0);
  host.attach(driver);
  host.start();

  lidar::DeviceSimSettings d;
  d.address = "127.0.0.7";
  d.discovery_port = driver.discoveryPort();
  d.broadcast_s = 0.1;
  const double interval = d.point_interval_s;
  lidar::LivoxDeviceSim device(d, [interval](double t0, std::size_t n) { return roomFirings(t0, n, interval); });
  server::IoThread dev("device", 0);
  dev.attach(device);
  dev.start();

  std::fprintf(stderr, "  driver and device on loopback, 240 000 firings/s (%.0f s after the connection) ...\n", seconds);
  const double wait_until = server::serviceTime() + 10;
  while (driver.stats().state != lidar::LinkState::kSampling && server::serviceTime() < wait_until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  const lidar::LivoxStats at_start = driver.stats();
  {
    std::lock_guard lock(mutex);
    started = server::serviceTime();
  }
  std::this_thread::sleep_for(std::chrono::duration<double>(seconds + warmup_s));
  // Quiet, so that nothing is in flight: then every packet sent since the connection has
  // been received or is lost.
  device.setSilent(true);
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  const lidar::DeviceSimStats dev_end = device.stats();
  const lidar::LivoxStats at_end = driver.stats();
  dev.stop();
  host.stop();

  std::lock_guard lock(mutex);
  const double wall = wall_last - wall_first;
  const double sent = static_cast<double>(dev_end.packets_sent);
  const double got = static_cast<double>(at_end.packets);
  const double got_window = static_cast<double>(at_end.packets - at_start.packets);
  Report r;
  r.add("lidar_connected", at_start.state == lidar::LinkState::kSampling ? 1 : 0, "1: the driver found, handshook and started the device");
  r.add("lidar_driver_cpu_percent", wall > 0 ? 100.0 * (cpu_last - cpu_first) / wall : 0,
        "the driver's I/O thread, % of one core, at 240 000 firings/s (one Avia)");
  r.add("lidar_driver_us_per_packet",
        got_window > 0 && wall > 0 ? 1e6 * (cpu_last - cpu_first) / (got_window * wall / (seconds + warmup_s)) : 0,
        "its CPU time per 96-firing packet");
  r.add("lidar_points_per_s", wall > 0 ? static_cast<double>(points) / wall : 0, "returns delivered in frames per second");
  r.add("lidar_packets_sent", sent, "by the device since the connection");
  r.add("lidar_packets_lost", sent - got, "sent but not received (target 0)");
  r.add("lidar_gaps_counted", static_cast<double>(at_end.lost - at_start.lost), "packets the driver counted lost from the time stamps");
  r.add("lidar_frames", static_cast<double>(frames), "0.1 s frames delivered");
  r.add("lidar_frame_latency_ms_p50", perception::percentile(latency_ms, 0.5),
        "a frame's delivery after its last firing (the device's clock mapped by the least transport latency)");
  r.add("lidar_frame_latency_ms_max", perception::percentile(latency_ms, 1.0), "");
  r.add("lidar_receive_buffer_kib", at_end.receive_buffer_bytes / 1024.0, "the data socket's, as granted");

  mid360Loopback(r, seconds);

  std::fprintf(stderr, "  deskew: the simulated Avia over the yard during a 0.5 rad/s slew (1 s of frames) ...\n");
  const SkewErrors e = skewErrors(crane::loadCraneModel(crane_file), perception::loadPerceptionConfig(perception_file),
                                  readScene(scene_file));
  r.add("lidar_deskew_returns", static_cast<double>(e.on.size()), "returns compared");
  r.add("lidar_deskew_error_mm_p95", 1e3 * perception::percentile(e.on, 0.95),
        "a return's error in the world, deskewed (each at its own pose), p95");
  r.add("lidar_deskew_error_mm_max", 1e3 * perception::percentile(e.on, 1.0), "");
  r.add("lidar_skew_error_mm_p95", 1e3 * perception::percentile(e.off, 0.95),
        "the same at the frame's start pose for every return (no deskew), p95");
  r.add("lidar_skew_error_mm_max", 1e3 * perception::percentile(e.off, 1.0), "(ranges up to the sensor's 190 m)");
  r.add("lidar_skew_error_mm_p95_within_15m", 1e3 * perception::percentile(e.off_near, 0.95),
        "no deskew, returns within 15 m of the sensor (the crane's working volume), p95");
  r.add("lidar_skew_error_mm_max_within_15m", 1e3 * perception::percentile(e.off_near, 1.0), "");
  r.add("lidar_deskew_map_voxels", static_cast<double>(e.voxels_on),
        "occupied voxels those returns make in the map's volume, deskewed (where measured: " + std::to_string(e.voxels_truth) + ")");
  r.add("lidar_deskew_map_voxels_wrong", static_cast<double>(e.wrong_on), "... of them more than one voxel from where the returns were measured");
  r.add("lidar_skew_map_voxels", static_cast<double>(e.voxels_off), "the same without deskew");
  r.add("lidar_skew_map_voxels_wrong", static_cast<double>(e.wrong_off), "... of them more than one voxel off (a phantom obstacle or a smear)");
  return r;
}

}  // namespace craneassist::bench
