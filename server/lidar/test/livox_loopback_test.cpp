// The driver and the simulated device on loopback, each on an I/O thread of its own, over
// real UDP sockets: discovery, handshake, sampling and frames; packets lost on the way;
// a device that disappears and comes back; and bad input from the device and from others.
// Each test takes a device address of its own (127.0.0.x), so that they may run at once.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/udp.hpp>

#include "server/io_thread.hpp"
#include "server/lidar/test/loopback_support.hpp"
#include "server/lidar/livox_device_sim.hpp"
#include "server/lidar/livox_driver.hpp"

using namespace craneassist;
using namespace craneassist::lidar;

namespace {

using test::waitFor;

// Firings on a sphere of 5 m around the sensor, the direction a function of the firing's
// time; every tenth meets nothing.
std::vector<livox::Point> sphereFirings(double t0, std::size_t n, double interval) {
  std::vector<livox::Point> out(n);
  for (std::size_t i = 0; i < n; ++i) {
    const double t = t0 + interval * static_cast<double>(i);
    const double az = std::fmod(t * 37.0, 1.2) - 0.6, el = std::fmod(t * 11.0, 1.2) - 0.6;
    livox::Return& r = out[i].returns[0];
    const double k = static_cast<std::uint64_t>(std::llround(t / interval)) % 10 == 0 ? 0.0 : 5.0;
    r.has_direction = true;
    r.dx = static_cast<float>(std::cos(el) * std::cos(az));
    r.dy = static_cast<float>(std::cos(el) * std::sin(az));
    r.dz = static_cast<float>(std::sin(el));
    r.no_return = k == 0.0;
    r.x = static_cast<float>(k * r.dx);
    r.y = static_cast<float>(k * r.dy);
    r.z = static_cast<float>(k * r.dz);
    r.reflectivity = 40;
  }
  return out;
}

// A device on `address` and a driver that finds it by its broadcast.
class Loopback {
 public:
  explicit Loopback(const std::string& address, int return_mode = 0) {
    LivoxSettings s;
    s.return_mode = return_mode;
    s.name = "test_avia";
    s.broadcast_code = "0TFDG3U99101431";
    s.cmd_port = 0;
    s.data_port = 0;
    s.discovery_port = 0;  // replaced below by an ephemeral discovery socket
    s.heartbeat_s = 0.2;
    s.heartbeat_timeout_s = 0.8;
    settings_ = s;
    settings_.discovery_port = freeUdpPort();
    driver_ = std::make_unique<LivoxDriver>(settings_, [this](LidarFrame&& f) {
      std::lock_guard lock(mutex_);
      frames_.push_back(std::move(f));
    });
    host_io_.attach(*driver_);
    host_io_.start();
    DeviceSimSettings d;
    d.address = address;
    d.discovery_port = driver_->discoveryPort();
    d.broadcast_s = 0.1;
    d.heartbeat_timeout_s = 0.8;
    const double interval = d.point_interval_s;
    device_ = std::make_unique<LivoxDeviceSim>(d, [interval](double t0, std::size_t n) { return sphereFirings(t0, n, interval); });
    device_io_.attach(*device_);
    device_io_.start();
  }
  ~Loopback() {
    device_io_.stop();
    host_io_.stop();
  }

  LivoxDriver& driver() { return *driver_; }
  LivoxDeviceSim& device() { return *device_; }
  std::vector<LidarFrame> frames() {
    std::lock_guard lock(mutex_);
    return frames_;
  }
  std::size_t frameCount() {
    std::lock_guard lock(mutex_);
    return frames_.size();
  }

 private:
  LivoxSettings settings_;
  std::mutex mutex_;
  std::vector<LidarFrame> frames_;
  std::unique_ptr<LivoxDriver> driver_;
  std::unique_ptr<LivoxDeviceSim> device_;
  server::IoThread host_io_{"lidar", 0};
  server::IoThread device_io_{"device", 0};
};

}  // namespace

TEST(LivoxLoopback, TheDriverFindsTheDeviceHandshakesAndAssemblesTenthOfASecondFrames) {
  Loopback l("127.0.0.2");
  ASSERT_TRUE(waitFor([&] { return l.frameCount() >= 6; }, 10.0))
      << "state " << toString(l.driver().stats().state) << ", " << l.driver().stats().last_drop;
  const LivoxStats st = l.driver().stats();
  EXPECT_EQ(st.state, LinkState::kSampling);
  EXPECT_EQ(st.device, "127.0.0.2 (0TFDG3U99101431)");
  EXPECT_EQ(st.handshakes, 1u);
  EXPECT_EQ(st.corrupt + st.foreign + st.unknown_type + st.reordered, 0u) << st.last_drop;
  EXPECT_EQ(st.lost, 0u);
  EXPECT_TRUE(l.device().stats().sampling);
  const std::vector<LidarFrame> frames = l.frames();
  // Past the first (partial) frame: 0.1 s at 240 000 firings/s, a tenth of them no-returns.
  for (std::size_t k = 1; k + 1 < frames.size(); ++k) {
    const LidarFrame& f = frames[k];
    EXPECT_NEAR(f.device_t0, frames[k - 1].device_t0 + 0.1, 1e-9);
    const std::size_t firings = f.points.size() + f.no_returns.size();
    EXPECT_NEAR(static_cast<double>(firings), 24000.0, 1.0) << "frame " << k;
    EXPECT_NEAR(static_cast<double>(f.no_returns.size()), 2400.0, 2.0);
    for (std::size_t i = 0; i < f.points.size(); i += 997) {
      EXPECT_NEAR(f.points[i].norm(), 5.0, 0.002);
      EXPECT_GE(f.point_dt[i], 0.0f);
      EXPECT_LT(f.point_dt[i], 0.1f);
    }
    EXPECT_NEAR(f.no_returns[0].norm(), 1.0, 1e-3);
    // The device's clock mapped onto the service's: the frame started before it closed.
    EXPECT_LT(f.service_t0, f.closed_at);
    EXPECT_GT(f.service_t0, f.closed_at - 0.5);
  }
}

