// The joystick encoder (codec.hpp: encodeJoystick, encodeJoystickCommand) against frames
// written by hand byte by byte, and round trips through decodeJoystick and CanLink.
#include <array>
#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "control/crane/json_reader.hpp"
#include "server/can/can_link.hpp"
#include "server/can/codec.hpp"
#include "server/can/test/tools_test_support.hpp"

using namespace craneassist::can;
using namespace craneassist::can::test;
using nlohmann::json;

TEST(JoystickEncoder, Bjm1BytesMatchAFrameWrittenByHand) {
  // x positive 600 counts = 0x258 (status 0x10, low bits 00, high byte 0x96); y negative
  // 253 counts = 0xFD (status 0x04, low bits 01 → 0x40, high 0x3F); byte 5 not defined;
  // button 1 on (bits 7-8 of byte 6: 0x40), button 2 n/a (bits 5-6: 0x30), 3-4 off, 5-12 n/a.
  JoystickMessage m;
  m.axes[0] = 0.6;
  m.axes[1] = -0.253;
  m.buttons.fill(TwoBit::kNotAvailable);
  m.buttons[0] = TwoBit::kOn;
  m.buttons[2] = m.buttons[3] = TwoBit::kOff;
  expectFrame(encodeJoystick(shippedMap(), 0, kPgnBjm1, m), kBjm1Js0, {0x10, 0x96, 0x44, 0x3F, 0xFF, 0x70, 0xFF, 0xFF},
              "bjm1");
}

TEST(JoystickEncoder, PositionSplitsIntoLowBitsAndHighByteAndZeroIsNeutral) {
  const FrameMap map = shippedMap();
  struct Case {
    double x;
    int b0, b1;
    const char* what;
  };
  const Case cases[] = {
      {0.513, 0x50, 0x80, "513 = 0x201: positive, low bits 01, high 0x80"},
      {-1.0, 0x04, 0xFA, "1000 = 0x3E8: negative, low bits 00, high 0xFA"},
      {0.001, 0x50, 0x00, "1 count"},
      {-0.003, 0xC4, 0x00, "3 counts negative: low bits 11"},
      {0.0, 0x01, 0x00, "zero: neutral on, position 0"},
      {0.0004, 0x01, 0x00, "rounds to 0 counts: neutral"},
      {-0.0004, 0x01, 0x00, "rounds to 0 counts from below: neutral"},
      {1.7, 0x10, 0xFA, "clipped to +1000"},
      {-3.0, 0x04, 0xFA, "clipped to -1000"},
      {std::nan(""), 0x01, 0x00, "NaN: neutral"},
  };
  for (const Case& c : cases) {
    JoystickMessage m;
    m.axes[0] = c.x;
    const can_frame f = encodeJoystick(map, 0, kPgnBjm1, m);
    EXPECT_EQ(f.data[0], c.b0) << c.what;
    EXPECT_EQ(f.data[1], c.b1) << c.what;
  }
}

TEST(JoystickEncoder, Ejm1BytesMatchAFrameWrittenByHand) {
  // joystick 1 (0x34): grip_x neutral, grip_y negative 100 counts (0x64: status 0x04, high
  // 0x19), theta positive 1000 (0x10, 0xFA), bytes 7-8 not defined
  JoystickMessage m;
  m.axes[2] = 0.0;
  m.axes[3] = -0.1;
  m.axes[4] = 1.0;
  m.axes[0] = 0.9;  // not an EJM1 axis: not encoded
  expectFrame(encodeJoystick(shippedMap(), 1, kPgnEjm1, m), kEjm1Js1, {0x01, 0x00, 0x04, 0x19, 0x10, 0xFA, 0xFF, 0xFF},
              "ejm1");
}

TEST(JoystickEncoder, EveryPositionAndEveryButtonStateRoundTripsThroughTheDecoder) {
  const FrameMap map = shippedMap();
  for (int counts = -1000; counts <= 1000; ++counts) {
    const double v = counts / 1000.0;
    JoystickMessage m;
    m.axes = {v, -v, v, -v, v};
    JoystickReading b = decodeJoystick(map, 0, kPgnBjm1, encodeJoystick(map, 0, kPgnBjm1, m));
    ASSERT_TRUE(b.valid) << counts << ": " << b.why_invalid;
    EXPECT_DOUBLE_EQ(b.axes[0], v) << counts;
    EXPECT_DOUBLE_EQ(b.axes[1], -v) << counts;
    JoystickReading e = decodeJoystick(map, 1, kPgnEjm1, encodeJoystick(map, 1, kPgnEjm1, m));
    ASSERT_TRUE(e.valid) << counts << ": " << e.why_invalid;
    EXPECT_DOUBLE_EQ(e.axes[2], v) << counts;
    EXPECT_DOUBLE_EQ(e.axes[3], -v) << counts;
    EXPECT_DOUBLE_EQ(e.axes[4], v) << counts;
  }
  // each of the four states at each of the twelve buttons
  for (int shift = 0; shift < 4; ++shift) {
    JoystickMessage m;
    for (int k = 0; k < kButtons; ++k) m.buttons[k] = static_cast<TwoBit>((k + shift) % 4);
    JoystickReading r = decodeJoystick(map, 0, kPgnBjm1, encodeJoystick(map, 0, kPgnBjm1, m));
    ASSERT_TRUE(r.valid) << r.why_invalid;
    for (int k = 0; k < kButtons; ++k) EXPECT_EQ(r.buttons[k], m.buttons[k]) << "button " << k + 1;
  }
}

