// The Livox SDK 2 protocol (the Mid-360): the codec against the protocol document's check
// values and layouts, every truncation and corruption refused; then the driver and the
// simulated device on loopback, each on an I/O thread of its own: detection, configuration,
// sampling and frames, packets lost on the way, a device that powers off and comes back,
// and bad input counted while the frames go on.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <functional>
#include <mutex>
#include <string_view>
#include <thread>
#include <vector>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/udp.hpp>

#include "server/io_thread.hpp"
#include "server/lidar/test/loopback_support.hpp"
#include "server/lidar/livox2_device_sim.hpp"
#include "server/lidar/livox2_driver.hpp"
#include "server/lidar/livox2_protocol.hpp"

using namespace craneassist;
using namespace craneassist::lidar;
namespace l2 = craneassist::lidar::livox2;

namespace {

std::span<const std::uint8_t> bytesOf(std::string_view s) {
  return {reinterpret_cast<const std::uint8_t*>(s.data()), s.size()};
}

std::vector<std::uint8_t> hexBytes(const char* text) {
  std::vector<std::uint8_t> out;
  for (const char* p = text; *p;) {
    if (*p == ' ') {
      ++p;
      continue;
    }
    out.push_back(static_cast<std::uint8_t>(std::stoul(std::string(p, 2), nullptr, 16)));
    p += 2;
  }
  return out;
}

// ---- the codec ------------------------------------------------------------------------------

TEST(Livox2Codec, CrcsHaveTheDocumentedCheckValues) {
  EXPECT_EQ(l2::crc16(bytesOf("123456789")), 0x29B1);      // CRC-16/CCITT-FALSE
  EXPECT_EQ(l2::crc32(bytesOf("123456789")), 0xCBF43926u);  // the IEEE CRC-32
}

TEST(Livox2Codec, ControlFramesHaveTheDocumentedLayout) {
  // A detection (seq 1) and a configure of the point destination 192.168.1.5:56301 from the
  // device's 56300 (seq 2), laid out by hand from the protocol document: header, crc16 over
  // its first 18 bytes, crc32 over the data (0 without data).
  l2::ControlFrame detect;
  detect.seq = 1;
  detect.cmd_id = 0x0000;
  EXPECT_EQ(l2::encode(detect), hexBytes("aa 00 18 00 01 00 00 00 00 00 00 00 00 00 00 00 00 00 a9 1f 00 00 00 00"));
  l2::ControlFrame cfg;
  cfg.seq = 2;
  cfg.cmd_id = 0x0100;
  const std::vector<l2::KeyValue> keys = {l2::keyHost(l2::Key::kPointHost, {{192, 168, 1, 5}, 56301, 56300})};
  cfg.data = l2::encodeKeyValues(keys);
  EXPECT_EQ(l2::encode(cfg), hexBytes("aa 00 28 00 02 00 00 00 00 01 00 00 00 00 00 00 00 00 37 1c b3 4d 64 f5 "
                                      "01 00 00 00 06 00 08 00 c0 a8 01 05 ed db ec db"));
  const l2::ControlParse back = l2::parseControl(l2::encode(cfg));
  ASSERT_TRUE(back.frame) << back.error;
  EXPECT_EQ(back.frame->seq, 2u);
  EXPECT_EQ(back.frame->command(), l2::Command::kConfigure);
  const auto list = l2::decodeKeyValues(back.frame->data);
  ASSERT_TRUE(list);
  ASSERT_EQ(list->size(), 1u);
  const auto host = l2::decodeHostAddress((*list)[0].value);
  ASSERT_TRUE(host);
  EXPECT_EQ(host->host_port, 56301);
  EXPECT_EQ(host->device_port, 56300);
  EXPECT_EQ(host->ip[3], 5);
}

TEST(Livox2Codec, EveryTruncationAndEveryBitFlipOfAControlFrameIsRefused) {
  l2::ControlFrame f;
  f.seq = 7;
  f.cmd_id = 0x0100;
  f.data = l2::encodeKeyValues(std::vector<l2::KeyValue>{l2::keyByte(l2::Key::kWorkMode, 1)});
  const std::vector<std::uint8_t> good = l2::encode(f);
  ASSERT_TRUE(l2::parseControl(good).frame);
  for (std::size_t n = 0; n < good.size(); ++n) {
    EXPECT_FALSE(l2::parseControl(std::span(good.data(), n)).frame) << n << " bytes";
  }
  for (std::size_t i = 0; i < good.size(); ++i) {
    for (int bit = 0; bit < 8; ++bit) {
      std::vector<std::uint8_t> bad = good;
      bad[i] ^= static_cast<std::uint8_t>(1u << bit);
      // A flip in the reserved bytes or the seq is caught by the crc16, in the data by the crc32.
      EXPECT_FALSE(l2::parseControl(bad).frame) << "byte " << i << " bit " << bit;
    }
  }
}

TEST(Livox2Codec, PayloadsRoundTripAndMalformedOnesAreRefused) {
  l2::Detection d;
  d.serial = "47MDL9T0020193";
  d.ip = {192, 168, 1, 193};
  const auto dd = l2::decodeDetection(l2::encode(d));
  ASSERT_TRUE(dd);
  EXPECT_EQ(dd->serial, d.serial);
  EXPECT_EQ(dd->device_type, l2::kDeviceTypeMid360);
  EXPECT_EQ(dd->cmd_port, l2::kCommandPort);
  EXPECT_EQ(l2::encode(d).size(), 24u);
  EXPECT_FALSE(l2::decodeDetection(std::vector<std::uint8_t>(23, 0)));

  const auto ack = l2::decodeConfigureAck(l2::encode(l2::ConfigureAck{0x20, 0x001A}));
  ASSERT_TRUE(ack);
  EXPECT_EQ(ack->ret_code, 0x20);
  EXPECT_EQ(ack->error_key, 0x001A);

  l2::QueryAck q;
  q.values = {l2::keyByte(l2::Key::kWorkState, 1), l2::keyByte(l2::Key::kFirmwareType, 1)};
  const std::vector<std::uint8_t> qb = l2::encode(q);
  const auto qa = l2::decodeQueryAck(qb);
  ASSERT_TRUE(qa);
  ASSERT_EQ(qa->values.size(), 2u);
  EXPECT_EQ(l2::find(qa->values, l2::Key::kWorkState)->value[0], 1);
  for (std::size_t n = 0; n < qb.size(); ++n) EXPECT_FALSE(l2::decodeQueryAck(std::span(qb.data(), n))) << n;
  // A list that claims more entries than it holds, or leaves bytes over.
  std::vector<std::uint8_t> kv = l2::encodeKeyValues(q.values);
  kv[0] = 3;
  EXPECT_FALSE(l2::decodeKeyValues(kv));
  kv = l2::encodeKeyValues(q.values);
  kv.push_back(0);
  EXPECT_FALSE(l2::decodeKeyValues(kv));
}

std::vector<livox::Point> somePoints(std::size_t n) {
  std::vector<livox::Point> out(n);
  for (std::size_t i = 0; i < n; ++i) {
    livox::Return& r = out[i].returns[0];
    const double a = 0.01 * static_cast<double>(i);
    r.x = static_cast<float>(6 * std::cos(a));
    r.y = static_cast<float>(6 * std::sin(a));
    r.z = static_cast<float>(0.5 - 0.01 * i);
    r.reflectivity = static_cast<std::uint8_t>(i);
    r.no_return = i % 10 == 3;
    if (r.no_return) {
      r.has_direction = true;
      r.dx = 0, r.dy = 1, r.dz = 0;
    }
  }
  return out;
}

TEST(Livox2Codec, PointPacketsOfEveryTypeRoundTripWithinTheirResolution) {
  const std::vector<livox::Point> pts = somePoints(96);
  for (auto [type, tolerance] : {std::pair{l2::PointDataType::kCartesianHigh, 0.001}, std::pair{l2::PointDataType::kCartesianLow, 0.01},
                                 std::pair{l2::PointDataType::kSpherical, 0.002}}) {
    l2::PacketHeader h;
    h.data_type = type;
    h.timestamp_ns = 123456789012ull;
    h.time_interval_s = 95 * 5e-6;
    h.udp_count = 41;
    const std::vector<std::uint8_t> b = l2::encode(h, pts);
    EXPECT_EQ(b.size(), 36 + 96 * l2::recordBytes(type));
    const l2::PacketParse p = l2::parsePointPacket(b);
    ASSERT_TRUE(p.packet) << p.error;
    EXPECT_EQ(p.packet->header.timestamp_ns, h.timestamp_ns);
    EXPECT_NEAR(p.packet->header.time_interval_s, h.time_interval_s, 1e-7);
    EXPECT_EQ(p.packet->header.udp_count, 41);
    ASSERT_EQ(p.packet->points.size(), 96u);
    for (std::size_t i = 0; i < 96; ++i) {
      const livox::Return& a = pts[i].returns[0];
      const livox::Return& r = p.packet->points[i].returns[0];
      EXPECT_EQ(r.no_return, a.no_return) << i;
      if (a.no_return) {
        if (type == l2::PointDataType::kSpherical) EXPECT_NEAR(r.dy, 1.0, 1e-3) << "a spherical no-return keeps its direction";
        continue;
      }
      EXPECT_NEAR(r.x, a.x, 2 * tolerance) << i;
      EXPECT_NEAR(r.y, a.y, 2 * tolerance) << i;
      EXPECT_NEAR(r.z, a.z, 2 * tolerance) << i;
      EXPECT_EQ(r.reflectivity, a.reflectivity);
    }
  }
  l2::PacketHeader imu;
  imu.data_type = l2::PointDataType::kImu;
  const l2::PacketParse ip = l2::parsePointPacket(l2::encode(imu, {}, {0.1f, 0, 0}, {0, 0, 9.80665f}));
  ASSERT_TRUE(ip.packet) << ip.error;
  EXPECT_NEAR(ip.packet->gyro[0], 0.1f, 1e-6);
  EXPECT_NEAR(ip.packet->accel[2], 9.80665f, 1e-4);
}

TEST(Livox2Codec, MalformedPointPacketsAreRefusedWithTheirReason) {
  l2::PacketHeader h;
  const std::vector<std::uint8_t> good = l2::encode(h, somePoints(96));
  for (std::size_t n = 0; n < good.size(); ++n) EXPECT_FALSE(l2::parsePointPacket(std::span(good.data(), n)).packet) << n;
  // Every flip in the time stamp and the points is caught by the packet's CRC32.
  for (std::size_t i = 28; i < good.size(); i += 7) {
    std::vector<std::uint8_t> bad = good;
    bad[i] ^= 0x10;
    const l2::PacketParse p = l2::parsePointPacket(bad);
    EXPECT_FALSE(p.packet) << "byte " << i;
    EXPECT_EQ(p.error.rfind("crc32", 0), 0u) << p.error;
  }
  std::vector<std::uint8_t> bad = good;
  bad[10] = 7;
  EXPECT_EQ(l2::parsePointPacket(bad).error, "data type 7");
  bad = good;
  bad[0] = 5;
  EXPECT_EQ(l2::parsePointPacket(bad).error, "version 5");
  bad = good;
  bad[5] = 95;  // dot_num says 95 in a packet of 96 records
  EXPECT_FALSE(l2::parsePointPacket(bad).packet);
}

// ---- the driver and the device on loopback ---------------------------------------------------

using test::waitFor;

// Every firing 5 m away in a direction that sweeps with time; every tenth meets nothing.
std::vector<livox::Point> sweep(double t0, std::size_t n, double interval) {
  std::vector<livox::Point> out(n);
  for (std::size_t i = 0; i < n; ++i) {
    const double t = t0 + interval * static_cast<double>(i);
    const double az = std::fmod(t * 29.0, 6.2), el = std::fmod(t * 7.0, 0.9) - 0.1;
    livox::Return& r = out[i].returns[0];
    r.has_direction = true;
    r.dx = static_cast<float>(std::cos(el) * std::cos(az));
    r.dy = static_cast<float>(std::cos(el) * std::sin(az));
    r.dz = static_cast<float>(std::sin(el));
    r.no_return = static_cast<std::uint64_t>(std::llround(t / interval)) % 10 == 0;
    const float k = r.no_return ? 0.0f : 5.0f;
    r.x = k * r.dx, r.y = k * r.dy, r.z = k * r.dz;
  }
  return out;
}

class Loopback2 {
 public:
  explicit Loopback2(const std::string& address) {
    Livox2Settings s;
    s.name = "test_mid360";
    s.serial = "47MDL9T0020193";
    s.detection_target = address;  // on loopback the detection goes to the device itself
    s.detection_port = s.cmd_port = s.push_port = s.point_port = s.imu_port = 0;
    s.detection_s = 0.1;
    s.keepalive_s = 0.2;
    s.lost_after_s = 0.8;
    s.command_timeout_s = 0.3;
    driver_ = std::make_unique<Livox2Driver>(s, [this](LidarFrame&& f) {
      std::lock_guard lock(mutex_);
      frames_.push_back(std::move(f));
    });
    host_io_.attach(*driver_);
    host_io_.start();
    Device2SimSettings d;
    d.address = address;
    d.serial = s.serial;
    const double interval = d.point_interval_s;
    device_ = std::make_unique<Livox2DeviceSim>(d, [interval](double t0, std::size_t n) { return sweep(t0, n, interval); });
    device_io_.attach(*device_);
    device_io_.start();
  }
  ~Loopback2() {
    device_io_.stop();
    host_io_.stop();
  }
  Livox2Driver& driver() { return *driver_; }
  Livox2DeviceSim& device() { return *device_; }
  std::size_t frameCount() {
    std::lock_guard lock(mutex_);
    return frames_.size();
  }
  std::vector<LidarFrame> frames() {
    std::lock_guard lock(mutex_);
    return frames_;
  }