TEST(LivoxLoopback, ARefusedReturnModeIsReportedAndSamplingGoesOnWithTheDevicesOwn) {
  Loopback l("127.0.0.10", /*return_mode=*/3);  // the simulated device gives one return only
  ASSERT_TRUE(waitFor([&] { return l.frameCount() >= 2; }, 10.0)) << toString(l.driver().stats().state);
  EXPECT_EQ(l.driver().stats().last_drop, "the device refused set return mode (return code 1)");
}

TEST(LivoxLoopback, PacketsLostOnTheWayAreCountedFromTheGapsInTheDevicesTime) {
  Loopback l("127.0.0.3");
  ASSERT_TRUE(waitFor([&] { return l.driver().stats().state == LinkState::kSampling; }, 10.0));
  l.device().dropEvery(25);
  std::this_thread::sleep_for(std::chrono::seconds(1));
  l.device().dropEvery(0);
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  const std::uint64_t dropped = l.device().stats().packets_dropped;
  const LivoxStats st = l.driver().stats();
  ASSERT_GT(dropped, 50u);
  EXPECT_EQ(st.lost, dropped) << "lost as counted by the driver against the device's own count";
}

TEST(LivoxLoopback, ADeviceThatDisappearsIsHandshakenAgainWhenItComesBack) {
  Loopback l("127.0.0.4");
  ASSERT_TRUE(waitFor([&] { return l.driver().stats().state == LinkState::kSampling; }, 10.0));
  l.device().setSilent(true);
  ASSERT_TRUE(waitFor([&] { return l.driver().stats().state == LinkState::kSearching; }, 3.0));
  EXPECT_EQ(l.driver().stats().connections_lost, 1u);
  EXPECT_NE(l.driver().stats().last_drop.find("no heartbeat answer"), std::string::npos);
  l.device().setSilent(false);
  ASSERT_TRUE(waitFor([&] { return l.driver().stats().state == LinkState::kSampling; }, 10.0))
      << toString(l.driver().stats().state);
  EXPECT_EQ(l.driver().stats().handshakes, 2u);
  const std::size_t before = l.frameCount();
  EXPECT_TRUE(waitFor([&] { return l.frameCount() > before + 3; }, 5.0)) << "no frames after the reconnection";
}

TEST(LivoxLoopback, BadDatagramsAreCountedAndDroppedAndTheFramesGoOn) {
  Loopback l("127.0.0.5");
  ASSERT_TRUE(waitFor([&] { return l.driver().stats().state == LinkState::kSampling; }, 10.0));
  namespace net = boost::asio;
  using udp = net::ip::udp;
  net::io_context io;
  // From the device's own address (a second socket on it): malformed, truncated, an unknown
  // data type, a packet older than the stream; to the command port a frame with a bad CRC.
  udp::socket same(io, udp::endpoint(net::ip::make_address_v4("127.0.0.5"), 0));
  const udp::endpoint data(net::ip::make_address_v4("127.0.0.1"), l.driver().dataPort());
  const udp::endpoint cmd(net::ip::make_address_v4("127.0.0.1"), l.driver().cmdPort());
  const std::vector<std::uint8_t> junk(200, 0xEE), truncated = {5, 0, 1};
  livox::PacketHeader h;
  h.data_type = livox::DataType::kExtendedSpherical;
  std::vector<std::uint8_t> unknown = livox::encode(h, std::vector<livox::Point>(4));
  unknown[9] = 42;
  h.timestamp = livox::nanosecondStamp(0.0);  // long before the stream's present
  const std::vector<std::uint8_t> old = livox::encode(h, std::vector<livox::Point>(96));
  std::vector<std::uint8_t> bad_crc = livox::encode(livox::makeFrame(livox::CommandType::kAck, 1, livox::Command::kHeartbeat, {0}));
  bad_crc.back() ^= 0xFF;
  for (int k = 0; k < 10; ++k) {
    same.send_to(net::buffer(junk), data);
    same.send_to(net::buffer(truncated), data);
    same.send_to(net::buffer(unknown), data);
    same.send_to(net::buffer(old), data);
    same.send_to(net::buffer(bad_crc), cmd);
  }
  // A flood from a foreign address, valid packets included.
  udp::socket foreign(io, udp::endpoint(net::ip::make_address_v4("127.0.0.9"), 0));
  const std::vector<std::uint8_t> valid = livox::encode(livox::PacketHeader{}, std::vector<livox::Point>(96));
  for (int k = 0; k < 2000; ++k) foreign.send_to(net::buffer(valid), data);
  const std::size_t before = l.frameCount();
  ASSERT_TRUE(waitFor([&] {
    const LivoxStats s = l.driver().stats();
    return s.corrupt >= 20 && s.unknown_type >= 10 && s.reordered >= 10 && s.control_corrupt >= 10 && s.foreign >= 1000;
  }, 5.0)) << l.driver().stats().last_drop;
  EXPECT_TRUE(waitFor([&] { return l.frameCount() > before + 3; }, 5.0)) << "the frames stopped";
  EXPECT_EQ(l.driver().stats().state, LinkState::kSampling);
}
