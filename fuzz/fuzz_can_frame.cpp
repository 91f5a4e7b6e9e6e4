// libFuzzer target: a CAN frame off the bus, decoded with the shipped frame map
// (deploy/config/can.json): joystick, sensor, valve and error frames. Input: 4 bytes of
// identifier (little-endian, flags included), 1 byte of dlc, up to 8 data bytes.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstring>

#include <linux/can.h>

#include "server/can/can_socket.hpp"
#include "server/can/codec.hpp"
#include "server/can/frame_map.hpp"

namespace {
const craneassist::can::FrameMap& shippedMap() {
  static const craneassist::can::FrameMap map =
      craneassist::can::loadFrameMap(CRANEASSIST_SOURCE_DIR "/deploy/config/can.json");
  return map;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  namespace c = craneassist::can;
  if (size < 5) return 0;
  can_frame frame{};
  std::memcpy(&frame.can_id, data, 4);
  frame.can_dlc = data[4];  // any value: a driver may hand over a dlc above 8
  std::memcpy(frame.data, data + 5, std::min<std::size_t>(size - 5, sizeof frame.data));
  const c::FrameMap& map = shippedMap();
  if (frame.can_id & CAN_ERR_FLAG) {
    (void)c::decodeErrorFrame(frame);
    return 0;
  }
  (void)c::parseJ1939Id(frame.can_id);
  (void)c::decodeFrame(map, frame);
  for (int j = 0; j < static_cast<int>(map.joysticks.size()); ++j) {
    (void)c::decodeJoystick(map, j, c::kPgnBjm1, frame);
    (void)c::decodeJoystick(map, j, c::kPgnEjm1, frame);
  }
  for (int s = 0; s < static_cast<int>(map.sensors.size()); ++s) (void)c::decodeSensor(map, s, frame);
  c::ValveCommand command;
  (void)c::decodeValves(map, frame, command);
  return 0;
}
