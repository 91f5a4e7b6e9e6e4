// The operator's side for `craneassist can-sim`: a joystick timeline read from a JSON
// script and played at a fixed rate, and a keyboard that stands in for the sticks. Both
// produce JoystickCommands; encodeJoystickCommand (codec.hpp) turns them into frames.
// No clocks and no I/O here: times are seconds passed in by the caller.
#pragma once

#include <array>
#include <string>
#include <vector>

#include <linux/can.h>
#include <nlohmann/json.hpp>

#include "server/can/codec.hpp"
#include "server/can/frame_map.hpp"

namespace craneassist::can {

// [{"t": 0, "functions": [slew, boom, arm, telescope, rotator], "enable": true, "mode": false}, ...]
// Each entry holds from its time `t` (s, >= 0, strictly increasing) until the next one;
// functions in [-1, 1]; "enable" is required (a forgotten enable must not be read as held),
// "mode" is optional (default false); unknown fields are refused.
struct ScriptEntry {
  double t_s = 0;
  JoystickCommand command;
};
using JoystickScript = std::vector<ScriptEntry>;

// Throws crane::ConfigError naming the entry and field, e.g. "script[2].functions[1]: must be in [-1, 1] (got 1.5)".
JoystickScript parseJoystickScript(const nlohmann::json& j, const std::string& path = "script");
// Errors are prefixed with the file name.
JoystickScript loadJoystickScript(const std::string& file);

// Plays a script on the tick grid t_k = k / rate_hz. Before the first entry the sticks are
// neutral with enable released; the last entry holds for one period after its time; the
// final tick, at end_s(), is neutral with enable released.
class ScriptPlayer {
 public:
  // Throws std::invalid_argument on an empty script or a rate that is not > 0.
  ScriptPlayer(FrameMap map, JoystickScript script, double rate_hz);

  double period_s() const { return period_s_; }
  // The last entry's time plus one period: the time of the final, neutral tick.
  double end_s() const { return end_s_; }
  // Number of ticks, the final neutral one included.
  int ticks() const { return ticks_; }
  // k / rate_hz for the grid ticks before end_s(), end_s() for the last.
  double tickTime(int k) const;
  // The command holding at script time t_s.
  JoystickCommand commandAt(double t_s) const;
  // The joystick frames for commandAt(t_s).
  std::vector<can_frame> framesAt(double t_s) const;
  const FrameMap& map() const { return map_; }

 private:
  FrameMap map_;
  JoystickScript script_;
  double period_s_;
  double end_s_;
  int ticks_;
};

// Keys to sticks. A terminal reports key presses (and the auto-repeat of a held key) but
// never a release, so a function deflected by a key returns to neutral hold_s after that
// function's last key press: holding a key keeps the function deflected through the
// terminal's auto-repeat, letting go of it returns it to neutral.
//   a / d   slew  - / +        w / s   boom  + / -        i / k   arm  + / -
//   j / l   telescope - / +    u / o   rotator - / +
//   space   toggle enable      m       toggle mode        x       all functions neutral now
//   1 .. 9  deflection step 0.1 .. 0.9, 0 = 1.0 (default 0.5)      q       quit
// Upper case is the same as lower case.
class KeyboardJoystick {
 public:
  enum class Effect { kIgnored, kChanged, kQuit };

  explicit KeyboardJoystick(double hold_s = 0.5) : hold_s_(hold_s) {}
  Effect press(char key, double now_s);
  JoystickCommand commandAt(double now_s) const;
  double step() const { return step_; }
  // One status line: each function's deflection, enable, mode, step.
  std::string describe(double now_s) const;
  // The key map as printed by --help and in the README.
  static const char* keyMap();

 private:
  double hold_s_;
  double step_ = 0.5;
  std::array<double, kFunctions> value_{};
  std::array<double, kFunctions> until_s_{};
  bool enable_ = false;
  bool mode_ = false;
};

}  // namespace craneassist::can
