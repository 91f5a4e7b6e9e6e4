// libFuzzer target: a UDP datagram from a Livox SDK 2 device (the Mid-360), as the driver
// takes it: a control frame and its payload decoders, or a point packet into the frame
// assembler. Each input is tried as received and with its length and CRCs repaired
// (a control frame's CRC-16 and CRC-32, a point packet's CRC-32).
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "fuzz/crc_repair.hpp"
#include "server/lidar/frame_assembler.hpp"
#include "server/lidar/livox2_protocol.hpp"

namespace {
namespace l2 = craneassist::lidar::livox2;

void control(std::span<const std::uint8_t> bytes) {
  const l2::ControlParse p = l2::parseControl(bytes);
  if (!p.frame) return;
  const std::span<const std::uint8_t> data(p.frame->data);
  (void)l2::decodeDetection(data);
  if (const auto list = l2::decodeKeyValues(data)) {
    for (const l2::KeyValue& kv : *list) (void)l2::decodeHostAddress(kv.value);
    (void)l2::find(*list, l2::Key::kWorkMode);
  }
  (void)l2::decodeConfigureAck(data);
  (void)l2::decodeQuery(data);
  if (const auto ack = l2::decodeQueryAck(data)) (void)l2::find(ack->values, l2::Key::kWorkMode);
}

void packet(std::span<const std::uint8_t> bytes) {
  static craneassist::lidar::FrameAssembler assembler("fuzz", 0.1, 1.0 / 200000.0);
  static double arrived = 0;
  const l2::PacketParse p = l2::parsePointPacket(bytes);
  if (!p.packet || p.packet->header.data_type == l2::PointDataType::kImu) return;
  const l2::PointPacket& pkt = *p.packet;
  const double t = static_cast<double>(pkt.header.timestamp_ns) * 1e-9;
  const double spacing =
      pkt.points.size() > 1 ? pkt.header.time_interval_s / static_cast<double>(pkt.points.size() - 1) : 0.0;
  arrived += 0.0005;
  assembler.add(t, spacing, pkt.points, arrived, 0, [](craneassist::lidar::LidarFrame&&) {});
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::span<const std::uint8_t> raw(data, size);
  control(raw);
  packet(raw);
  if (size >= 24) {
    std::vector<std::uint8_t> fixed(data, data + size);
    // As a control frame: its length, the CRC-16 over bytes 0..17, the CRC-32 over the
    // data from 24.
    craneassist::fuzz::putLe(fixed, 2, static_cast<std::uint32_t>(size), 2);
    craneassist::fuzz::putLe(fixed, 18, l2::crc16(std::span(fixed.data(), 18)), 2);
    const std::span<const std::uint8_t> body(fixed.data() + 24, size - 24);
    craneassist::fuzz::putLe(fixed, 20, body.empty() ? 0u : l2::crc32(body), 4);
    control(fixed);
  }
  if (size >= 28) {
    // As a point packet: its length, the CRC-32 over the time stamp and the records.
    std::vector<std::uint8_t> fixed(data, data + size);
    craneassist::fuzz::putLe(fixed, 1, static_cast<std::uint32_t>(size), 2);
    craneassist::fuzz::putLe(fixed, 24, l2::crc32(std::span(fixed.data() + 28, size - 28)), 4);
    packet(fixed);
  }
  return 0;
}
