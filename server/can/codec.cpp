#include "server/can/codec.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace craneassist::can {

std::uint32_t j1939Id(const J1939Id& id) {
  return (static_cast<std::uint32_t>(id.priority & 0x7) << 26) | ((id.pgn & 0x3FFFF) << 8) | id.source_address;
}

std::optional<J1939Id> parseJ1939Id(std::uint32_t can_id) {
  if (!(can_id & CAN_EFF_FLAG) || (can_id & (CAN_RTR_FLAG | CAN_ERR_FLAG))) return std::nullopt;
  std::uint32_t id = can_id & CAN_EFF_MASK;
  J1939Id out;
  out.priority = static_cast<int>((id >> 26) & 0x7);
  std::uint32_t pf = (id >> 16) & 0xFF;
  out.pgn = (id >> 8) & 0x3FFFF;
  if (pf < 240) out.pgn &= 0x3FF00;  // PDU1: the low byte is a destination address, not part of the PGN
  out.source_address = static_cast<std::uint8_t>(id & 0xFF);
  return out;
}

namespace {

// Axis k of a joystick message occupies two bytes at `at`:
//   byte at:   bits 1-2 neutral status, 3-4 negative (left/back) status,
//              5-6 positive (right/forward) status, 7-8 position bits 0-1
//   byte at+1: position bits 2-9
// Position: 10 bits, 0..1000 = 0..100 % deflection in the direction the status names.
bool decodeAxis(const std::uint8_t* b, int tolerance, double& value, std::string& why) {
  auto neutral = static_cast<TwoBit>(b[0] & 0x3);
  auto negative = static_cast<TwoBit>((b[0] >> 2) & 0x3);
  auto positive = static_cast<TwoBit>((b[0] >> 4) & 0x3);
  int position = ((b[0] >> 6) & 0x3) | (b[1] << 2);
  for (auto [s, name] : {std::pair{neutral, "neutral"}, {negative, "negative"}, {positive, "positive"}}) {
    if (s == TwoBit::kError) { why = std::string(name) + " status is error"; return false; }
    if (s == TwoBit::kNotAvailable) { why = std::string(name) + " status is not available"; return false; }
  }
  if (position > 1000) { why = "position " + std::to_string(position) + " counts > 1000"; return false; }
  int on = (neutral == TwoBit::kOn) + (negative == TwoBit::kOn) + (positive == TwoBit::kOn);
  if (on != 1) { why = "status bits inconsistent (" + std::to_string(on) + " of neutral/negative/positive set)"; return false; }
  if (neutral == TwoBit::kOn) {
    if (position > tolerance) { why = "neutral set but position " + std::to_string(position) + " counts"; return false; }
    value = 0.0;
    return true;
  }
  value = (negative == TwoBit::kOn ? -1.0 : 1.0) * position / 1000.0;
  return true;
}

std::int64_t readLe(const std::uint8_t* b, int length, bool is_signed) {
  std::uint32_t u = 0;
  for (int i = 0; i < length; ++i) u |= static_cast<std::uint32_t>(b[i]) << (8 * i);
  if (!is_signed) return u;
  int bits = 8 * length;
  if (bits < 32 && (u & (1u << (bits - 1)))) return static_cast<std::int64_t>(u) - (std::int64_t{1} << bits);
  return static_cast<std::int32_t>(u);
}

}  // namespace

