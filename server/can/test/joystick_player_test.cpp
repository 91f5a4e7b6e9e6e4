// The operator's side of can-sim (joystick_player.hpp): script validation, the player's
// commands and frames tick by tick, the keyboard map.
#include <array>
#include <fstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "control/crane/parameters.hpp"
#include "server/can/joystick_player.hpp"
#include "server/can/test/tools_test_support.hpp"

using namespace craneassist::can;
using namespace craneassist::can::test;
using nlohmann::json;

TEST(JoystickScriptFile, EntriesParseWithModeOptional) {
  const JoystickScript s = parseJoystickScript(json::parse(R"([
      {"t": 0, "functions": [0, 0.5, 0, 0, 0], "enable": true},
      {"t": 1.5, "functions": [-1, 0, 0.25, 0, 1], "enable": false, "mode": true}])"));
  ASSERT_EQ(s.size(), 2u);
  EXPECT_EQ(s[0].t_s, 0.0);
  EXPECT_EQ(s[0].command.functions[1], 0.5);
  EXPECT_TRUE(s[0].command.enable);
  EXPECT_FALSE(s[0].command.mode);
  EXPECT_EQ(s[1].t_s, 1.5);
  EXPECT_EQ(s[1].command.functions[0], -1.0);
  EXPECT_EQ(s[1].command.functions[4], 1.0);
  EXPECT_FALSE(s[1].command.enable);
  EXPECT_TRUE(s[1].command.mode);
}

TEST(JoystickScriptFile, ErrorsNameTheEntryAndTheField) {
  const std::string ok = R"({"t": 0, "functions": [0, 0, 0, 0, 0], "enable": true})";
  struct Case {
    std::string text;
    const char* want;
  };
  const Case cases[] = {
      {"{}", "script: must be a non-empty array"},
      {"[]", "script: must be a non-empty array"},
      {"[1]", "script[0]: must be an object"},
      {R"([{"functions": [0, 0, 0, 0, 0], "enable": true}])", "script[0].t: missing"},
      {R"([{"t": -1, "functions": [0, 0, 0, 0, 0], "enable": true}])", "script[0].t: must be >= 0 (got -1)"},
      {R"([{"t": "0", "functions": [0, 0, 0, 0, 0], "enable": true}])", "script[0].t: must be a number"},
      {"[" + ok + R"(, {"t": 0, "functions": [0, 0, 0, 0, 0], "enable": true}])",
       "script[1].t: must be greater than the previous entry's t (0)"},
      {R"([{"t": 0, "functions": [0, 0, 0, 0], "enable": true}])",
       "script[0].functions: must be an array of 5 numbers (slew, boom, arm, telescope, rotator)"},
      {R"([{"t": 0, "functions": 0.5, "enable": true}])", "script[0].functions: must be an array of 5 numbers"},
      {"[" + ok + R"(, {"t": 2, "functions": [0, 1.5, 0, 0, 0], "enable": true}])",
       "script[1].functions[1]: (boom) must be in [-1, 1] (got 1.5)"},
      {R"([{"t": 0, "functions": [0, 0, 0, 0, -1.01], "enable": true}])",
       "script[0].functions[4]: (rotator) must be in [-1, 1] (got -1.01)"},
      {R"([{"t": 0, "functions": [0, 0, "x", 0, 0], "enable": true}])", "script[0].functions[2]: must be a number"},
      {R"([{"t": 0, "functions": [0, 0, 0, 0, 0]}])", "script[0].enable: missing"},
      {R"([{"t": 0, "functions": [0, 0, 0, 0, 0], "enable": 1}])", "script[0].enable: must be true or false"},
      {R"([{"t": 0, "functions": [0, 0, 0, 0, 0], "enable": true, "mode": "on"}])",
       "script[0].mode: must be true or false"},
      {R"([{"t": 0, "functions": [0, 0, 0, 0, 0], "enable": true, "axes": [0]}])", "script[0].axes: unknown field"},
  };
  for (const Case& c : cases) {
    std::string got = "no error";
    try {
      parseJoystickScript(json::parse(c.text));
    } catch (const craneassist::crane::ConfigError& e) {
      got = e.what();
    }
    EXPECT_NE(got.find(c.want), std::string::npos) << c.text << "\nwant \"" << c.want << "\"\ngot  \"" << got << "\"";
  }
}

TEST(JoystickScriptFile, FileErrorsNameTheFile) {
  const std::string file = ::testing::TempDir() + "can_tools_script_bad.json";
  std::ofstream(file) << R"([{"t": 0, "functions": [0, 0, 0, 0, 2], "enable": true}])";
  try {
    loadJoystickScript(file);
    ADD_FAILURE() << "no error";
  } catch (const craneassist::crane::ConfigError& e) {
    EXPECT_EQ(std::string(e.what()), file + ": script[0].functions[4]: (rotator) must be in [-1, 1] (got 2)");
  }
  std::ofstream(file) << "[{\"t\": 0,\n";
  try {
    loadJoystickScript(file);
    ADD_FAILURE() << "no error";
  } catch (const craneassist::crane::ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find(file + ": invalid JSON"), std::string::npos) << e.what();
  }
}

