// The crane backend with a live LiDAR: the Livox driver on loopback UDP against the
// simulated device, the joints from sensor frames on the CAN seam (encoded with the shipped
// frame map), each frame put into the world at the crane's pose and handed to perception.
// Without joint readings around a frame's time, no cloud: never one at a guessed pose.
#include <gtest/gtest.h>

#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <thread>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/udp.hpp>

#include "control/crane/parameters.hpp"
#include "server/can/can_socket.hpp"
#include "server/can/codec.hpp"
#include "server/can/frame_map.hpp"
#include "server/clock.hpp"
#include "server/crane_backend.hpp"
#include "server/io_thread.hpp"
#include "server/lidar/livox2_device_sim.hpp"
#include "server/lidar/livox_device_sim.hpp"

using namespace craneassist;
using namespace craneassist::server;

namespace {

const std::string kConfigDir = std::string(CRANEASSIST_SOURCE_DIR) + "/deploy/config";


// Every firing 5 m from the sensor, straight ahead with a small spread.
std::vector<lidar::livox::Point> wall(double t0, std::size_t n) {
  std::vector<lidar::livox::Point> out(n);
  for (std::size_t i = 0; i < n; ++i) {
    const double a = std::fmod((t0 + 1e-5 * i) * 50.0, 0.6) - 0.3;
    lidar::livox::Return& r = out[i].returns[0];
    r.x = static_cast<float>(5.0 * std::cos(a));
    r.y = static_cast<float>(5.0 * std::sin(a));
    r.z = 0;
  }
  return out;
}

}  // namespace

