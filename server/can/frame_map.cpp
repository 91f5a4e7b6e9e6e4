#include "server/can/frame_map.hpp"

#include <cmath>
#include <set>

#include <linux/can.h>

#include "control/crane/json_reader.hpp"

namespace craneassist::can {
namespace {

using config::fail;
using config::Reader;
using nlohmann::json;

int integer(Reader& r, const std::string& key, long lo, long hi) {
  const json& v = r.at(key);
  if (!v.is_number_integer() && !v.is_number_unsigned())
    fail(r.pathOf(key), "must be an integer");
  long x = v.get<long>();
  if (x < lo || x > hi)
    fail(r.pathOf(key), "must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "] (got " + std::to_string(x) + ")");
  return static_cast<int>(x);
}

std::uint32_t frameId(Reader& r, bool extended) {
  // ids are written as integers or as "0x..." strings
  const json& v = r.at("id");
  long long id = -1;
  if (v.is_string()) {
    try {
      std::size_t used = 0;
      id = std::stoll(v.get<std::string>(), &used, 0);
      if (used != v.get<std::string>().size()) id = -1;
    } catch (...) {
      id = -1;
    }
    if (id < 0) fail(r.pathOf("id"), "must be an integer or a \"0x...\" string");
  } else if (v.is_number_integer() || v.is_number_unsigned()) {
    id = v.get<long long>();
  } else {
    fail(r.pathOf("id"), "must be an integer or a \"0x...\" string");
  }
  long long max = extended ? CAN_EFF_MASK : CAN_SFF_MASK;
  if (id < 0 || id > max) fail(r.pathOf("id"), std::string("out of range for a ") + (extended ? "29" : "11") + "-bit id");
  return static_cast<std::uint32_t>(id);
}

Axis parseAxis(const std::string& s, const std::string& path) {
  if (s == "x") return Axis::kX;
  if (s == "y") return Axis::kY;
  if (s == "grip_x") return Axis::kGripX;
  if (s == "grip_y") return Axis::kGripY;
  if (s == "theta") return Axis::kTheta;
  fail(path, "unknown axis \"" + s + "\" (x, y, grip_x, grip_y, theta)");
}

Function parseFunction(const std::string& s, const std::string& path) {
  for (int i = 0; i < kFunctions; ++i)
    if (s == kFunctionNames[i]) return static_cast<Function>(i);
  fail(path, "unknown function \"" + s + "\" (slew, boom, arm, telescope, rotator)");
}

ButtonBinding parseButton(const json& j, const std::string& path) {
  Reader r(j, path);
  ButtonBinding b;
  b.joystick = integer(r, "joystick", 0, kJoysticks - 1);
  b.button = integer(r, "button", 1, kButtons);
  return b;
}

SensorFrame parseSensor(const json& j, const std::string& path) {
  Reader r(j, path);
  SensorFrame f;
  f.extended = r.boolean("extended");
  f.id = frameId(r, f.extended);
  f.dlc = integer(r, "dlc", 1, 8);
  const json& fields = r.at("fields");
  if (!fields.is_array() || fields.empty()) fail(r.pathOf("fields"), "must be a non-empty array");
  for (std::size_t i = 0; i < fields.size(); ++i) {
    std::string fp = r.pathOf("fields") + "[" + std::to_string(i) + "]";
    Reader fr(fields[i], fp);
    SensorField s;
    s.name = fr.string("name");
    s.start_byte = integer(fr, "start_byte", 0, 7);
    s.length = integer(fr, "length", 1, 4);
    if (s.length == 3) fail(fr.pathOf("length"), "must be 1, 2 or 4");
    if (s.start_byte + s.length > f.dlc) fail(fr.pathOf("start_byte"), "field extends past the frame's dlc");
    s.is_signed = fr.boolean("signed");
    s.scale = fr.number("scale");
    if (s.scale == 0) fail(fr.pathOf("scale"), "must be non-zero");
    s.offset = fr.number("offset");
    s.unit = fr.string("unit");
    if (s.unit != "rad" && s.unit != "deg" && s.unit != "m") fail(fr.pathOf("unit"), "must be \"rad\", \"deg\" or \"m\"");
    s.joint = integer(fr, "joint", 0, kJointSlots - 1);
    f.fields.push_back(s);
  }
  return f;
}

ValveFrame parseValve(const json& j, const std::string& path) {
  Reader r(j, path);
  ValveFrame f;
  f.extended = r.boolean("extended");
  f.id = frameId(r, f.extended);
  f.dlc = integer(r, "dlc", 2, 8);
  f.full_scale = integer(r, "full_scale", 1, 32767);
  const json& secs = r.at("sections");
  if (!secs.is_array() || secs.empty()) fail(r.pathOf("sections"), "must be a non-empty array");
  for (std::size_t i = 0; i < secs.size(); ++i) {
    std::string sp = r.pathOf("sections") + "[" + std::to_string(i) + "]";
    Reader sr(secs[i], sp);
    ValveSection s;
    s.function = parseFunction(sr.string("function"), sr.pathOf("function"));
    s.start_byte = integer(sr, "start_byte", 0, 6);
    if (s.start_byte + 2 > f.dlc) fail(sr.pathOf("start_byte"), "section extends past the frame's dlc");
    f.sections.push_back(s);
  }
  return f;
}

}  // namespace

FrameMap parseFrameMap(const json& j, const std::string& path) {
  Reader r(j, path);
  FrameMap m;
  m.interface_name = r.string("interface");
  if (m.interface_name.empty() || m.interface_name.size() >= 16)
    fail(r.pathOf("interface"), "must be 1..15 characters (IFNAMSIZ)");

  {
    Reader jr(r.at("joystick"), r.pathOf("joystick"));
    const json& sa = jr.at("source_addresses");
    if (!sa.is_array() || sa.size() != kJoysticks) fail(jr.pathOf("source_addresses"), "must be an array of 2 integers");
    for (int i = 0; i < kJoysticks; ++i) {
      std::string p = jr.pathOf("source_addresses") + "[" + std::to_string(i) + "]";
      if (!sa[i].is_number_integer() || sa[i].get<long>() < 0 || sa[i].get<long>() > 253)
        fail(p, "must be an integer source address in [0, 253]");
      m.joysticks[i].source_address = static_cast<std::uint8_t>(sa[i].get<long>());
    }
    if (m.joysticks[0].source_address == m.joysticks[1].source_address)
      fail(jr.pathOf("source_addresses"), "the two joysticks must have different source addresses");
    m.neutral_tolerance_counts = integer(jr, "neutral_tolerance_counts", 0, 200);
    Reader fr(jr.at("functions"), jr.pathOf("functions"));
    for (int f = 0; f < kFunctions; ++f) {
      Reader br(fr.at(kFunctionNames[f]), fr.pathOf(kFunctionNames[f]));
      AxisBinding b;
      b.joystick = integer(br, "joystick", 0, kJoysticks - 1);
      b.axis = parseAxis(br.string("axis"), br.pathOf("axis"));
      b.sign = br.number("sign");
      if (b.sign != 1.0 && b.sign != -1.0) fail(br.pathOf("sign"), "must be 1 or -1");
      m.functions[f] = b;
    }
    m.enable = parseButton(jr.at("enable_button"), jr.pathOf("enable_button"));
    m.mode = parseButton(jr.at("mode_button"), jr.pathOf("mode_button"));
    if (m.enable.joystick == m.mode.joystick && m.enable.button == m.mode.button)
      fail(jr.pathOf("mode_button"), "must differ from enable_button");
  }

  const json& sensors = r.at("sensors");
  if (!sensors.is_array()) fail(r.pathOf("sensors"), "must be an array");
  for (std::size_t i = 0; i < sensors.size(); ++i)
    m.sensors.push_back(parseSensor(sensors[i], r.pathOf("sensors") + "[" + std::to_string(i) + "]"));

  {
    Reader vr(r.at("valves"), r.pathOf("valves"));
    m.valve_period_s = vr.positive("period_s");
    const json& frames = vr.at("frames");
    if (!frames.is_array() || frames.empty()) fail(vr.pathOf("frames"), "must be a non-empty array");
    for (std::size_t i = 0; i < frames.size(); ++i)
      m.valves.push_back(parseValve(frames[i], vr.pathOf("frames") + "[" + std::to_string(i) + "]"));
    std::set<int> seen;
    for (const auto& f : m.valves)
      for (const auto& s : f.sections)
        if (!seen.insert(static_cast<int>(s.function)).second)
          fail(vr.pathOf("frames"), std::string("function \"") + kFunctionNames[static_cast<int>(s.function)] + "\" has two valve sections");
  }

  {
    Reader tr(r.at("timeouts"), r.pathOf("timeouts"));
    m.joystick_timeout_s = tr.positive("joystick_timeout_s");
    m.sensor_timeout_s = tr.positive("sensor_timeout_s");
    m.valve_controller_timeout_s = tr.positive("valve_controller_timeout_s");
    if (m.valve_controller_timeout_s < 2 * m.valve_period_s) {
      fail(tr.pathOf("valve_controller_timeout_s"), "must be at least two valve periods (valves.period_s " +
                                                        std::to_string(m.valve_period_s) + " s): one late frame must not close the spools");
    }
  }
  r.finish();
  return m;
}

FrameMap loadFrameMap(const std::string& file) {
  const nlohmann::json j = config::readJsonFile(file, "CAN frame map");
  try {
    return parseFrameMap(j, "can");
  } catch (const crane::ConfigError& e) {
    throw crane::ConfigError(file + ": " + e.what());
  }
}

}  // namespace craneassist::can
