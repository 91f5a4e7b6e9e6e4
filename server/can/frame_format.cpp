#include "server/can/frame_format.hpp"

#include <cstdio>
#include <initializer_list>
#include <numbers>
#include <string_view>
#include <vector>

#include <linux/can/error.h>

#include "server/can/codec.hpp"

namespace craneassist::can {
namespace {

using nlohmann::json;

constexpr const char* kAxisNames[kAxes] = {"x", "y", "grip_x", "grip_y", "theta"};
constexpr const char* kJointNames[kJointSlots] = {"slew", "boom", "arm", "telescope", "rotator", "sway 1", "sway 2"};

// Joins the parts (one allocation; also keeps GCC 12's -Wrestrict false positive on
// chains of `"literal" + std::string` away).
std::string cat(std::initializer_list<std::string_view> parts) {
  std::string s;
  std::size_t n = 0;
  for (std::string_view p : parts) n += p.size();
  s.reserve(n);
  for (std::string_view p : parts) s += p;
  return s;
}

std::string printf1(const char* format, double v) {
  char buf[48];
  std::snprintf(buf, sizeof buf, format, v + 0.0);  // + 0.0: no "-0.000"
  return buf;
}

const char* stateText(TwoBit s) {
  switch (s) {
    case TwoBit::kOff: return "off";
    case TwoBit::kOn: return "on";
    case TwoBit::kError: return "error";
    case TwoBit::kNotAvailable: return "n/a";
  }
  return "?";
}

const char* stateJson(TwoBit s) { return s == TwoBit::kNotAvailable ? "not_available" : stateText(s); }

std::string hexId(const can_frame& f) {
  char buf[16];
  if (f.can_id & CAN_ERR_FLAG) std::snprintf(buf, sizeof buf, "%08X", f.can_id & CAN_ERR_MASK);
  else if (f.can_id & CAN_EFF_FLAG) std::snprintf(buf, sizeof buf, "%08X", f.can_id & CAN_EFF_MASK);
  else std::snprintf(buf, sizeof buf, "%03X", f.can_id & CAN_SFF_MASK);
  return buf;
}

std::string hexData(const can_frame& f, const char* separator) {
  std::string s;
  char buf[4];
  for (int i = 0; i < f.can_dlc && i < CAN_MAX_DLEN; ++i) {
    if (i > 0) s += separator;
    std::snprintf(buf, sizeof buf, "%02X", f.data[i]);
    s += buf;
  }
  return s;
}

const char* messageName(std::uint32_t pgn) { return pgn == kPgnBjm1 ? "BJM1" : "EJM1"; }

// The functions bound to `axis` of `joystick`, with the axis value's meaning for each.
struct Bound {
  int function;
  double value;
};
std::vector<Bound> boundTo(const FrameMap& map, int joystick, int axis, double axis_value) {
  std::vector<Bound> out;
  for (int f = 0; f < kFunctions; ++f) {
    const AxisBinding& b = map.functions[f];
    if (b.joystick == joystick && static_cast<int>(b.axis) == axis) out.push_back({f, b.sign * axis_value});
  }
  return out;
}

std::string joystickText(const FrameMap& map, const JoystickReading& r) {
  char head[64];
  std::snprintf(head, sizeof head, "joystick %d (SA 0x%02X) %s: ", r.joystick, map.joysticks[r.joystick].source_address,
                messageName(r.pgn));
  std::string s = head;
  if (!r.valid) return cat({s, "INVALID: ", r.why_invalid});
  bool first = true;
  for (int a = 0; a < kAxes; ++a) {
    if (!r.has_axis[a]) continue;
    if (!first) s += ", ";
    first = false;
    s += cat({kAxisNames[a], " ", printf1("%+.3f", r.axes[a]), " ("});
    const auto bound = boundTo(map, r.joystick, a, r.axes[a]);
    if (bound.empty()) s += "unbound";
    for (std::size_t i = 0; i < bound.size(); ++i) {
      if (i) s += ", ";
      s += cat({kFunctionNames[bound[i].function], " ", printf1("%+.3f", bound[i].value)});
    }
    s += ")";
  }
  if (r.pgn != kPgnBjm1) return s;
  s += "; buttons";
  for (int k = 0; k < kButtons; ++k) {
    s += cat({" ", std::to_string(k + 1), ":", stateText(r.buttons[k])});
    if (map.enable.joystick == r.joystick && map.enable.button == k + 1) s += "(enable)";
    if (map.mode.joystick == r.joystick && map.mode.button == k + 1) s += "(mode)";
  }
  return s;
}

std::string sensorText(const FrameMap& map, const SensorReading& r) {
  const SensorFrame& f = map.sensors[r.frame];
  char head[64];
  std::snprintf(head, sizeof head, f.extended ? "sensor %d (0x%08X): " : "sensor %d (0x%03X): ", r.frame, f.id);
  std::string s = head;
  if (!r.valid) return cat({s, "INVALID: ", r.why_invalid});
  for (std::size_t i = 0; i < f.fields.size(); ++i) {
    const SensorField& field = f.fields[i];
    const double v = r.joints[field.joint];
    if (i) s += ", ";
    s += cat({field.name, " ", printf1("%.6g", v), field.unit == "m" ? " m" : " rad"});
    if (field.unit == "deg") s += cat({" = ", printf1("%.6g", v * 180.0 / std::numbers::pi), " deg"});
    s += cat({" (joint ", std::to_string(field.joint), " ", kJointNames[field.joint], ")"});
  }
  return s;
}

std::string errorText(const Received& r) {
  std::string s = cat({"error frame: ", r.error.describe()});
  if (r.frame.can_id & CAN_ERR_CNT)
    s += cat({" (tx errors ", std::to_string(r.error.tx_error_count), ", rx errors ",
              std::to_string(r.error.rx_error_count), ")"});
  return s;
}

json joystickJson(const FrameMap& map, const JoystickReading& r) {
  json j = {{"kind", "joystick"},
            {"joystick", r.joystick},
            {"source_address", map.joysticks[r.joystick].source_address},
            {"message", messageName(r.pgn)},
            {"valid", r.valid}};
  if (!r.valid) {
    j["why_invalid"] = r.why_invalid;
    return j;
  }
  json axes = json::array();
  for (int a = 0; a < kAxes; ++a) {
    if (!r.has_axis[a]) continue;
    json functions = json::array();
    for (const Bound& b : boundTo(map, r.joystick, a, r.axes[a]))
      functions.push_back({{"function", kFunctionNames[b.function]}, {"value", b.value + 0.0}});
    axes.push_back({{"axis", kAxisNames[a]}, {"value", r.axes[a] + 0.0}, {"functions", functions}});
  }
  j["axes"] = axes;
  if (r.pgn == kPgnBjm1) {
    json buttons = json::array();
    for (TwoBit b : r.buttons) buttons.push_back(stateJson(b));
    j["buttons"] = buttons;
    if (map.enable.joystick == r.joystick) j["enable"] = stateJson(r.buttons[map.enable.button - 1]);
    if (map.mode.joystick == r.joystick) j["mode"] = stateJson(r.buttons[map.mode.button - 1]);
  }
  return j;
}

json sensorJson(const FrameMap& map, const SensorReading& r) {
  json j = {{"kind", "sensor"}, {"frame", r.frame}, {"valid", r.valid}};
  if (!r.valid) {
    j["why_invalid"] = r.why_invalid;
    return j;
  }
  json fields = json::array();
  for (const SensorField& field : map.sensors[r.frame].fields) {
    const double v = r.joints[field.joint];
    json fj = {{"name", field.name}, {"joint", field.joint}, {"value", v}, {"unit", field.unit == "m" ? "m" : "rad"}};
    if (field.unit == "deg") fj["deg"] = v * 180.0 / std::numbers::pi;
    fields.push_back(fj);
  }
  j["fields"] = fields;
  return j;
}

}  // namespace

std::string formatFrameText(const FrameMap& map, const Received& received, double stamp_s) {
  std::string s = printf1("%.6f", stamp_s);
  if (received.kind == Received::Kind::kFailure) return cat({s, " READ FAILURE: ", received.failure});
  const can_frame& f = received.frame;
  char id[16];
  std::snprintf(id, sizeof id, " %8s", hexId(f).c_str());
  s += id;
  s += cat({" [", std::to_string(f.can_dlc), "]"});
  if (f.can_dlc > 0) s += cat({" ", hexData(f, " ")});
  s += "  ";
  if (received.kind == Received::Kind::kError) return cat({s, errorText(received)});
  if (f.can_id & CAN_RTR_FLAG) return cat({s, "remote request (not decoded)"});
  const Decoded d = decodeFrame(map, f);
  switch (d.kind) {
    case FrameKind::kJoystick: return s + joystickText(map, d.joystick);
    case FrameKind::kSensor: return s + sensorText(map, d.sensor);
    case FrameKind::kUnknown: break;
  }
  return s + "not in the map";
}

json formatFrameJson(const FrameMap& map, const Received& received, double stamp_s) {
  if (received.kind == Received::Kind::kFailure)
    return {{"t", stamp_s}, {"kind", "failure"}, {"failure", received.failure}};
  const can_frame& f = received.frame;
  json head = {{"t", stamp_s},
               {"id", cat({"0x", hexId(f)})},
               {"extended", (f.can_id & CAN_EFF_FLAG) != 0},
               {"dlc", f.can_dlc},
               {"data", hexData(f, "")}};
  json body;
  if (received.kind == Received::Kind::kError) {
    const BusError& e = received.error;
    body = {{"kind", "error"},     {"error", e.describe()},         {"bus_off", e.bus_off},
            {"restarted", e.restarted}, {"error_passive", e.error_passive}, {"error_warning", e.error_warning}};
    if (f.can_id & CAN_ERR_CNT) {
      body["tx_error_count"] = e.tx_error_count;
      body["rx_error_count"] = e.rx_error_count;
    }
  } else if (f.can_id & CAN_RTR_FLAG) {
    body = {{"kind", "remote_request"}};
  } else {
    const Decoded d = decodeFrame(map, f);
    switch (d.kind) {
      case FrameKind::kJoystick: body = joystickJson(map, d.joystick); break;
      case FrameKind::kSensor: body = sensorJson(map, d.sensor); break;
      case FrameKind::kUnknown: body = {{"kind", "unknown"}, {"meaning", "not in the map"}}; break;
    }
  }
  head.update(body);
  return head;
}

}  // namespace craneassist::can