JoystickReading decodeJoystick(const FrameMap& map, int joystick, std::uint32_t pgn, const can_frame& frame) {
  JoystickReading r;
  r.joystick = joystick;
  r.pgn = pgn;
  r.buttons.fill(TwoBit::kNotAvailable);
  if (frame.can_dlc != 8) { r.why_invalid = "dlc " + std::to_string(frame.can_dlc) + " (expected 8)"; return r; }
  const int first = pgn == kPgnBjm1 ? 0 : 2;
  const int count = pgn == kPgnBjm1 ? 2 : 3;
  static constexpr const char* kNames[kAxes] = {"x", "y", "grip_x", "grip_y", "theta"};
  for (int k = 0; k < count; ++k) {
    std::string why;
    double v = 0;
    if (!decodeAxis(&frame.data[2 * k], map.neutral_tolerance_counts, v, why)) {
      r.why_invalid = std::string("axis ") + kNames[first + k] + ": " + why;
      return r;
    }
    r.axes[first + k] = v;
    r.has_axis[first + k] = true;
  }
  if (pgn == kPgnBjm1) {
    // bytes 6..8 (index 5..7): buttons 4,3,2,1 | 8,7,6,5 | 12,11,10,9 from bits 1-2 up, so
    // button 1 is in bits 7-8 of byte 6.
    for (int k = 0; k < kButtons; ++k) {
      int byte = 5 + k / 4;
      int shift = 6 - 2 * (k % 4);
      r.buttons[k] = static_cast<TwoBit>((frame.data[byte] >> shift) & 0x3);
    }
  }
  r.valid = true;
  return r;
}

SensorReading decodeSensor(const FrameMap& map, int index, const can_frame& frame) {
  SensorReading r;
  r.frame = index;
  const SensorFrame& f = map.sensors[index];
  if (frame.can_dlc != f.dlc) {
    r.why_invalid = "dlc " + std::to_string(frame.can_dlc) + " (expected " + std::to_string(f.dlc) + ")";
    return r;
  }
  for (const SensorField& field : f.fields) {
    const std::uint8_t* b = &frame.data[field.start_byte];
    // J1939 reserves the top of the unsigned range: all ones = not available, the next = error.
    if (!field.is_signed) {
      std::uint32_t raw = static_cast<std::uint32_t>(readLe(b, field.length, false));
      std::uint32_t all = field.length == 4 ? 0xFFFFFFFFu : ((1u << (8 * field.length)) - 1);
      if (raw == all) { r.why_invalid = field.name + ": not available"; return r; }
      if (raw == all - 1) { r.why_invalid = field.name + ": error"; return r; }
    }
    double v = static_cast<double>(readLe(b, field.length, field.is_signed)) * field.scale + field.offset;
    if (field.unit == "deg") v *= std::numbers::pi / 180.0;
    r.joints[field.joint] = v;
    r.has_joint[field.joint] = true;
  }
  r.valid = true;
  return r;
}

can_frame encodeSensor(const FrameMap& map, int index, const std::array<double, kJointSlots>& joints) {
  const SensorFrame& f = map.sensors[index];
  can_frame frame{};
  frame.can_id = f.id | (f.extended ? CAN_EFF_FLAG : 0);
  frame.can_dlc = static_cast<std::uint8_t>(f.dlc);
  std::fill(std::begin(frame.data), std::end(frame.data), 0xFF);
  for (const SensorField& field : f.fields) {
    double v = joints[field.joint];
    if (!std::isfinite(v)) v = field.offset;  // never a code the decoder reads as a value
    if (field.unit == "deg") v *= 180.0 / std::numbers::pi;
    const double counts = std::round((v - field.offset) / field.scale);
    const int bits = 8 * field.length;
    // The unsigned range's top two codes mean "not available" and "error": never sent here.
    const double lo = field.is_signed ? -std::ldexp(1.0, bits - 1) : 0.0;
    const double hi = field.is_signed ? std::ldexp(1.0, bits - 1) - 1 : std::ldexp(1.0, bits) - 3;
    const auto raw = static_cast<std::int64_t>(std::clamp(counts, lo, hi));
    const auto u = static_cast<std::uint64_t>(raw);
    for (int i = 0; i < field.length; ++i) frame.data[field.start_byte + i] = static_cast<std::uint8_t>(u >> (8 * i));
  }
  return frame;
}

