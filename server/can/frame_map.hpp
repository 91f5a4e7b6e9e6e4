// The CAN frame map (deploy/config/can.json): which frames carry the joysticks, the joint
// sensors and the valve commands, and the timeouts. Parsed and validated at the boundary;
// every error names the field.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace craneassist::can {

// J1939 joystick messages (SAE J1939-71 style).
inline constexpr std::uint32_t kPgnBjm1 = 64982;  // 0xFDD6, Basic Joystick Message 1
inline constexpr std::uint32_t kPgnEjm1 = 64983;  // 0xFDD7, Extended Joystick Message 1

// Axes of one joystick: BJM1 carries x and y, EJM1 carries grip_x, grip_y and theta.
enum class Axis : int { kX = 0, kY = 1, kGripX = 2, kGripY = 3, kTheta = 4 };
inline constexpr int kAxes = 5;
inline constexpr int kButtons = 12;  // BJM1 bytes 6..8, four 2-bit states each
inline constexpr int kJoysticks = 2;

// The five operator functions, in the order of the actuated joints.
enum class Function : int { kSlew = 0, kBoom = 1, kArm = 2, kTelescope = 3, kRotator = 4 };
inline constexpr int kFunctions = 5;
inline constexpr std::array<const char*, kFunctions> kFunctionNames{"slew", "boom", "arm", "telescope", "rotator"};

struct AxisBinding {
  int joystick = 0;  // index into FrameMap::joysticks
  Axis axis = Axis::kX;
  double sign = 1.0;  // +1 or -1
};

struct ButtonBinding {
  int joystick = 0;
  int button = 1;  // 1..12, J1939 numbering
};

struct JoystickSource {
  std::uint8_t source_address = 0;
};

// One field of a sensor frame: value = raw * scale + offset, in `unit`.
struct SensorField {
  std::string name;
  int start_byte = 0;  // 0..7
  int length = 2;      // bytes: 1, 2 or 4, little-endian
  bool is_signed = false;
  double scale = 1.0;
  double offset = 0.0;
  std::string unit;  // "rad", "m", "deg" (deg is converted to rad on decode)
  int joint = 0;     // joint index 0..kJointSlots-1 (crane::kJoints)
};
inline constexpr int kJointSlots = 7;

struct SensorFrame {
  std::uint32_t id = 0;  // 29-bit if extended, else 11-bit
  bool extended = true;
  int dlc = 8;
  std::vector<SensorField> fields;
};

// One valve section inside a command frame: int16 little-endian at start_byte,
// spool command u in [-1, 1] → round(u * full_scale).
struct ValveSection {
  Function function = Function::kSlew;
  int start_byte = 0;
};

struct ValveFrame {
  std::uint32_t id = 0;
  bool extended = true;
  int dlc = 8;
  int full_scale = 32000;
  std::vector<ValveSection> sections;
};

struct FrameMap {
  std::string interface_name = "can0";
  std::array<JoystickSource, kJoysticks> joysticks{};
  std::array<AxisBinding, kFunctions> functions{};
  ButtonBinding enable{};
  ButtonBinding mode{};
  int neutral_tolerance_counts = 20;  // |position| allowed while the neutral bit is set
  std::vector<SensorFrame> sensors;
  std::vector<ValveFrame> valves;
  double valve_period_s = 0.02;
  double joystick_timeout_s = 0.2;
  double sensor_timeout_s = 0.2;
  // The valve controller's own command timeout: no valve frame for this long and it closes
  // every spool. Set in the controller itself; written here so that the simulated machine
  // applies the same (timeouts.valve_controller_timeout_s, at least two valve periods).
  double valve_controller_timeout_s = 0.1;
};

// Throws crane::ConfigError naming the field (e.g. "can.valves[0].sections[1].start_byte").
FrameMap parseFrameMap(const nlohmann::json& j, const std::string& path = "can");
FrameMap loadFrameMap(const std::string& file);

}  // namespace craneassist::can
