#include "server/can/joystick_player.hpp"

#include <cctype>
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "control/crane/json_reader.hpp"

namespace craneassist::can {
namespace {

using config::fail;
using config::Reader;
using nlohmann::json;

// Tick times are k * period in floating point; an entry at 0.15 s must hold at the tick
// computed as 0.1499999...
constexpr double kTimeSlack_s = 1e-9;

std::string fmt(double v) { return Reader::fmt(v); }

}  // namespace

JoystickScript parseJoystickScript(const json& j, const std::string& path) {
  if (!j.is_array() || j.empty())
    fail(path, "must be a non-empty array of entries {\"t\", \"functions\", \"enable\"}");
  JoystickScript script;
  for (std::size_t i = 0; i < j.size(); ++i) {
    Reader r(j[i], path + "[" + std::to_string(i) + "]");
    ScriptEntry e;
    e.t_s = r.nonNegative("t");
    if (!script.empty() && !(e.t_s > script.back().t_s))
      fail(r.pathOf("t"), "must be greater than the previous entry's t (" + fmt(script.back().t_s) + ")");
    const json& functions = r.at("functions");
    if (!functions.is_array() || functions.size() != kFunctions)
      fail(r.pathOf("functions"), "must be an array of 5 numbers (slew, boom, arm, telescope, rotator)");
    for (int f = 0; f < kFunctions; ++f) {
      const std::string fp = r.pathOf("functions") + "[" + std::to_string(f) + "]";
      const double v = Reader::toNumber(functions[f], fp);
      if (v < -1.0 || v > 1.0) fail(fp, std::string("(") + kFunctionNames[f] + ") must be in [-1, 1] (got " + fmt(v) + ")");
      e.command.functions[f] = v;
    }
    e.command.enable = r.boolean("enable");
    if (r.has("mode")) e.command.mode = r.boolean("mode");
    r.finish();
    script.push_back(e);
  }
  return script;
}

JoystickScript loadJoystickScript(const std::string& file) {
  const json j = config::readJsonFile(file, "joystick script");
  try {
    return parseJoystickScript(j, "script");
  } catch (const crane::ConfigError& e) {
    throw crane::ConfigError(file + ": " + e.what());
  }
}

ScriptPlayer::ScriptPlayer(FrameMap map, JoystickScript script, double rate_hz)
    : map_(std::move(map)), script_(std::move(script)) {
  if (script_.empty()) throw std::invalid_argument("ScriptPlayer: empty script");
  if (!(rate_hz > 0) || !std::isfinite(rate_hz)) throw std::invalid_argument("ScriptPlayer: rate must be > 0");
  period_s_ = 1.0 / rate_hz;
  end_s_ = script_.back().t_s + period_s_;
  // grid ticks k * period strictly before end_s, then the final tick at end_s
  const int grid = static_cast<int>(std::ceil(end_s_ / period_s_ - 1e-6));
  ticks_ = grid + 1;
}

double ScriptPlayer::tickTime(int k) const { return k >= ticks_ - 1 ? end_s_ : k * period_s_; }

JoystickCommand ScriptPlayer::commandAt(double t_s) const {
  if (t_s >= end_s_ - kTimeSlack_s) return {};
  JoystickCommand c;
  for (const ScriptEntry& e : script_) {
    if (e.t_s > t_s + kTimeSlack_s) break;
    c = e.command;
  }
  return c;
}

std::vector<can_frame> ScriptPlayer::framesAt(double t_s) const { return encodeJoystickCommand(map_, commandAt(t_s)); }

// ---------------------------------------------------------------- keyboard

namespace {

struct FunctionKey {
  char key;
  int function;
  double direction;
};
constexpr FunctionKey kFunctionKeys[] = {
    {'a', 0, -1}, {'d', 0, +1},  // slew
    {'w', 1, +1}, {'s', 1, -1},  // boom
    {'i', 2, +1}, {'k', 2, -1},  // arm
    {'j', 3, -1}, {'l', 3, +1},  // telescope
    {'u', 4, -1}, {'o', 4, +1},  // rotator
};

}  // namespace

const char* KeyboardJoystick::keyMap() {
  return "Keys (--keyboard):\n"
         "  a / d  slew - / +          w / s  boom + / -          i / k  arm + / -\n"
         "  j / l  telescope - / +     u / o  rotator - / +\n"
         "  space  toggle enable       m      toggle mode         x      all functions neutral now\n"
         "  1..9   deflection step 0.1..0.9, 0 = 1.0 (default 0.5)\n"
         "  q      quit (Ctrl-C too); neutral frames are sent before exiting\n"
         "A key deflects its function by the step and holds it while the terminal repeats the key;\n"
         "terminals report no key release, so a function returns to neutral --hold-s after its last\n"
         "key press. Only the last key held repeats: hold one function at a time.\n";
}

KeyboardJoystick::Effect KeyboardJoystick::press(char key, double now_s) {
  const char c = static_cast<char>(std::tolower(static_cast<unsigned char>(key)));
  for (const FunctionKey& k : kFunctionKeys) {
    if (k.key != c) continue;
    value_[k.function] = k.direction * step_;
    until_s_[k.function] = now_s + hold_s_;
    return Effect::kChanged;
  }
  if (c >= '1' && c <= '9') {
    step_ = (c - '0') / 10.0;
    return Effect::kChanged;
  }
  switch (c) {
    case '0': step_ = 1.0; return Effect::kChanged;
    case ' ': enable_ = !enable_; return Effect::kChanged;
    case 'm': mode_ = !mode_; return Effect::kChanged;
    case 'x':
      value_.fill(0.0);
      until_s_.fill(0.0);
      return Effect::kChanged;
    case 'q':
    case 0x04:  // Ctrl-D: end of input in a raw terminal
      return Effect::kQuit;
    default: return Effect::kIgnored;
  }
}

JoystickCommand KeyboardJoystick::commandAt(double now_s) const {
  JoystickCommand c;
  for (int f = 0; f < kFunctions; ++f) c.functions[f] = now_s < until_s_[f] ? value_[f] : 0.0;
  c.enable = enable_;
  c.mode = mode_;
  return c;
}

std::string KeyboardJoystick::describe(double now_s) const {
  const JoystickCommand c = commandAt(now_s);
  std::string s;
  char buf[48];
  for (int f = 0; f < kFunctions; ++f) {
    std::snprintf(buf, sizeof buf, "%s %+.1f  ", kFunctionNames[f], c.functions[f] + 0.0);
    s += buf;
  }
  std::snprintf(buf, sizeof buf, "| enable %s | mode %s | step %.1f", c.enable ? "ON" : "off", c.mode ? "on" : "off",
                step_);
  return s + buf;
}

}  // namespace craneassist::can