int decodeValves(const FrameMap& map, const can_frame& frame, ValveCommand& command) {
  const bool extended = frame.can_id & CAN_EFF_FLAG;
  const std::uint32_t id = frame.can_id & (extended ? CAN_EFF_MASK : CAN_SFF_MASK);
  for (std::size_t i = 0; i < map.valves.size(); ++i) {
    const ValveFrame& f = map.valves[i];
    if (f.extended != extended || f.id != id) continue;
    if (frame.can_dlc != f.dlc) return -1;
    for (const ValveSection& s : f.sections) {
      const auto bits = static_cast<std::uint16_t>(frame.data[s.start_byte] | (frame.data[s.start_byte + 1] << 8));
      command.spool[static_cast<int>(s.function)] = static_cast<std::int16_t>(bits) / static_cast<double>(f.full_scale);
    }
    return static_cast<int>(i);
  }
  return -1;
}

Decoded decodeFrame(const FrameMap& map, const can_frame& frame) {
  Decoded d;
  const bool extended = frame.can_id & CAN_EFF_FLAG;
  const std::uint32_t id = frame.can_id & (extended ? CAN_EFF_MASK : CAN_SFF_MASK);
  for (std::size_t i = 0; i < map.sensors.size(); ++i) {
    if (map.sensors[i].extended == extended && map.sensors[i].id == id) {
      d.kind = FrameKind::kSensor;
      d.sensor = decodeSensor(map, static_cast<int>(i), frame);
      return d;
    }
  }
  if (auto j = parseJ1939Id(frame.can_id); j && (j->pgn == kPgnBjm1 || j->pgn == kPgnEjm1)) {
    for (int k = 0; k < kJoysticks; ++k) {
      if (map.joysticks[k].source_address == j->source_address) {
        d.kind = FrameKind::kJoystick;
        d.joystick = decodeJoystick(map, k, j->pgn, frame);
        return d;
      }
    }
  }
  return d;
}

std::vector<can_frame> encodeValves(const FrameMap& map, const ValveCommand& command) {
  std::vector<can_frame> out;
  out.reserve(map.valves.size());
  for (const ValveFrame& f : map.valves) {
    can_frame frame{};
    frame.can_id = f.id | (f.extended ? CAN_EFF_FLAG : 0);
    frame.can_dlc = static_cast<std::uint8_t>(f.dlc);
    for (const ValveSection& s : f.sections) {
      double u = command.spool[static_cast<int>(s.function)];
      if (!std::isfinite(u)) u = 0.0;  // never command from a NaN
      u = std::clamp(u, -1.0, 1.0);
      auto raw = static_cast<std::int16_t>(std::lround(u * f.full_scale));
      auto bits = static_cast<std::uint16_t>(raw);
      frame.data[s.start_byte] = static_cast<std::uint8_t>(bits & 0xFF);
      frame.data[s.start_byte + 1] = static_cast<std::uint8_t>(bits >> 8);
    }
    out.push_back(frame);
  }
  return out;
}

namespace {

// The inverse of decodeAxis: two bytes at `b`.
void encodeAxis(double value, std::uint8_t* b) {
  if (!std::isfinite(value)) value = 0.0;
  value = std::clamp(value, -1.0, 1.0);
  const int position = static_cast<int>(std::lround(std::abs(value) * 1000.0));
  const auto on = static_cast<std::uint8_t>(TwoBit::kOn);
  std::uint8_t status = 0;
  if (position == 0) status = on;              // neutral
  else if (value < 0) status = on << 2;        // negative
  else status = on << 4;                       // positive
  b[0] = static_cast<std::uint8_t>(status | ((position & 0x3) << 6));
  b[1] = static_cast<std::uint8_t>(position >> 2);
}

}  // namespace

int messageSlot(Axis a) { return static_cast<int>(a) < 2 ? 0 : 1; }

