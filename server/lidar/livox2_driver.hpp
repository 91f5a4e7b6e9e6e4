// The host's side of one Livox SDK 2 device (the Mid-360) on Boost.Asio UDP, attached to an
// I/O thread: detection, configuration, a keep-alive of our own, and the point packets
// assembled into frames by the device's clock (server/lidar/frame_assembler).
//
// Connection:
//   searching    -- a detection command (0x0000) every detection_s, to the configured
//                   device address or the detection target (a broadcast address on a real
//                   network); the ACK that names our serial (or comes from our address, or
//                   is the first heard) gives the device's address and command port
//   configuring  -- one configure command (0x0100): where pushes, point and IMU packets go
//                   (our address and ports) and spherical points (a no-return keeps its
//                   direction, which the map counts as free space); repeated every
//                   command_timeout_s until acked. A refused data type leaves the device's
//                   own (Cartesian, whose no-returns carry no direction); sampling goes on
//   connected    -- the work mode "sampling" (key 0x001A = 1), repeated until acked
//   sampling     -- SDK 2 has no heartbeat: we query the work state (0x0101, key 0x8006)
//                   every keepalive_s; its ACK, a push (0x0102) or a packet keeps the device
//                   alive. A device that says it is idle or ready (it rebooted, and forgot
//                   us) is configured again
//   lost         -- nothing from the device for lost_after_s: back to searching, and the
//                   same configuration again when it answers a detection (no restart)
//
// Packets on the point port are counted and dropped with their reason as the SDK 1 driver
// does (foreign, corrupt, unknown type, reordered); a packet whose CRC32 fails is corrupt.
// IMU packets are counted. Loss is the gap in the time stamps.
#pragma once

#include <cstdint>
#include <memory>
#include <mutex>
#include <string>

#include "server/lidar/livox_driver.hpp"

namespace craneassist::lidar {

struct Livox2Settings {
  std::string name = "lidar";       // for logs and health: the crane.json mount
  std::string serial;               // the device to take (empty: device_ip decides, else the first heard)
  std::string device_ip;            // the device's address (empty: learned from detection)
  std::string host_ip = "127.0.0.1";  // our address on the LiDAR's network (where the device sends)
  std::string detection_target = "255.255.255.255";  // where detection goes without device_ip
  std::uint16_t device_detection_port = 56000;
  // Ours; 0 = any free port.
  std::uint16_t detection_port = 56000, cmd_port = 56101, push_port = 56201, point_port = 56301, imu_port = 56401;
  double detection_s = 1.0;
  double keepalive_s = 1.0;
  double lost_after_s = 3.0;
  double command_timeout_s = 1.0;
  double frame_period_s = 0.1;
  double point_interval_s = 1.0 / 200000.0;  // the Mid-360's
};

class Livox2Driver final : public LidarLink {
 public:
  using FrameSink = std::function<void(LidarFrame&&)>;  // called on the I/O thread

  Livox2Driver(Livox2Settings settings, FrameSink sink);
  ~Livox2Driver() override;
  Livox2Driver(const Livox2Driver&) = delete;
  Livox2Driver& operator=(const Livox2Driver&) = delete;

  // Binds the sockets (throws std::system_error naming the port when one cannot be bound).
  void attach(boost::asio::io_context& io) override;
  void detach() override;

  LivoxStats stats() const override;
  const Livox2Settings& settings() const { return settings_; }
  // The ports actually bound (after attach; useful with port 0).
  std::uint16_t detectionPort() const;
  std::uint16_t cmdPort() const;
  std::uint16_t pointPort() const;

 private:
  struct Io;  // livox2_driver.cpp
  Livox2Settings settings_;
  FrameSink sink_;
  mutable std::mutex mutex_;
  LivoxStats stats_;
  std::unique_ptr<Io> io_;
};

}  // namespace craneassist::lidar
