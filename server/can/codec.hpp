// Decoding of CAN frames into typed readings, and encoding of valve commands, with the
// frame map. Real-time path: no exceptions, no allocation beyond the returned values;
// an input that fails any check is returned with valid == false and the reason.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <linux/can.h>

#include "server/can/frame_map.hpp"

namespace craneassist::can {

// 29-bit J1939 identifier: priority (3 bits), PGN (18 bits), source address (8 bits).
struct J1939Id {
  int priority = 3;
  std::uint32_t pgn = 0;
  std::uint8_t source_address = 0;
};
std::uint32_t j1939Id(const J1939Id& id);                  // without CAN_EFF_FLAG
std::optional<J1939Id> parseJ1939Id(std::uint32_t can_id);  // nullopt unless CAN_EFF_FLAG set

// J1939 2-bit states.
enum class TwoBit : std::uint8_t { kOff = 0, kOn = 1, kError = 2, kNotAvailable = 3 };

struct JoystickReading {
  int joystick = -1;       // index into FrameMap::joysticks
  std::uint32_t pgn = 0;   // kPgnBjm1 or kPgnEjm1
  std::array<double, kAxes> axes{};  // [-1, 1]; only the axes of `pgn` are set
  std::array<bool, kAxes> has_axis{};
  std::array<TwoBit, kButtons> buttons{};  // BJM1 only; button k at index k-1
  bool valid = false;
  std::string why_invalid;
};

struct SensorReading {
  int frame = -1;  // index into FrameMap::sensors
  std::array<double, kJointSlots> joints{};  // SI: rad or m
  std::array<bool, kJointSlots> has_joint{};
  bool valid = false;
  std::string why_invalid;
};

// Normalised spool command per function in [-1, 1] (values outside are clipped).
struct ValveCommand {
  std::array<double, kFunctions> spool{};
};

enum class FrameKind { kJoystick, kSensor, kUnknown };
struct Decoded {
  FrameKind kind = FrameKind::kUnknown;
  JoystickReading joystick;
  SensorReading sensor;
};

// Decodes one data frame (not an error frame) with the map.
Decoded decodeFrame(const FrameMap& map, const can_frame& frame);
// Decodes a joystick message body (BJM1 or EJM1) from the given joystick.
// Which of a joystick's two messages carries the axis: 0 for the stick's X and Y (BJM1),
// 1 for the grip's axes and the rotation (EJM1).
int messageSlot(Axis a);

JoystickReading decodeJoystick(const FrameMap& map, int joystick, std::uint32_t pgn, const can_frame& frame);
SensorReading decodeSensor(const FrameMap& map, int sensor_frame, const can_frame& frame);
// The inverse of decodeSensor, for the machine's side of the bus (a simulated crane, a
// benchmark): map.sensors[sensor_frame] with each field's joint from `joints` (SI), rounded
// to the field's counts and clipped to its range; the unsigned range's top two codes (not
// available, error) are never sent, a NaN goes out as the field's offset. Bytes no field
// covers are 0xFF.
can_frame encodeSensor(const FrameMap& map, int sensor_frame, const std::array<double, kJointSlots>& joints);
// One frame per entry of map.valves.
std::vector<can_frame> encodeValves(const FrameMap& map, const ValveCommand& command);
// The inverse of encodeValves, for the valve controller's side: a frame of map.valves sets
// the spools of its sections in `command` (others untouched) and returns the entry's index;
// any other frame, or one with the wrong dlc, returns -1 and changes nothing.
int decodeValves(const FrameMap& map, const can_frame& frame, ValveCommand& command);

// The body of one joystick message as decodeJoystick returns it: raw axis values (before
// any binding's sign) and button states.
struct JoystickMessage {
  std::array<double, kAxes> axes{};        // [-1, 1]; only the axes of the message's pgn are encoded
  std::array<TwoBit, kButtons> buttons{};  // BJM1 only; button k at index k-1
};
// The inverse of decodeJoystick: BJM1 or EJM1 from map.joysticks[joystick], priority 3.
// An axis is clipped to [-1, 1] and rounded to 1/1000 (the 10-bit position's counts); zero
// counts (and NaN) are sent as neutral. Bytes the message does not define (BJM1 byte 5,
// EJM1 bytes 7-8) are 0xFF (not available).
can_frame encodeJoystick(const FrameMap& map, int joystick, std::uint32_t pgn, const JoystickMessage& body);

// What an operator does with the sticks, in map terms: the five functions (sign applied,
// as CanLink::operatorInput reports them) and the enable and mode buttons.
struct JoystickCommand {
  std::array<double, kFunctions> functions{};  // [-1, 1], in the order of the actuated joints
  bool enable = false;
  bool mode = false;
};
// The joystick frames that make CanLink::operatorInput() read `command`: the inverse of the
// map's bindings (joystick, axis, sign; enable and mode buttons, other buttons off). One
// BJM1 per joystick that a binding or button uses, then one EJM1 per joystick with a bound
// grip_x, grip_y or theta axis. Two functions bound to one axis cannot both be expressed:
// the axis carries the first of them (in function order).
std::vector<can_frame> encodeJoystickCommand(const FrameMap& map, const JoystickCommand& command);

// CAN ids to pass the receive filter: the joystick PGNs from both source addresses and
// every sensor frame.
std::vector<can_filter> receiveFilters(const FrameMap& map);
// The machine's side: the map's valve frames.
std::vector<can_filter> valveFilters(const FrameMap& map);

}  // namespace craneassist::can
