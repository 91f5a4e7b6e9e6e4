// Writes the LiDAR fuzz targets' seed corpus (fuzz/corpus/fuzz_livox_sdk{1,2}/) with the
// project's own encoders: one datagram of each control message and point data type, as a
// device or a host sends them. Built with the fuzz targets; run by hand when a message
// kind is added:  build-asan/fuzz/make_lidar_seeds fuzz/corpus
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "server/lidar/livox2_protocol.hpp"
#include "server/lidar/livox_protocol.hpp"

namespace {
namespace lv = craneassist::lidar::livox;
namespace l2 = craneassist::lidar::livox2;

void write(const std::string& dir, const std::string& name, const std::vector<std::uint8_t>& bytes) {
  std::ofstream out(dir + "/" + name, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  if (!out) std::fprintf(stderr, "make_lidar_seeds: cannot write %s/%s\n", dir.c_str(), name.c_str());
}

std::vector<lv::Point> points(int n, bool with_no_return) {
  std::vector<lv::Point> p(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    lv::Return& r = p[static_cast<std::size_t>(i)].returns[0];
    r.x = 3.0f + 0.01f * static_cast<float>(i);
    r.y = -1.0f + 0.02f * static_cast<float>(i);
    r.z = 0.5f;
    r.reflectivity = static_cast<std::uint8_t>(i);
    r.has_direction = true;
    r.dx = 0.94f, r.dy = -0.31f, r.dz = 0.16f;
    if (with_no_return && i % 7 == 0) r.no_return = true;
  }
  return p;
}
}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: make_lidar_seeds CORPUS_DIR (writes CORPUS_DIR/fuzz_livox_sdk1 and _sdk2)\n");
    return 2;
  }
  const std::string d1 = std::string(argv[1]) + "/fuzz_livox_sdk1", d2 = std::string(argv[1]) + "/fuzz_livox_sdk2";

  // SDK 1: broadcast, handshake, heartbeat and its ACK, sampling, and one packet per type.
  write(d1, "broadcast.bin", lv::encode(lv::makeFrame(lv::CommandType::kMessage, 0, lv::Command::kBroadcast,
                                                      lv::encode(lv::Broadcast{"3WEDH7600100141", 7}))));
  write(d1, "handshake.bin", lv::encode(lv::makeFrame(lv::CommandType::kCommand, 1, lv::Command::kHandshake,
                                                      lv::encode(lv::Handshake{{127, 0, 0, 1}, 56000, 56001, 56002}))));
  write(d1, "heartbeat.bin", lv::encode(lv::makeFrame(lv::CommandType::kCommand, 2, lv::Command::kHeartbeat)));
  lv::HeartbeatAck ack;
  ack.status_code = 0x0000'0105;
  write(d1, "heartbeat_ack.bin", lv::encode(lv::makeFrame(lv::CommandType::kAck, 2, lv::Command::kHeartbeat, lv::encode(ack))));
  write(d1, "sampling.bin", lv::encode(lv::makeFrame(lv::CommandType::kCommand, 3, lv::Command::kSampling, {1})));
  for (int type = 0; type <= 8; ++type) {
    lv::PacketHeader h;
    h.data_type = static_cast<lv::DataType>(type);
    h.timestamp_type = type % 2 ? lv::TimestampType::kPtp : lv::TimestampType::kNone;
    h.timestamp = lv::nanosecondStamp(12.5 + 0.001 * type);
    const std::size_t n = lv::pointsPerPacket(h.data_type);
    write(d1, "packet_type" + std::to_string(type) + ".bin", lv::encode(h, points(static_cast<int>(n), true)));
  }

  // SDK 2: detection and its ACK, configure, query and its ACK, a push, and packets.
  l2::ControlFrame f;
  write(d2, "detection.bin", l2::encode(f));
  l2::Detection det;
  det.serial = "47MDL9T0020193";
  det.ip = {127, 0, 0, 3};
  f.type = l2::CommandType::kAck;
  f.sender = l2::Sender::kLidar;
  f.data = l2::encode(det);
  write(d2, "detection_ack.bin", l2::encode(f));
  const std::vector<l2::KeyValue> config = {l2::keyByte(l2::Key::kWorkMode, 1),
                                            l2::keyHost(l2::Key::kPointHost, {{127, 0, 0, 1}, 57000, 56300})};
  l2::ControlFrame c;
  c.seq = 7;
  c.cmd_id = static_cast<std::uint16_t>(l2::Command::kConfigure);
  c.data = l2::encodeKeyValues(config);
  write(d2, "configure.bin", l2::encode(c));
  c.type = l2::CommandType::kAck;
  c.sender = l2::Sender::kLidar;
  c.data = l2::encode(l2::ConfigureAck{0, 0});
  write(d2, "configure_ack.bin", l2::encode(c));
  const std::vector<l2::Key> keys = {l2::Key::kWorkMode};
  l2::ControlFrame q;
  q.seq = 8;
  q.cmd_id = static_cast<std::uint16_t>(l2::Command::kQuery);
  q.data = l2::encodeQuery(keys);
  write(d2, "query.bin", l2::encode(q));
  q.type = l2::CommandType::kAck;
  q.sender = l2::Sender::kLidar;
  q.data = l2::encode(l2::QueryAck{0, config});
  write(d2, "query_ack.bin", l2::encode(q));
  l2::ControlFrame push;
  push.cmd_id = static_cast<std::uint16_t>(l2::Command::kPush);
  push.sender = l2::Sender::kLidar;
  push.data = l2::encodeKeyValues(config);
  write(d2, "push.bin", l2::encode(push));
  for (auto type : {l2::PointDataType::kCartesianHigh, l2::PointDataType::kCartesianLow, l2::PointDataType::kSpherical}) {
    l2::PacketHeader h;
    h.data_type = type;
    h.time_interval_s = 0.00048;
    h.timestamp_ns = 12'500'000'000ull;
    write(d2, "packet_type" + std::to_string(static_cast<int>(type)) + ".bin",
          l2::encode(h, points(static_cast<int>(l2::kPointsPerPacket), true)));
  }
  l2::PacketHeader imu;
  imu.data_type = l2::PointDataType::kImu;
  write(d2, "packet_imu.bin", l2::encode(imu, {}, {0.01f, 0.0f, -0.02f}, {0.0f, 0.1f, 9.81f}));
  std::printf("make_lidar_seeds: wrote %s and %s\n", d1.c_str(), d2.c_str());
  return 0;
}