TEST(JoystickEncoder, ACommandBecomesTheShippedMapsFramesWrittenByHand) {
  // shipped map: js0 x slew +, js0 y boom -, js1 y arm -, js1 x telescope +, js1 theta
  // rotator +; enable js0 button 1, mode js1 button 2
  JoystickCommand c;
  c.functions = {0.5, 0.25, -0.8, 0.0, -0.5};
  c.enable = true;
  const std::vector<can_frame> frames = encodeJoystickCommand(shippedMap(), c);
  ASSERT_EQ(frames.size(), 3u);
  // x +500 = 0x1F4 (0x10, 0x7D); y = -boom = -250 = 0xFA (0x84, 0x3E); button 1 on
  expectFrame(frames[0], kBjm1Js0, {0x10, 0x7D, 0x84, 0x3E, 0xFF, 0x40, 0x00, 0x00}, "js0 BJM1");
  // x telescope 0: neutral; y = -arm = +800 = 0x320 (0x10, 0xC8); mode button 2 off
  expectFrame(frames[1], kBjm1Js1, {0x01, 0x00, 0x10, 0xC8, 0xFF, 0x00, 0x00, 0x00}, "js1 BJM1");
  // grip axes unbound: neutral; theta rotator -500 (0x04, 0x7D)
  expectFrame(frames[2], kEjm1Js1, {0x01, 0x00, 0x01, 0x00, 0x04, 0x7D, 0xFF, 0xFF}, "js1 EJM1");

  c.enable = false;
  c.mode = true;  // button 2: bits 5-6 of byte 6
  const std::vector<can_frame> mode = encodeJoystickCommand(shippedMap(), c);
  EXPECT_EQ(mode[0].data[5], 0x00);
  EXPECT_EQ(mode[1].data[5], 0x10);
}

TEST(JoystickEncoder, CanLinkReadsBackTheCommandItWasEncodedFrom) {
  // the production receiver over the seam: operatorInput() of the encoded frames
  SocketPair pair;
  CanSocket peer = pair.take(1);
  CanLink link(shippedMap(), pair.take(0), 0.0);
  const JoystickCommand commands[] = {
      {{0.6, 0.253, -0.8, 1.0, -0.5}, true, true},
      {{-1.0, -0.001, 0.0, -0.75, 0.999}, false, true},
      {{0, 0, 0, 0, 0}, true, false},
      {{0, 0, 0, 0, 0}, false, false},
  };
  double t = 0;
  for (const JoystickCommand& c : commands) {
    for (const can_frame& f : encodeJoystickCommand(link.map(), c)) ASSERT_EQ(peer.writeFrame(f), "");
    t += 0.01;
    const LinkStatus& st = link.poll(t);
    ASSERT_FALSE(st.joystick_lost) << st.joystick_reason;
    EXPECT_EQ(st.frames_invalid, 0) << st.last_invalid;
    const OperatorInput in = link.operatorInput();
    ASSERT_TRUE(in.valid);
    for (int f = 0; f < kFunctions; ++f) EXPECT_DOUBLE_EQ(in.functions[f], c.functions[f]) << kFunctionNames[f];
    EXPECT_EQ(in.enable, c.enable);
    EXPECT_EQ(in.mode, c.mode);
  }
}

TEST(JoystickEncoder, OnlyTheMessagesTheBindingsUseAreSentAndASharedAxisCarriesTheFirstFunction) {
  json j = craneassist::config::readJsonFile(kConfig, "CAN frame map");
  j["joystick"]["functions"]["rotator"] = {{"joystick", 0}, {"axis", "x"}, {"sign", -1}};  // shares slew's axis
  const FrameMap map = parseFrameMap(j);
  JoystickCommand c;
  c.functions = {0.3, 0, 0, 0, 0.9};
  const std::vector<can_frame> frames = encodeJoystickCommand(map, c);
  ASSERT_EQ(frames.size(), 2u);  // no EJM1: nothing is bound to grip_x, grip_y or theta
  EXPECT_EQ(frames[0].can_id, kBjm1Js0);
  EXPECT_EQ(frames[1].can_id, kBjm1Js1);
  EXPECT_DOUBLE_EQ(decodeJoystick(map, 0, kPgnBjm1, frames[0]).axes[0], 0.3);  // slew's, not rotator's
}