TEST(CraneBackendLidar, LiveFramesArriveInTheWorldAtTheCranesPoseAndStopWithTheJointReadings) {
  const crane::CraneModel model = crane::loadCraneModel(kConfigDir + "/crane.json");
  const can::FrameMap map = can::loadFrameMap(kConfigDir + "/can.json");
  int sv[2];
  ASSERT_EQ(::socketpair(AF_UNIX, SOCK_SEQPACKET, 0, sv), 0);
  const int bus = sv[1];

  CraneBackendSettings settings;
  LidarSource src;
  src.mount = model.lidar_mounts.at(0);
  src.driver.name = src.mount.name;
  src.driver.broadcast_code = "0TFDG3U99101431";
  src.driver.cmd_port = 0;
  src.driver.data_port = 0;
  src.driver.discovery_port = lidar::freeUdpPort();
  settings.lidars.push_back(src);
  CraneBackend backend(model, settings, map, can::CanSocket::fromFd(sv[0]));
  IoThread can_io("can", 0), lidar_io("lidar", 0);
  can_io.attach(backend);
  for (IoAttachment* a : backend.lidarAttachments()) lidar_io.attach(*a);
  can_io.start();
  lidar_io.start();
  backend.start();

  lidar::DeviceSimSettings d;
  d.address = "127.0.0.8";
  d.discovery_port = src.driver.discovery_port;
  d.broadcast_s = 0.1;
  lidar::LivoxDeviceSim device(d, wall);
  IoThread device_io("device", 0);
  device_io.attach(device);
  device_io.start();

  // The machine's joint sensors at 100 Hz: slew 0.3 rad, boom 0.6, arm -1.6, telescope 0.5 m.
  crane::JointVectorD q = crane::JointVectorD::Zero();
  q[crane::kSlew] = 0.3;
  q[crane::kBoom] = 0.6;
  q[crane::kArm] = -1.6;
  q[crane::kTelescope] = 0.5;
  std::atomic<bool> sensing{true}, done{false};
  std::thread sensors([&] {
    std::array<double, can::kJointSlots> joints{};
    for (int j = 0; j < can::kJointSlots; ++j) joints[j] = q[j];
    while (!done.load()) {
      if (sensing.load()) {
        for (std::size_t k = 0; k < map.sensors.size(); ++k) {
          const can_frame f = can::encodeSensor(map, static_cast<int>(k), joints);
          (void)::send(bus, &f, sizeof f, MSG_DONTWAIT);
        }
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  });

  const Eigen::Isometry3d pose = lidar::sensorPose(model, src.mount, q);
  std::vector<perception::PointCloud> clouds;
  const double until = serviceTime() + 10;
  while (clouds.size() < 3 && serviceTime() < until) {
    if (auto got = backend.nextScans(0.5)) clouds.insert(clouds.end(), got->begin(), got->end());
  }
  ASSERT_GE(clouds.size(), 3u) << backend.health();
  for (std::size_t k = 1; k < clouds.size(); ++k) {
    const perception::PointCloud& c = clouds[k];
    EXPECT_GT(c.points.size(), 20000u);
    EXPECT_LT((c.origin - pose.translation()).norm(), 1e-3);
    EXPECT_NEAR(c.stamp, serviceTime(), 1.0);
    for (std::size_t i = 0; i < c.points.size(); i += 1009) {
      EXPECT_NEAR((c.points[i].cast<double>() - pose.translation()).norm(), 5.0, 0.01);
      // In the world, not the sensor's frame: ahead of the sensor along its own x axis.
      EXPECT_GT((c.points[i].cast<double>() - pose.translation()).dot(pose.linear().col(0)), 4.0);
    }
  }
  EXPECT_NE(backend.health().find("sampling 127.0.0.8"), std::string::npos) << backend.health();
  // The supervisor's lidar_stale input: this sensor's last cloud, just now.
  ASSERT_EQ(backend.lidarStamps().size(), 1u);
  EXPECT_EQ(backend.lidarStamps()[0].name, src.mount.name);
  EXPECT_GT(backend.lidarStamps()[0].stamp, serviceTime() - 0.3);

  // The joint sensors fall silent: the frames after that have no pose and are dropped.
  sensing = false;
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  while (backend.nextScans(0.01)) {
  }
  EXPECT_FALSE(backend.nextScans(0.5)) << "a cloud without joint readings around its time";
  EXPECT_NE(backend.health().find("frames without joint readings"), std::string::npos) << backend.health();
  EXPECT_LT(backend.lidarStamps()[0].stamp, serviceTime() - 0.5) << "a dropped frame is no fresh cloud";

  done = true;
  sensors.join();
  device_io.stop();
  backend.stop();
  lidar_io.stop();
  can_io.stop();
  ::close(bus);
}

TEST(CraneBackendLidar, AMid360OnTheBoomStreamsOverSdk2IntoTheWorldAtTheBoomsPose) {
  // crane.json describes a Mid-360 on the boom (not fitted in the shipped set); fitted here.
  crane::CraneModel model = crane::loadCraneModel(kConfigDir + "/crane.json");
  const can::FrameMap map = can::loadFrameMap(kConfigDir + "/can.json");
  crane::SensorMount* mid = nullptr;
  for (crane::SensorMount& m : model.lidar_mounts) {
    if (m.model == crane::LidarModel::kMid360) mid = &m;
  }
  ASSERT_NE(mid, nullptr) << "crane.json describes no Mid-360";
  mid->enabled = true;
  int sv[2];
  ASSERT_EQ(::socketpair(AF_UNIX, SOCK_SEQPACKET, 0, sv), 0);
  const int bus = sv[1];
  CraneBackendSettings settings;
  LidarSource src;
  src.mount = *mid;
  src.driver2.name = mid->name;
  src.driver2.serial = "47MDL9T0020193";
  src.driver2.detection_target = "127.0.0.9";
  src.driver2.detection_port = src.driver2.cmd_port = src.driver2.push_port = src.driver2.point_port = src.driver2.imu_port = 0;
  settings.lidars.push_back(src);
  CraneBackend backend(model, settings, map, can::CanSocket::fromFd(sv[0]));
  IoThread can_io("can", 0), lidar_io("lidar", 0);
  can_io.attach(backend);
  for (IoAttachment* a : backend.lidarAttachments()) lidar_io.attach(*a);
  can_io.start();
  lidar_io.start();
  backend.start();
  lidar::Device2SimSettings d;
  d.address = "127.0.0.9";
  d.serial = src.driver2.serial;
  lidar::Livox2DeviceSim device(d, wall);
  IoThread device_io("device", 0);
  device_io.attach(device);
  device_io.start();

  // The boom raised and slewed: the sensor rides on it.
  crane::JointVectorD q = crane::JointVectorD::Zero();
  q[crane::kSlew] = -0.4;
  q[crane::kBoom] = 0.5;
  q[crane::kArm] = -1.4;
  std::atomic<bool> done{false};
  std::thread sensors([&] {
    std::array<double, can::kJointSlots> joints{};
    for (int j = 0; j < can::kJointSlots; ++j) joints[j] = q[j];
    while (!done.load()) {
      for (std::size_t k = 0; k < map.sensors.size(); ++k) {
        const can_frame f = can::encodeSensor(map, static_cast<int>(k), joints);
        (void)::send(bus, &f, sizeof f, MSG_DONTWAIT);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  });
  const Eigen::Isometry3d pose = lidar::sensorPose(model, src.mount, q);
  std::vector<perception::PointCloud> clouds;
  const double until = serviceTime() + 10;
  while (clouds.size() < 3 && serviceTime() < until) {
    if (auto got = backend.nextScans(0.5)) clouds.insert(clouds.end(), got->begin(), got->end());
  }
  ASSERT_GE(clouds.size(), 3u) << backend.health();
  for (std::size_t k = 1; k < clouds.size(); ++k) {
    const perception::PointCloud& c = clouds[k];
    EXPECT_GT(c.points.size(), 15000u) << "0.1 s of the Mid-360's 200 000 points/s";
    EXPECT_LT((c.origin - pose.translation()).norm(), 1e-3);
    EXPECT_GT(c.received_at, 0.0);
    for (std::size_t i = 0; i < c.points.size(); i += 1009) {
      EXPECT_NEAR((c.points[i].cast<double>() - pose.translation()).norm(), 5.0, 0.01);
      EXPECT_GT((c.points[i].cast<double>() - pose.translation()).dot(pose.linear().col(0)), 4.0);
    }
  }
  EXPECT_NE(backend.health().find("sampling 127.0.0.9 (47MDL9T0020193)"), std::string::npos) << backend.health();
  done = true;
  sensors.join();
  device_io.stop();
  backend.stop();
  lidar_io.stop();
  can_io.stop();
  ::close(bus);
}
