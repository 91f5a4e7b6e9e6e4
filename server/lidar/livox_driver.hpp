// The host's side of one Livox SDK 1 device (the Avia) on Boost.Asio UDP, attached to an
// I/O thread (server/io_thread): discovery, handshake, heartbeat, the sampling commands, and
// the point packets assembled into frames by the device's own clock.
//
// Connection, as the SDK does it:
//   searching   -- a broadcast (port 55000) with our broadcast code, or a configured
//                  device address, answers --> handshake (CMD 0/1 to device:65000 with our
//                  address and ports; repeated every command timeout until acked)
//   connected   -- spherical coordinates (CMD 0/5: a no-return keeps its direction, which
//                  the map counts as free space), return mode, then start sampling (CMD 0/4)
//   sampling    -- a heartbeat (CMD 0/3) every heartbeat_s; its ACK carries the status word
//   lost        -- no heartbeat ACK for heartbeat_timeout_s: back to searching, and the
//                  same handshake again when the device is heard from (no restart needed)
//
// Packets: each datagram on the data port is counted, and dropped with its reason when it
// is not from the device (foreign), does not parse (corrupt), is of a type we do not read
// (unknown type), or comes before the previous packet's time (reordered, late). The device
// numbers nothing, so a lost packet shows as a gap in its time stamps: the gap in point
// intervals, rounded to packets, is counted as lost.
//
// Frames: points whose device time falls in [t0, t0 + frame_period_s) make one frame; a
// packet past its end closes it (the sink gets it on the I/O thread). Each point keeps its
// own time, for deskewing. The device's clock is mapped to the service's by the smallest
// (arrival - device time) seen: the transport's least latency, to within a packet's
// spacing, on a device without PTP (README, "Time").
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "server/io_attachment.hpp"

namespace craneassist::lidar {

struct LivoxSettings {
  std::string name = "lidar";       // for logs and health: the crane.json mount
  std::string broadcast_code;       // the device to take (empty: device_ip decides, else the first heard)
  std::string device_ip;            // the device's address (empty: learned from its broadcast)
  std::string host_ip = "127.0.0.1";  // where the device is to send (our address on its network)
  std::uint16_t device_port = 65000;
  std::uint16_t discovery_port = 55000;  // 0: no discovery socket (device_ip must be set)
  std::uint16_t cmd_port = 55501, data_port = 56001;  // ours; 0 = any free port
  double heartbeat_s = 1.0;
  double heartbeat_timeout_s = 3.0;
  double command_timeout_s = 0.5;
  double frame_period_s = 0.1;
  double point_interval_s = 1.0 / 240000.0;  // the Avia's
  int return_mode = 0;                       // 0 first, 1 strongest, 2 dual, 3 triple
};

// One assembled frame, sensor frame (x forward, y left, z up), metres.
struct LidarFrame {
  std::string sensor;
  double device_t0 = 0;        // s, the device's clock: the frame's start
  double service_t0 = 0;       // the same instant on the service's clock (serviceTime())
  std::vector<Eigen::Vector3f> points;     // returns
  std::vector<float> point_dt;             // s after t0, per return
  std::vector<Eigen::Vector3f> no_returns; // unit directions of firings without a return
  std::vector<float> no_return_dt;
  std::uint32_t status_code = 0;           // the last packet's status word
  double closed_at = 0;                    // serviceTime() when the last packet came in
};

enum class LinkState { kSearching, kHandshaking, kConnected, kSampling };
const char* toString(LinkState s);

struct LivoxStats {
  LinkState state = LinkState::kSearching;
  std::string device;              // "192.168.1.3 (0TFDG3U99101431)" once known
  std::uint64_t packets = 0, points = 0, bytes = 0;
  std::uint64_t corrupt = 0, unknown_type = 0, foreign = 0, reordered = 0, lost = 0;
  std::uint64_t control_corrupt = 0;  // control frames that failed a check
  std::uint64_t frames = 0, imu_packets = 0;
  std::uint64_t handshakes = 0, connections_lost = 0;
  std::string last_drop;           // why the last dropped datagram was dropped
  std::string device_status;       // the status word in words ("" = all normal)
  double last_packet_at = -1;      // serviceTime() of the last good packet
  int receive_buffer_bytes = 0;    // the data socket's, as the kernel granted it
};

// SO_RCVBUF of a data socket, past net.core.rmem_max with SO_RCVBUFFORCE where the process
// may (root, CAP_NET_ADMIN). Returns the size the kernel reports (it counts its own
// overhead: about twice what was asked).
int enlargeReceiveBuffer(int fd, int bytes);

// A UDP port free on this host now, for tests and benchmarks that give a driver an ephemeral
// discovery port (another process may take it before it is bound again).
std::uint16_t freeUdpPort();

// What the service needs of a LiDAR's driver, whichever protocol it speaks: an attachment
// to an I/O thread, and its figures for health.
class LidarLink : public server::IoAttachment {
 public:
  virtual LivoxStats stats() const = 0;  // any thread, any time
};

class LivoxDriver final : public LidarLink {
 public:
  using FrameSink = std::function<void(LidarFrame&&)>;  // called on the I/O thread

  LivoxDriver(LivoxSettings settings, FrameSink sink);
  ~LivoxDriver() override;
  LivoxDriver(const LivoxDriver&) = delete;
  LivoxDriver& operator=(const LivoxDriver&) = delete;

  // Binds the sockets (throws std::system_error naming the port when one cannot be bound).
  void attach(boost::asio::io_context& io) override;
  void detach() override;  // after the loop ended

  LivoxStats stats() const override;  // any thread, any time
  const LivoxSettings& settings() const { return settings_; }
  // The ports actually bound (after attach; useful with port 0).
  std::uint16_t cmdPort() const;
  std::uint16_t dataPort() const;
  std::uint16_t discoveryPort() const;  // 0 without a discovery socket

 private:
  struct Io;  // the Asio objects and the loop's state (livox_driver.cpp)
  LivoxSettings settings_;
  FrameSink sink_;
  mutable std::mutex mutex_;
  LivoxStats stats_;
  std::unique_ptr<Io> io_;
};

}  // namespace craneassist::lidar