// ---------------------------------------------------------------- script player

TEST(ScriptPlayer, EachEntryHoldsUntilTheNextAndTheLastForOnePeriodThenNeutral) {
  const FrameMap map = shippedMap();
  JoystickScript script = parseJoystickScript(json::parse(R"([
      {"t": 0.1, "functions": [0, 0.5, 0, 0, 0], "enable": true},
      {"t": 0.2, "functions": [0.2, 0, 0, -0.4, 0], "enable": true, "mode": true}])"));
  const ScriptPlayer player(map, script, 20.0);
  EXPECT_DOUBLE_EQ(player.period_s(), 0.05);
  EXPECT_DOUBLE_EQ(player.end_s(), 0.25);
  // grid ticks 0, 0.05, 0.1, 0.15, 0.2 (< 0.25), then the neutral tick at 0.25
  ASSERT_EQ(player.ticks(), 6);
  struct Want {
    double t;
    std::array<double, kFunctions> functions;
    bool enable, mode;
  };
  const Want want[] = {
      {0.00, {0, 0, 0, 0, 0}, false, false},     // before the first entry: neutral, released
      {0.05, {0, 0, 0, 0, 0}, false, false},
      {0.10, {0, 0.5, 0, 0, 0}, true, false},    // the first entry from its time
      {0.15, {0, 0.5, 0, 0, 0}, true, false},    // held
      {0.20, {0.2, 0, 0, -0.4, 0}, true, true},  // the last entry
      {0.25, {0, 0, 0, 0, 0}, false, false},     // one period later: neutral
  };
  for (int k = 0; k < player.ticks(); ++k) {
    EXPECT_NEAR(player.tickTime(k), want[k].t, 1e-12) << k;
    const std::vector<can_frame> frames = player.framesAt(player.tickTime(k));
    ASSERT_EQ(frames.size(), 3u) << k;  // BJM1 of both joysticks, EJM1 of joystick 1 (rotator on theta)
    const Seen seen = readBack(map, frames);
    for (int f = 0; f < kFunctions; ++f) {
      EXPECT_TRUE(seen.has[f]) << k << " " << kFunctionNames[f];
      EXPECT_DOUBLE_EQ(seen.functions[f], want[k].functions[f]) << "tick " << k << " " << kFunctionNames[f];
    }
    EXPECT_EQ(seen.enable, want[k].enable) << k;
    EXPECT_EQ(seen.mode, want[k].mode) << k;
  }
}

TEST(ScriptPlayer, ALastEntryOffTheGridStillGetsATickAndTheEndIsOnePeriodAfterIt) {
  JoystickScript script = parseJoystickScript(json::parse(R"([
      {"t": 0, "functions": [1, 0, 0, 0, 0], "enable": true},
      {"t": 0.12, "functions": [-1, 0, 0, 0, 0], "enable": true}])"));
  const ScriptPlayer player(shippedMap(), script, 20.0);
  EXPECT_DOUBLE_EQ(player.end_s(), 0.17);
  ASSERT_EQ(player.ticks(), 5);  // 0, 0.05, 0.1, 0.15, then 0.17
  EXPECT_DOUBLE_EQ(player.commandAt(player.tickTime(2)).functions[0], 1.0);   // 0.10: first entry
  EXPECT_DOUBLE_EQ(player.commandAt(player.tickTime(3)).functions[0], -1.0);  // 0.15: last entry
  EXPECT_DOUBLE_EQ(player.tickTime(4), 0.17);
  EXPECT_DOUBLE_EQ(player.commandAt(0.17).functions[0], 0.0);
  EXPECT_FALSE(player.commandAt(0.17).enable);
  EXPECT_FALSE(player.commandAt(100.0).enable);
}

TEST(ScriptPlayer, AnEntryWrittenToTheTicksTimeInDecimalsHoldsFromThatTick) {
  // at 30 Hz tick 5 is 5 * (1/30) = 0.16666666666666666 s; a script written with 11
  // digits says 0.16666666667, 3.3e-12 s later: still that tick's entry
  JoystickScript script = parseJoystickScript(json::parse(R"([
      {"t": 0, "functions": [0, 0, 0, 0, 0], "enable": true},
      {"t": 0.16666666667, "functions": [0, 0, 0.7, 0, 0], "enable": true}])"));
  const ScriptPlayer player(shippedMap(), script, 30.0);
  EXPECT_DOUBLE_EQ(player.commandAt(player.tickTime(4)).functions[2], 0.0);
  EXPECT_DOUBLE_EQ(player.commandAt(player.tickTime(5)).functions[2], 0.7);
  EXPECT_EQ(player.ticks(), 7);  // 0 .. 5/30 on the grid (6), then 0.2
  EXPECT_NEAR(player.tickTime(6), 0.2, 1e-10);
}