 private:
  std::mutex mutex_;
  std::vector<LidarFrame> frames_;
  std::unique_ptr<Livox2Driver> driver_;
  std::unique_ptr<Livox2DeviceSim> device_;
  server::IoThread host_io_{"lidar", 0};
  server::IoThread device_io_{"device", 0};
};

TEST(Livox2Loopback, DetectionConfigurationAndFramesOfTheMid360sRate) {
  Loopback2 lb("127.0.0.61");
  ASSERT_TRUE(waitFor([&] { return lb.driver().stats().state == LinkState::kSampling; }, 5.0)) << lb.driver().stats().last_drop;
  ASSERT_TRUE(waitFor([&] { return lb.frameCount() >= 6; }, 5.0));
  const LivoxStats st = lb.driver().stats();
  EXPECT_NE(st.device.find("127.0.0.61 (47MDL9T0020193)"), std::string::npos) << st.device;
  EXPECT_EQ(st.corrupt + st.unknown_type + st.foreign + st.reordered + st.control_corrupt, 0u) << st.last_drop;
  EXPECT_EQ(st.device_status, "");
  EXPECT_GT(st.imu_packets, 0u) << "the IMU's destination was set";
  const std::vector<LidarFrame> frames = lb.frames();
  for (std::size_t k = 1; k + 1 < frames.size(); ++k) {  // the first may be partial
    const LidarFrame& f = frames[k];
    // 0.1 s of 200 000 points/s, a tenth no-returns (spherical: each with its direction).
    EXPECT_NEAR(static_cast<double>(f.points.size()), 18000.0, 400.0) << k;
    EXPECT_NEAR(static_cast<double>(f.no_returns.size()), 2000.0, 100.0) << k;
    EXPECT_NEAR(f.device_t0 - frames[k - 1].device_t0, 0.1, 1e-9);
    for (std::size_t i = 0; i < f.points.size(); i += 997) EXPECT_NEAR(f.points[i].norm(), 5.0f, 0.01f);
    EXPECT_GE(f.point_dt.front(), 0.0f);
    EXPECT_LT(f.point_dt.back(), 0.1f + 1e-6f);
  }
}

TEST(Livox2Loopback, LostPacketsAreCountedFromTheGapsInTheTimeStamps) {
  Loopback2 lb("127.0.0.62");
  ASSERT_TRUE(waitFor([&] { return lb.driver().stats().state == LinkState::kSampling; }, 5.0));
  ASSERT_TRUE(waitFor([&] { return lb.frameCount() >= 2; }, 5.0));
  lb.device().dropEvery(25);
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));
  lb.device().dropEvery(0);
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  const std::uint64_t dropped = lb.device().stats().packets_dropped;
  EXPECT_GT(dropped, 50u);
  EXPECT_EQ(lb.driver().stats().lost, dropped);
}

