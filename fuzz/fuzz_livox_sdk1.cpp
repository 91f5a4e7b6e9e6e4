// libFuzzer target: a UDP datagram from a Livox SDK 1 device (the Avia), as the driver
// takes it: a control frame and its payload decoders, or a point packet into the frame
// assembler. Each input is tried as received and with its CRCs and length repaired.
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "fuzz/crc_repair.hpp"
#include "server/lidar/frame_assembler.hpp"
#include "server/lidar/livox_protocol.hpp"

namespace {
namespace lv = craneassist::lidar::livox;

void control(std::span<const std::uint8_t> bytes) {
  const lv::ControlParse p = lv::parseControl(bytes);
  if (!p.frame) return;
  const std::span<const std::uint8_t> data(p.frame->data);
  (void)lv::decodeBroadcast(data);
  (void)lv::decodeHandshake(data);
  if (const auto ack = lv::decodeHeartbeatAck(data)) (void)lv::describe(lv::decodeStatus(ack->status_code));
  (void)lv::returnCode(data);
}

void packet(std::span<const std::uint8_t> bytes) {
  // One assembler across inputs, as a driver keeps one per device: a stream of packets.
  static craneassist::lidar::FrameAssembler assembler("fuzz", 0.1, 1.0 / 240000.0);
  static double arrived = 0;
  const lv::PacketParse p = lv::parsePointPacket(bytes);
  if (!p.packet || p.packet->header.data_type == lv::DataType::kImu) return;
  (void)lv::describe(lv::decodeStatus(p.packet->header.status_code));
  const auto t = lv::packetTime(p.packet->header);
  if (!t) return;
  arrived += 0.0005;
  assembler.add(*t, 1.0 / 240000.0, p.packet->points, arrived, p.packet->header.status_code,
                [](craneassist::lidar::LidarFrame&&) {});
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::span<const std::uint8_t> raw(data, size);
  control(raw);
  packet(raw);
  if (size >= 15) {  // the smallest control frame: 11 header bytes and the CRC32
    std::vector<std::uint8_t> fixed(data, data + size);
    fixed[0] = 0xAA;
    craneassist::fuzz::putLe(fixed, 2, static_cast<std::uint32_t>(size), 2);
    craneassist::fuzz::putLe(fixed, 7, lv::crc16(std::span(fixed.data(), 7)), 2);
    craneassist::fuzz::putLe(fixed, size - 4, lv::crc32(std::span(fixed.data(), size - 4)), 4);
    control(fixed);
  }
  return 0;
}
