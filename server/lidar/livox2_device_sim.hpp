// The device's side of the Livox SDK 2 protocol (the Mid-360), for the tests, the machine and
// the tools: a LiDAR on an address of its own (on loopback, its own 127.0.0.x) with the
// Mid-360's ports, attached to an Asio loop.
//
// - It answers a detection (from any host) with its serial, address and command port, to
//   the sender (a real Mid-360 answers by broadcast; on loopback a broadcast goes nowhere).
// - Configure (0x0100): where pushes, points and IMU packets go (keys 0x0005-0x0007), the
//   point data type (1, 2, 3), the work mode (1 sampling, 2 idle, 9 ready), IMU on or off;
//   any other key is refused with "not supported" (0x20) naming it. Query (0x0101): work
//   state, serial, firmware type. Reboot: idle, every destination forgotten.
// - It starts idle with no destinations, as the driver must assume.
// - Sampling with a point destination, it sends packets of 96 points in real time from its
//   firing source, stamped in its own clock (ns since its start, time type 0); IMU packets
//   at 200 Hz; a push with its work state every push_s.
// Test hooks: drop every n-th point packet, go silent (powered off: when it comes back it
// has rebooted).
#pragma once

#include <cstdint>
#include <memory>
#include <mutex>
#include <string>

#include "server/lidar/livox_device_sim.hpp"

namespace craneassist::lidar {

struct Device2SimSettings {
  std::string address = "127.0.0.2";
  std::string serial = "47MDL9T0020193";
  double point_interval_s = 1.0 / 200000.0;  // the Mid-360's 200 000 points/s
  double imu_period_s = 1.0 / 200.0;
  double push_s = 1.0;
};

class Livox2DeviceSim final : public SimulatedDevice {
 public:
  Livox2DeviceSim(Device2SimSettings settings, FiringSource source);
  ~Livox2DeviceSim() override;
  Livox2DeviceSim(const Livox2DeviceSim&) = delete;
  Livox2DeviceSim& operator=(const Livox2DeviceSim&) = delete;

  void attach(boost::asio::io_context& io) override;  // throws std::system_error when a port cannot be bound
  void detach() override;

  void dropEvery(int n) override;
  void setSilent(bool s) override;
  DeviceSimStats stats() const override;  // handshaken = configured with a point destination

 private:
  struct Io;
  Device2SimSettings settings_;
  FiringSource source_;
  mutable std::mutex mutex_;
  DeviceSimStats stats_;
  int drop_every_ = 0;
  bool silent_ = false;
  std::unique_ptr<Io> io_;
};

}  // namespace craneassist::lidar