TEST(Livox2Loopback, ADeviceThatPowersOffIsLostAndConfiguredAgainWhenItComesBack) {
  Loopback2 lb("127.0.0.63");
  ASSERT_TRUE(waitFor([&] { return lb.driver().stats().state == LinkState::kSampling; }, 5.0));
  lb.device().setSilent(true);
  ASSERT_TRUE(waitFor([&] { return lb.driver().stats().state == LinkState::kSearching; }, 3.0));
  EXPECT_EQ(lb.driver().stats().connections_lost, 1u);
  EXPECT_NE(lb.driver().stats().last_drop.find("nothing from the device"), std::string::npos) << lb.driver().stats().last_drop;
  const std::size_t before = lb.frameCount();
  lb.device().setSilent(false);  // it comes back rebooted: idle, no destinations
  ASSERT_TRUE(waitFor([&] { return lb.driver().stats().state == LinkState::kSampling; }, 5.0)) << lb.driver().stats().last_drop;
  ASSERT_TRUE(waitFor([&] { return lb.frameCount() >= before + 3; }, 5.0));
  EXPECT_EQ(lb.driver().stats().handshakes, 2u);
}

TEST(Livox2Loopback, MalformedAndForeignDatagramsAreCountedWhileTheFramesGoOn) {
  Loopback2 lb("127.0.0.64");
  ASSERT_TRUE(waitFor([&] { return lb.driver().stats().state == LinkState::kSampling; }, 5.0));
  boost::asio::io_context io;
  using udp = boost::asio::ip::udp;
  // From the device's own address (a second socket there): truncated, bad CRC, unknown type.
  udp::socket same(io, udp::endpoint(boost::asio::ip::make_address_v4("127.0.0.64"), 0));
  udp::socket other(io, udp::endpoint(boost::asio::ip::make_address_v4("127.0.0.65"), 0));
  const udp::endpoint point(boost::asio::ip::make_address_v4("127.0.0.1"), lb.driver().pointPort());
  const udp::endpoint cmd(boost::asio::ip::make_address_v4("127.0.0.1"), lb.driver().cmdPort());
  l2::PacketHeader h;
  std::vector<std::uint8_t> packet = l2::encode(h, somePoints(96));
  const std::size_t frames_before = lb.frameCount();
  for (int i = 0; i < 100; ++i) {
    same.send_to(boost::asio::buffer(packet.data(), 20), point);  // truncated
    std::vector<std::uint8_t> crc = packet;
    crc[100] ^= 1;
    same.send_to(boost::asio::buffer(crc), point);
    std::vector<std::uint8_t> type = packet;
    type[10] = 9;
    same.send_to(boost::asio::buffer(type), point);
    other.send_to(boost::asio::buffer(packet), point);  // foreign
    std::vector<std::uint8_t> ctl = l2::encode(l2::ControlFrame{});
    ctl[19] ^= 0xFF;
    same.send_to(boost::asio::buffer(ctl), cmd);  // a control frame with a bad crc16
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  // A detection answer from the wrong address naming the device's, and one naming ours.
  l2::Detection d;
  d.serial = "47MDL9T0020193";
  d.ip = boost::asio::ip::make_address_v4("127.0.0.66").to_bytes();
  l2::ControlFrame ack;
  ack.type = l2::CommandType::kAck;
  ack.sender = l2::Sender::kLidar;
  ack.data = l2::encode(d);
  other.send_to(boost::asio::buffer(l2::encode(ack)), cmd);
  ASSERT_TRUE(waitFor([&] { return lb.driver().stats().foreign >= 101 && lb.driver().stats().control_corrupt >= 100; }, 3.0));
  const LivoxStats st = lb.driver().stats();
  EXPECT_GE(st.corrupt, 200u);  // truncated and bad CRC
  EXPECT_EQ(st.unknown_type, 100u);
  EXPECT_EQ(st.state, LinkState::kSampling);
  EXPECT_NE(st.device.find("127.0.0.64"), std::string::npos) << st.device;
  EXPECT_TRUE(waitFor([&] { return lb.frameCount() >= frames_before + 3; }, 3.0)) << "the frames stopped";
}

}  // namespace