TEST(ScriptPlayer, EmptyScriptOrNonPositiveRateIsRefused) {
  EXPECT_THROW(ScriptPlayer(shippedMap(), {}, 20.0), std::invalid_argument);
  EXPECT_THROW(ScriptPlayer(shippedMap(), {ScriptEntry{}}, 0.0), std::invalid_argument);
}

// ---------------------------------------------------------------- keyboard

TEST(KeyboardJoystick, KeysDeflectTheirFunctionByTheStepAndReleaseAfterTheHoldTime) {
  KeyboardJoystick kb(0.5);
  EXPECT_EQ(kb.commandAt(0.0).functions, (std::array<double, kFunctions>{}));
  struct Case {
    char key;
    int function;
    double value;
  };
  const Case cases[] = {{'a', 0, -0.5}, {'d', 0, 0.5}, {'w', 1, 0.5}, {'s', 1, -0.5}, {'i', 2, 0.5},
                        {'k', 2, -0.5}, {'j', 3, -0.5}, {'l', 3, 0.5}, {'u', 4, -0.5}, {'o', 4, 0.5},
                        {'D', 0, 0.5}};
  double t = 0;
  for (const Case& c : cases) {
    t += 10.0;  // long after the previous key: only this function is deflected
    EXPECT_EQ(kb.press(c.key, t), KeyboardJoystick::Effect::kChanged) << c.key;
    for (int f = 0; f < kFunctions; ++f)
      EXPECT_DOUBLE_EQ(kb.commandAt(t + 0.1).functions[f], f == c.function ? c.value : 0.0) << c.key << " " << f;
  }
  // held through the terminal's auto-repeat, released 0.5 s after the last repeat
  kb.press('w', 100.0);
  kb.press('w', 100.4);
  kb.press('w', 100.8);
  EXPECT_DOUBLE_EQ(kb.commandAt(101.29).functions[1], 0.5);
  EXPECT_DOUBLE_EQ(kb.commandAt(101.3).functions[1], 0.0);
  // the opposite key reverses at once
  kb.press('w', 200.0);
  kb.press('s', 200.1);
  EXPECT_DOUBLE_EQ(kb.commandAt(200.2).functions[1], -0.5);
}

TEST(KeyboardJoystick, DigitsSetTheStepSpaceAndMToggleTheButtonsXNeutralisesQQuits) {
  KeyboardJoystick kb(0.5);
  EXPECT_DOUBLE_EQ(kb.step(), 0.5);
  kb.press('3', 0.0);
  kb.press('d', 0.0);
  EXPECT_DOUBLE_EQ(kb.commandAt(0.1).functions[0], 0.3);
  kb.press('0', 0.1);
  kb.press('o', 0.1);
  EXPECT_DOUBLE_EQ(kb.commandAt(0.2).functions[4], 1.0);
  EXPECT_DOUBLE_EQ(kb.commandAt(0.2).functions[0], 0.3);  // slew still held
  kb.press('9', 0.2);
  EXPECT_DOUBLE_EQ(kb.step(), 0.9);

  EXPECT_FALSE(kb.commandAt(0.2).enable);
  kb.press(' ', 0.2);
  EXPECT_TRUE(kb.commandAt(0.2).enable);
  EXPECT_TRUE(kb.commandAt(50.0).enable);  // a toggle, not a timed hold
  kb.press(' ', 0.2);
  EXPECT_FALSE(kb.commandAt(0.2).enable);
  kb.press('m', 0.2);
  EXPECT_TRUE(kb.commandAt(0.2).mode);

  kb.press('x', 0.3);
  EXPECT_EQ(kb.commandAt(0.3).functions, (std::array<double, kFunctions>{}));
  EXPECT_EQ(kb.press('?', 0.3), KeyboardJoystick::Effect::kIgnored);
  EXPECT_EQ(kb.press('q', 0.3), KeyboardJoystick::Effect::kQuit);
  EXPECT_EQ(kb.press('Q', 0.3), KeyboardJoystick::Effect::kQuit);
  EXPECT_EQ(kb.press(0x04, 0.3), KeyboardJoystick::Effect::kQuit);  // Ctrl-D
  EXPECT_EQ(kb.describe(0.3), "slew +0.0  boom +0.0  arm +0.0  telescope +0.0  rotator +0.0  | enable off | mode on | step 0.9");
}
