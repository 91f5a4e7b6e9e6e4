// The device's side of the Livox SDK 1 protocol, for `craneassist lidar-sim` and the tests:
// a LiDAR on a UDP address of its own (on loopback each device takes its own 127.0.0.x, port
// 65000, as devices on a network have their own addresses), attached to an Asio loop.
//
// - Until handshaken it broadcasts its code every broadcast_s to the discovery target.
// - It answers a handshake, heartbeats (with its status word), the coordinate system, the
//   return mode and start/stop sampling with ACKs, and other commands with ret_code 1.
// - Handshaken to the host's data port and sampling, it sends point packets in real time:
//   firings come from a source (the simulated sensor over a scene, following the crane),
//   a packet's worth every 96 x point interval, stamped in its own clock (ns since its
//   start, timestamp type 0) in spherical or Cartesian extended types.
// - No heartbeat for heartbeat_timeout_s: the host is gone, it stops sampling and
//   broadcasts again.
// Test hooks: drop every n-th packet, go silent (a device that disappears), corrupt.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "server/io_attachment.hpp"
#include "server/lidar/livox_protocol.hpp"

namespace craneassist::lidar {

struct DeviceSimSettings {
  std::string address = "127.0.0.2";  // the device's own address
  std::uint16_t port = 65000;
  std::string broadcast_code = "0TFDG3U99101431";
  std::uint8_t device_type = 7;       // Avia
  std::string discovery_host = "127.0.0.1";  // where broadcasts go (a subnet broadcast on a real network)
  std::uint16_t discovery_port = 55000;
  double broadcast_s = 1.0;
  double heartbeat_timeout_s = 3.0;
  double point_interval_s = 1.0 / 240000.0;
  bool spherical = true;              // until the host sets the coordinate system
};

// `count` firings from device time `t0` on, each point_interval_s apart: what the sensor
// measured (one return each here; no_return for a ray that met nothing).
using FiringSource = std::function<std::vector<livox::Point>(double t0, std::size_t count)>;

struct DeviceSimStats {
  bool handshaken = false, sampling = false;
  std::uint64_t packets_sent = 0, packets_dropped = 0, commands = 0, heartbeats = 0, handshakes = 0;
};

// A simulated device of either protocol, as the machine and the tools hold them.
class SimulatedDevice : public server::IoAttachment {
 public:
  virtual DeviceSimStats stats() const = 0;
  virtual void dropEvery(int n) = 0;   // 0: none
  virtual void setSilent(bool s) = 0;  // sends and answers nothing (the device disappeared)
};

class LivoxDeviceSim final : public SimulatedDevice {
 public:
  LivoxDeviceSim(DeviceSimSettings settings, FiringSource source);
  ~LivoxDeviceSim() override;
  LivoxDeviceSim(const LivoxDeviceSim&) = delete;
  LivoxDeviceSim& operator=(const LivoxDeviceSim&) = delete;

  void attach(boost::asio::io_context& io) override;  // throws std::system_error when the address cannot be bound
  void detach() override;

  // Test hooks, any thread.
  void dropEvery(int n) override;
  void setSilent(bool s) override;

  DeviceSimStats stats() const override;

 private:
  struct Io;
  DeviceSimSettings settings_;
  FiringSource source_;
  mutable std::mutex mutex_;
  DeviceSimStats stats_;
  int drop_every_ = 0;
  bool silent_ = false;
  std::unique_ptr<Io> io_;
};

}  // namespace craneassist::lidar
