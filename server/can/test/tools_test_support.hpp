// Helpers shared by the tools' tests: frames written by hand, the shipped map, a reader
// of joystick frames through the map written independently of the encoder, a socket pair.
#pragma once

#include <array>
#include <cstdio>
#include <initializer_list>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <linux/can.h>
#include <sys/socket.h>
#include <unistd.h>

#include "server/can/can_socket.hpp"
#include "server/can/codec.hpp"
#include "server/can/frame_map.hpp"

namespace craneassist::can::test {

inline const std::string kConfig = std::string(CRANEASSIST_SOURCE_DIR) + "/deploy/config/can.json";
inline FrameMap shippedMap() { return loadFrameMap(kConfig); }

inline can_frame frame(std::uint32_t can_id, std::initializer_list<int> bytes) {
  can_frame f{};
  f.can_id = can_id;
  f.can_dlc = static_cast<std::uint8_t>(bytes.size());
  int i = 0;
  for (int b : bytes) f.data[i++] = static_cast<std::uint8_t>(b);
  return f;
}

// Ids written out by hand: priority 3, PGN 0xFDD6 / 0xFDD7, source 0x33 / 0x34.
constexpr std::uint32_t kBjm1Js0 = CAN_EFF_FLAG | 0x0CFDD633;
constexpr std::uint32_t kBjm1Js1 = CAN_EFF_FLAG | 0x0CFDD634;
constexpr std::uint32_t kEjm1Js1 = CAN_EFF_FLAG | 0x0CFDD734;
constexpr std::uint32_t kSensor0 = CAN_EFF_FLAG | 0x18FF1080;
constexpr std::uint32_t kSensor1 = CAN_EFF_FLAG | 0x18FF1180;

inline std::string bytesOf(const can_frame& f) {
  std::string s;
  char buf[8];
  for (int i = 0; i < f.can_dlc; ++i) {
    std::snprintf(buf, sizeof buf, "%s%02X", i ? " " : "", f.data[i]);
    s += buf;
  }
  return s;
}

inline void expectFrame(const can_frame& got, std::uint32_t id, std::initializer_list<int> bytes, const char* what) {
  const can_frame want = frame(id, bytes);
  EXPECT_EQ(got.can_id, want.can_id) << what;
  EXPECT_EQ(bytesOf(got), bytesOf(want)) << what;
}

inline Received data(const can_frame& f) {
  Received r;
  r.frame = f;
  return r;
}

inline Received errorFrame(const can_frame& f) {
  Received r;
  r.kind = Received::Kind::kError;
  r.frame = f;
  r.error = decodeErrorFrame(f);
  return r;
}

// What a receiver reads from joystick frames through the map: the functions (sign applied)
// and the two buttons, applied here by the test from the decoded axes, independently of
// the encoder's own inverse.
struct Seen {
  std::array<double, kFunctions> functions{};
  std::array<bool, kFunctions> has{};
  bool enable = false, mode = false;
  int joystick_frames = 0;
};
inline Seen readBack(const FrameMap& m, const std::vector<can_frame>& frames) {
  Seen s;
  for (const can_frame& f : frames) {
    Decoded d = decodeFrame(m, f);
    if (d.kind != FrameKind::kJoystick) continue;
    EXPECT_TRUE(d.joystick.valid) << d.joystick.why_invalid;
    ++s.joystick_frames;
    for (int fn = 0; fn < kFunctions; ++fn) {
      const AxisBinding& b = m.functions[fn];
      const int a = static_cast<int>(b.axis);
      if (b.joystick == d.joystick.joystick && d.joystick.has_axis[a]) {
        s.functions[fn] = b.sign * d.joystick.axes[a];
        s.has[fn] = true;
      }
    }
    if (d.joystick.pgn == kPgnBjm1 && d.joystick.joystick == m.enable.joystick)
      s.enable = d.joystick.buttons[m.enable.button - 1] == TwoBit::kOn;
    if (d.joystick.pgn == kPgnBjm1 && d.joystick.joystick == m.mode.joystick)
      s.mode = d.joystick.buttons[m.mode.button - 1] == TwoBit::kOn;
  }
  return s;
}

struct SocketPair {
  int fd[2] = {-1, -1};
  SocketPair() { EXPECT_EQ(::socketpair(AF_UNIX, SOCK_SEQPACKET, 0, fd), 0); }
  // the CanSockets take ownership
  CanSocket take(int i) {
    int f = fd[i];
    fd[i] = -1;
    return CanSocket::fromFd(f);
  }
  ~SocketPair() {
    for (int f : fd)
      if (f >= 0) ::close(f);
  }
};

inline std::vector<std::string> lines(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream in(text);
  for (std::string l; std::getline(in, l);) out.push_back(l);
  return out;
}

}  // namespace craneassist::can::test