can_frame encodeJoystick(const FrameMap& map, int joystick, std::uint32_t pgn, const JoystickMessage& body) {
  can_frame f{};
  f.can_id = CAN_EFF_FLAG | j1939Id({3, pgn, map.joysticks[joystick].source_address});
  f.can_dlc = 8;
  std::fill(std::begin(f.data), std::end(f.data), std::uint8_t{0xFF});
  const int first = pgn == kPgnBjm1 ? 0 : 2;
  const int count = pgn == kPgnBjm1 ? 2 : 3;
  for (int k = 0; k < count; ++k) encodeAxis(body.axes[first + k], &f.data[2 * k]);
  if (pgn == kPgnBjm1) {
    // as decoded: button k+1 in byte 5 + k/4 (index), bits from the top down
    for (int byte = 5; byte < 8; ++byte) f.data[byte] = 0;
    for (int k = 0; k < kButtons; ++k) {
      const int byte = 5 + k / 4;
      const int shift = 6 - 2 * (k % 4);
      f.data[byte] |= static_cast<std::uint8_t>((static_cast<int>(body.buttons[k]) & 0x3) << shift);
    }
  }
  return f;
}

std::vector<can_frame> encodeJoystickCommand(const FrameMap& map, const JoystickCommand& command) {
  // which messages of which joystick are needed (the rule CanLink's staleness check uses)
  std::array<std::array<bool, 2>, kJoysticks> needed{};
  std::array<std::array<JoystickMessage, 2>, kJoysticks> body{};
  std::array<std::array<bool, kAxes>, kJoysticks> axis_set{};
  for (int f = 0; f < kFunctions; ++f) {
    const AxisBinding& b = map.functions[f];
    const int axis = static_cast<int>(b.axis);
    needed[b.joystick][messageSlot(b.axis)] = true;
    if (axis_set[b.joystick][axis]) continue;  // first binding of a shared axis wins
    axis_set[b.joystick][axis] = true;
    body[b.joystick][messageSlot(b.axis)].axes[axis] = b.sign * command.functions[f];
  }
  needed[map.enable.joystick][0] = true;
  needed[map.mode.joystick][0] = true;
  const auto on = [](bool held) { return held ? TwoBit::kOn : TwoBit::kOff; };
  body[map.enable.joystick][0].buttons[map.enable.button - 1] = on(command.enable);
  body[map.mode.joystick][0].buttons[map.mode.button - 1] = on(command.mode);

  std::vector<can_frame> out;
  for (int slot = 0; slot < 2; ++slot)
    for (int k = 0; k < kJoysticks; ++k)
      if (needed[k][slot]) out.push_back(encodeJoystick(map, k, slot == 0 ? kPgnBjm1 : kPgnEjm1, body[k][slot]));
  return out;
}

std::vector<can_filter> receiveFilters(const FrameMap& map) {
  std::vector<can_filter> out;
  // joystick PGNs: match PGN and source address, any priority
  const std::uint32_t pgn_sa_mask = (0x3FFFFu << 8) | 0xFF;
  for (const auto& js : map.joysticks)
    for (std::uint32_t pgn : {kPgnBjm1, kPgnEjm1})
      out.push_back({CAN_EFF_FLAG | j1939Id({0, pgn, js.source_address}), CAN_EFF_FLAG | CAN_RTR_FLAG | pgn_sa_mask});
  for (const auto& s : map.sensors)
    out.push_back({s.id | (s.extended ? CAN_EFF_FLAG : 0u),
                   CAN_EFF_FLAG | CAN_RTR_FLAG | (s.extended ? CAN_EFF_MASK : CAN_SFF_MASK)});
  return out;
}

std::vector<can_filter> valveFilters(const FrameMap& map) {
  std::vector<can_filter> out;
  for (const auto& v : map.valves)
    out.push_back({v.id | (v.extended ? CAN_EFF_FLAG : 0u),
                   CAN_EFF_FLAG | CAN_RTR_FLAG | (v.extended ? CAN_EFF_MASK : CAN_SFF_MASK)});
  return out;
}

}  // namespace craneassist::can
