// Frame codecs against frames written by hand, the frame-map validation, and the socket
// path over the transport seam (socketpair(AF_UNIX, SOCK_SEQPACKET) carrying can_frame).
#include <cmath>
#include <csignal>
#include <functional>
#include <memory>
#include <optional>
#include <cstdlib>
#include <cstring>
#include <initializer_list>
#include <numbers>
#include <stdexcept>
#include <string>
#include <system_error>

#include <gtest/gtest.h>
#include <linux/can/error.h>
#include <sys/socket.h>
#include <unistd.h>

#include "control/crane/json_reader.hpp"
#include "server/can/can_link.hpp"
#include "server/can/can_socket.hpp"
#include "server/can/codec.hpp"
#include "server/can/frame_map.hpp"

using namespace craneassist::can;
using nlohmann::json;

namespace {

const std::string kConfig = std::string(CRANEASSIST_SOURCE_DIR) + "/deploy/config/can.json";

json configJson() { return craneassist::config::readJsonFile(kConfig, "CAN frame map"); }
FrameMap mapFromRepo() { return loadFrameMap(kConfig); }

can_frame frame(std::uint32_t can_id, std::initializer_list<int> bytes) {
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

// x: positive, 600 counts (0x258: low bits 00, high 0x96); y: negative, 253 counts
// (0xFD: low bits 01, high 0x3F); button 1 on, button 2 not available, 3-4 off, 5-12 n/a.
can_frame bjm1Sample(std::uint32_t id) { return frame(id, {0x10, 0x96, 0x44, 0x3F, 0xFF, 0x70, 0xFF, 0xFF}); }

JoystickReading decodeBjm1(const can_frame& f) { return decodeJoystick(mapFromRepo(), 0, kPgnBjm1, f); }

}  // namespace

// ---------------------------------------------------------------- identifiers

TEST(J1939Id, PriorityPgnAndSourceAddressPackIntoTheDocumentedBits) {
  EXPECT_EQ(j1939Id({3, kPgnBjm1, 0x33}), 0x0CFDD633u);
  EXPECT_EQ(j1939Id({6, kPgnEjm1, 0x80}), 0x18FDD780u);
  auto id = parseJ1939Id(kBjm1Js0);
  ASSERT_TRUE(id);
  EXPECT_EQ(id->priority, 3);
  EXPECT_EQ(id->pgn, 64982u);
  EXPECT_EQ(id->source_address, 0x33);
}

TEST(J1939Id, StandardFramesAndPdu1DestinationAreNotPartOfThePgn) {
  EXPECT_FALSE(parseJ1939Id(0x0CFDD633));  // no CAN_EFF_FLAG
  auto id = parseJ1939Id(CAN_EFF_FLAG | 0x18EA2133);  // PF 0xEA < 240: byte 0x21 is a destination
  ASSERT_TRUE(id);
  EXPECT_EQ(id->pgn, 0xEA00u);
}

// ---------------------------------------------------------------- joystick codec

TEST(JoystickCodec, Bjm1AxesAndButtonsDecodeFromHandWrittenBytes) {
  JoystickReading r = decodeBjm1(bjm1Sample(kBjm1Js0));
  ASSERT_TRUE(r.valid) << r.why_invalid;
  EXPECT_DOUBLE_EQ(r.axes[0], 0.600);
  EXPECT_DOUBLE_EQ(r.axes[1], -0.253);
  EXPECT_TRUE(r.has_axis[0] && r.has_axis[1]);
  EXPECT_FALSE(r.has_axis[2]);
  EXPECT_EQ(r.buttons[0], TwoBit::kOn);
  EXPECT_EQ(r.buttons[1], TwoBit::kNotAvailable);
  EXPECT_EQ(r.buttons[2], TwoBit::kOff);
  EXPECT_EQ(r.buttons[3], TwoBit::kOff);
  for (int k = 4; k < kButtons; ++k) EXPECT_EQ(r.buttons[k], TwoBit::kNotAvailable) << k;
}

TEST(JoystickCodec, EveryButtonPositionIsTheDocumentedBitPair) {
  // button k (1-based) in byte 6 + (k-1)/4, bits 7-8 for the first of each four
  for (int k = 1; k <= kButtons; ++k) {
    can_frame f = frame(kBjm1Js0, {0x01, 0x00, 0x01, 0x00, 0xFF, 0x00, 0x00, 0x00});
    f.data[5 + (k - 1) / 4] = static_cast<std::uint8_t>(0x1 << (6 - 2 * ((k - 1) % 4)));
    JoystickReading r = decodeBjm1(f);
    ASSERT_TRUE(r.valid) << r.why_invalid;
    for (int b = 1; b <= kButtons; ++b) EXPECT_EQ(r.buttons[b - 1], b == k ? TwoBit::kOn : TwoBit::kOff) << k << " " << b;
  }
}

TEST(JoystickCodec, PositionLowBitsComeFromTheStatusByteLittleEndian) {
  // 513 counts = 0x201: bits 0-1 = 01 in bits 7-8 of byte 1, bits 2-9 = 0x80 in byte 2
  JoystickReading r = decodeBjm1(frame(kBjm1Js0, {0x50, 0x80, 0x01, 0x00, 0xFF, 0, 0, 0}));
  ASSERT_TRUE(r.valid) << r.why_invalid;
  EXPECT_DOUBLE_EQ(r.axes[0], 0.513);
  // full scale 1000 = 0x3E8 → high byte 0xFA
  r = decodeBjm1(frame(kBjm1Js0, {0x04, 0xFA, 0x01, 0x00, 0xFF, 0, 0, 0}));
  ASSERT_TRUE(r.valid) << r.why_invalid;
  EXPECT_DOUBLE_EQ(r.axes[0], -1.0);
}

TEST(JoystickCodec, Ejm1CarriesGripAxesAndTheta) {
  // grip_x neutral 0, grip_y negative 100 counts (0x64: high 0x19), theta positive 1000
  JoystickReading r = decodeJoystick(mapFromRepo(), 1, kPgnEjm1, frame(kEjm1Js1, {0x01, 0x00, 0x04, 0x19, 0x10, 0xFA, 0xFF, 0xFF}));
  ASSERT_TRUE(r.valid) << r.why_invalid;
  EXPECT_DOUBLE_EQ(r.axes[2], 0.0);
  EXPECT_DOUBLE_EQ(r.axes[3], -0.1);
  EXPECT_DOUBLE_EQ(r.axes[4], 1.0);
  EXPECT_FALSE(r.has_axis[0]);
}

TEST(JoystickCodec, NeutralWithinToleranceIsZero) {
  // neutral set, 8 counts (high byte 2) ≤ tolerance 20
  JoystickReading r = decodeBjm1(frame(kBjm1Js0, {0x01, 0x02, 0x01, 0x00, 0xFF, 0, 0, 0}));
  ASSERT_TRUE(r.valid) << r.why_invalid;
  EXPECT_EQ(r.axes[0], 0.0);
}

struct InvalidCase {
  const char* what;
  can_frame f;
  const char* reason;
};

TEST(JoystickCodec, InvalidInputsAreNeverACommand) {
  const InvalidCase cases[] = {
      {"1001 counts", frame(kBjm1Js0, {0x50, 0xFA, 0x01, 0, 0xFF, 0, 0, 0}), "1001 counts > 1000"},
      {"1023 counts", frame(kBjm1Js0, {0xD0, 0xFF, 0x01, 0, 0xFF, 0, 0, 0}), "> 1000"},
      {"neutral error", frame(kBjm1Js0, {0x02, 0x00, 0x01, 0, 0xFF, 0, 0, 0}), "neutral status is error"},
      {"neutral n/a", frame(kBjm1Js0, {0x03, 0x00, 0x01, 0, 0xFF, 0, 0, 0}), "neutral status is not available"},
      {"negative error", frame(kBjm1Js0, {0x08, 0x10, 0x01, 0, 0xFF, 0, 0, 0}), "negative status is error"},
      {"positive n/a on y", frame(kBjm1Js0, {0x01, 0, 0x30, 0x10, 0xFF, 0, 0, 0}), "axis y: positive status is not available"},
      {"neutral but deflected", frame(kBjm1Js0, {0x01, 0x19, 0x01, 0, 0xFF, 0, 0, 0}), "neutral set but position 100"},
      {"negative and positive", frame(kBjm1Js0, {0x14, 0x19, 0x01, 0, 0xFF, 0, 0, 0}), "2 of neutral/negative/positive"},
      {"no direction", frame(kBjm1Js0, {0x00, 0x7D, 0x01, 0, 0xFF, 0, 0, 0}), "0 of neutral/negative/positive"},
      {"dlc 7", frame(kBjm1Js0, {0x10, 0x96, 0x44, 0x3F, 0xFF, 0x70, 0xFF}), "dlc 7 (expected 8)"},
      {"dlc 0", frame(kBjm1Js0, {}), "dlc 0"},
  };
  for (const auto& c : cases) {
    JoystickReading r = decodeBjm1(c.f);
    EXPECT_FALSE(r.valid) << c.what;
    EXPECT_NE(r.why_invalid.find(c.reason), std::string::npos) << c.what << ": " << r.why_invalid;
    for (double a : r.axes) EXPECT_EQ(a, 0.0) << c.what;
  }
}

TEST(FrameDispatch, JoystickFramesAreRoutedBySourceAddressAndUnknownIdsIgnored) {
  FrameMap m = mapFromRepo();
  Decoded d = decodeFrame(m, bjm1Sample(kBjm1Js1));
  EXPECT_EQ(d.kind, FrameKind::kJoystick);
  EXPECT_EQ(d.joystick.joystick, 1);
  EXPECT_EQ(decodeFrame(m, bjm1Sample(CAN_EFF_FLAG | 0x0CFDD699)).kind, FrameKind::kUnknown);  // other source
  EXPECT_EQ(decodeFrame(m, bjm1Sample(0x633)).kind, FrameKind::kUnknown);                      // 11-bit
}

// ---------------------------------------------------------------- sensor codec

TEST(SensorCodec, FieldsAreLittleEndianScaledAndSigned) {
  FrameMap m = mapFromRepo();
  // slew 0x3039 = 12345 → 1.2345 rad; boom 0xEC78 = -5000 → -0.5 rad; arm 0;
  // telescope 0x09C4 = 2500 → 2.5 m
  Decoded d = decodeFrame(m, frame(kSensor0, {0x39, 0x30, 0x78, 0xEC, 0x00, 0x00, 0xC4, 0x09}));
  ASSERT_EQ(d.kind, FrameKind::kSensor);
  ASSERT_TRUE(d.sensor.valid) << d.sensor.why_invalid;
  EXPECT_NEAR(d.sensor.joints[0], 1.2345, 1e-12);
  EXPECT_NEAR(d.sensor.joints[1], -0.5, 1e-12);
  EXPECT_EQ(d.sensor.joints[2], 0.0);
  EXPECT_NEAR(d.sensor.joints[3], 2.5, 1e-12);
  EXPECT_FALSE(d.sensor.has_joint[4]);
}

TEST(SensorCodec, DegreesAreConvertedToRadians) {
  // sway_x 0x05DC = 1500 → 15.00 deg; sway_y 0xFC18 = -1000 → -10.00 deg
  Decoded d = decodeFrame(mapFromRepo(), frame(kSensor1, {0x00, 0x00, 0xDC, 0x05, 0x18, 0xFC}));
  ASSERT_TRUE(d.sensor.valid) << d.sensor.why_invalid;
  EXPECT_NEAR(d.sensor.joints[5], 15.0 * std::numbers::pi / 180.0, 1e-12);
  EXPECT_NEAR(d.sensor.joints[6], -10.0 * std::numbers::pi / 180.0, 1e-12);
}

TEST(SensorCodec, WrongDlcAndNotAvailableOrErrorValuesAreInvalid) {
  FrameMap m = mapFromRepo();
  Decoded d = decodeFrame(m, frame(kSensor0, {0x39, 0x30, 0x78, 0xEC, 0x00, 0x00}));
  EXPECT_FALSE(d.sensor.valid);
  EXPECT_EQ(d.sensor.why_invalid, "dlc 6 (expected 8)");
  d = decodeFrame(m, frame(kSensor0, {0x39, 0x30, 0x78, 0xEC, 0x00, 0x00, 0xFF, 0xFF}));
  EXPECT_FALSE(d.sensor.valid);
  EXPECT_EQ(d.sensor.why_invalid, "telescope_length: not available");
  d = decodeFrame(m, frame(kSensor0, {0x39, 0x30, 0x78, 0xEC, 0x00, 0x00, 0xFE, 0xFF}));
  EXPECT_FALSE(d.sensor.valid);
  EXPECT_EQ(d.sensor.why_invalid, "telescope_length: error");
}

// ---------------------------------------------------------------- valve codec

TEST(ValveCodec, SpoolCommandsEncodeAsInt16LittleEndianAndClip) {
  ValveCommand c;
  c.spool = {0.5, -1.0, 2.0, 0.0, -0.25};
  auto frames = encodeValves(mapFromRepo(), c);
  ASSERT_EQ(frames.size(), 2u);
  EXPECT_EQ(frames[0].can_id, CAN_EFF_FLAG | 0x0CFF2080u);
  ASSERT_EQ(frames[0].can_dlc, 8);
  // 16000 = 0x3E80; -32000 = 0x8300; 32000 = 0x7D00; 0
  const std::uint8_t want0[8] = {0x80, 0x3E, 0x00, 0x83, 0x00, 0x7D, 0x00, 0x00};
  EXPECT_EQ(std::memcmp(frames[0].data, want0, 8), 0);
  EXPECT_EQ(frames[1].can_id, CAN_EFF_FLAG | 0x0CFF2180u);
  ASSERT_EQ(frames[1].can_dlc, 2);
  EXPECT_EQ(frames[1].data[0], 0xC0);  // -8000 = 0xE0C0
  EXPECT_EQ(frames[1].data[1], 0xE0);
}

TEST(ValveCodec, NotANumberIsSentAsNeutral) {
  ValveCommand c;
  c.spool[0] = std::nan("");
  auto frames = encodeValves(mapFromRepo(), c);
  EXPECT_EQ(frames[0].data[0], 0);
  EXPECT_EQ(frames[0].data[1], 0);
}

TEST(ReceiveFilters, CoverBothJoysticksBothPgnsAndEverySensorFrame) {
  FrameMap m = mapFromRepo();
  auto filters = receiveFilters(m);
  ASSERT_EQ(filters.size(), 6u);
  auto passes = [&](canid_t id) {
    for (const auto& f : filters)
      if ((id & f.can_mask) == (f.can_id & f.can_mask)) return true;
    return false;
  };
  EXPECT_TRUE(passes(kBjm1Js0));
  EXPECT_TRUE(passes(CAN_EFF_FLAG | 0x18FDD634));  // other priority still passes
  EXPECT_TRUE(passes(kEjm1Js1));
  EXPECT_TRUE(passes(kSensor1));
  EXPECT_FALSE(passes(CAN_EFF_FLAG | 0x0CFDD635));
  EXPECT_FALSE(passes(0x080));
}

// ---------------------------------------------------------------- frame map config

namespace {
std::string configError(const std::function<void(json&)>& edit) {
  json j = configJson();
  edit(j);
  try {
    parseFrameMap(j);
  } catch (const craneassist::crane::ConfigError& e) {
    return e.what();
  }
  return "no error";
}
}  // namespace

TEST(FrameMapConfig, RepositoryFileParses) {
  FrameMap m = mapFromRepo();
  EXPECT_EQ(m.interface_name, "can0");
  EXPECT_EQ(m.joysticks[0].source_address, 0x33);
  EXPECT_EQ(m.functions[static_cast<int>(Function::kRotator)].axis, Axis::kTheta);
  EXPECT_EQ(m.functions[static_cast<int>(Function::kBoom)].sign, -1.0);
  EXPECT_EQ(m.sensors.size(), 2u);
  EXPECT_EQ(m.sensors[0].id, 0x18FF1080u);
  EXPECT_DOUBLE_EQ(m.valve_period_s, 0.02);
  EXPECT_DOUBLE_EQ(m.joystick_timeout_s, 0.2);
}

TEST(FrameMapConfig, ErrorsNameTheField) {
  struct Case {
    std::function<void(json&)> edit;
    const char* want;
  };
  const Case cases[] = {
      {[](json& j) { j["joystick"]["functions"]["slew"]["foo"] = 1; }, "can.joystick.functions.slew.foo: unknown field"},
      {[](json& j) { j["extra"] = 1; }, "can.extra: unknown field"},
      {[](json& j) { j["joystick"]["functions"]["boom"]["axis"] = "z"; }, "can.joystick.functions.boom.axis: unknown axis"},
      {[](json& j) { j["joystick"]["functions"]["arm"]["sign"] = 0.5; }, "can.joystick.functions.arm.sign: must be 1 or -1"},
      {[](json& j) { j["joystick"]["functions"].erase("rotator"); }, "can.joystick.functions.rotator: missing"},
      {[](json& j) { j["joystick"]["source_addresses"][1] = 51; }, "can.joystick.source_addresses: the two joysticks"},
      {[](json& j) { j["joystick"]["source_addresses"][0] = 254; }, "can.joystick.source_addresses[0]"},
      {[](json& j) { j["joystick"]["enable_button"]["button"] = 13; }, "can.joystick.enable_button.button: must be in [1, 12]"},
      {[](json& j) { j["sensors"][0]["fields"][3]["start_byte"] = 7; }, "can.sensors[0].fields[3].start_byte: field extends past"},
      {[](json& j) { j["sensors"][0]["fields"][0]["length"] = 3; }, "can.sensors[0].fields[0].length: must be 1, 2 or 4"},
      {[](json& j) { j["sensors"][1]["fields"][0]["unit"] = "mm"; }, "can.sensors[1].fields[0].unit"},
      {[](json& j) { j["sensors"][0]["id"] = "0x2000_0000"; }, "can.sensors[0].id"},
      {[](json& j) { j["sensors"][0]["extended"] = false; }, "can.sensors[0].id: out of range for a 11-bit id"},
      {[](json& j) { j["valves"]["period_s"] = 0; }, "can.valves.period_s: must be > 0"},
      {[](json& j) { j["valves"]["frames"][1]["sections"][0]["function"] = "slew"; }, "has two valve sections"},
      {[](json& j) { j["valves"]["frames"][0]["full_scale"] = 40000; }, "can.valves.frames[0].full_scale"},
      {[](json& j) { j["timeouts"].erase("sensor_timeout_s"); }, "can.timeouts.sensor_timeout_s: missing"},
      {[](json& j) { j["interface"] = "a_very_long_ifname"; }, "can.interface"},
  };
  for (const auto& c : cases) {
    std::string got = configError(c.edit);
    EXPECT_NE(got.find(c.want), std::string::npos) << "want \"" << c.want << "\" got \"" << got << "\"";
  }
}

// ---------------------------------------------------------------- error frames

TEST(ErrorFrames, BusOffControllerStateAndCountersDecode) {
  can_frame f = frame(CAN_ERR_FLAG | CAN_ERR_BUSOFF, {0, 0, 0, 0, 0, 0, 0, 0});
  BusError e = decodeErrorFrame(f);
  EXPECT_TRUE(e.bus_off);
  EXPECT_EQ(e.describe(), "bus-off");
  f = frame(CAN_ERR_FLAG | CAN_ERR_CRTL | CAN_ERR_CNT, {0, CAN_ERR_CRTL_TX_PASSIVE, 0, 0, 0, 0, 130, 12});
  e = decodeErrorFrame(f);
  EXPECT_FALSE(e.bus_off);
  EXPECT_TRUE(e.error_passive);
  EXPECT_EQ(e.tx_error_count, 130);
  EXPECT_EQ(e.rx_error_count, 12);
  f = frame(CAN_ERR_FLAG | CAN_ERR_CRTL | CAN_ERR_ACK, {0, CAN_ERR_CRTL_RX_WARNING, 0, 0, 0, 0, 0, 0});
  e = decodeErrorFrame(f);
  EXPECT_TRUE(e.error_warning);
  EXPECT_TRUE(e.no_ack);
  EXPECT_EQ(e.describe(), "error warning, no ack");
}

// ---------------------------------------------------------------- the seam

namespace {

struct Seam {
  int peer = -1;
  std::unique_ptr<CanLink> link;
  explicit Seam(double now_s = 0.0) {
    int sv[2];
    if (::socketpair(AF_UNIX, SOCK_SEQPACKET, 0, sv) != 0) throw std::runtime_error("socketpair failed");
    peer = sv[1];
    link = std::make_unique<CanLink>(mapFromRepo(), CanSocket::fromFd(sv[0]), now_s);
  }
  ~Seam() { ::close(peer); }
  void send(const can_frame& f) const { ASSERT_EQ(::write(peer, &f, sizeof f), static_cast<ssize_t>(sizeof f)); }
  // every frame the link wrote since the last call
  std::vector<can_frame> drain() const {
    std::vector<can_frame> out;
    can_frame f;
    while (::recv(peer, &f, sizeof f, MSG_DONTWAIT) == static_cast<ssize_t>(sizeof f)) out.push_back(f);
    return out;
  }
  void sendAllInputs() const {
    send(bjm1Sample(kBjm1Js0));
    send(bjm1Sample(kBjm1Js1));
    send(frame(kEjm1Js1, {0x01, 0x00, 0x01, 0x00, 0x04, 0x7D, 0xFF, 0xFF}));  // theta -500 counts
    send(frame(kSensor0, {0x39, 0x30, 0x78, 0xEC, 0x00, 0x00, 0xC4, 0x09}));
    send(frame(kSensor1, {0x10, 0x27, 0xDC, 0x05, 0x18, 0xFC}));
  }
};

bool isNeutral(const can_frame& f) {
  for (int i = 0; i < f.can_dlc; ++i)
    if (f.data[i]) return false;
  return true;
}

}  // namespace

TEST(CanLinkSeam, FramesWrittenOnThePeerArriveDecoded) {
  Seam s;
  EXPECT_TRUE(s.link->poll(0.0).joystick_lost);
  s.sendAllInputs();
  const LinkStatus& st = s.link->poll(0.01);
  EXPECT_FALSE(st.joystick_lost) << st.joystick_reason;
  EXPECT_FALSE(st.joint_feedback_stale) << st.sensor_reason;
  EXPECT_EQ(st.frames_received, 5);
  OperatorInput in = s.link->operatorInput();
  ASSERT_TRUE(in.valid);
  EXPECT_DOUBLE_EQ(in.functions[0], 0.6);     // slew: js0 x, +
  EXPECT_DOUBLE_EQ(in.functions[1], 0.253);   // boom: js0 y (-0.253), sign -1
  EXPECT_DOUBLE_EQ(in.functions[2], 0.253);   // arm: js1 y, sign -1
  EXPECT_DOUBLE_EQ(in.functions[3], 0.6);     // telescope: js1 x
  EXPECT_DOUBLE_EQ(in.functions[4], -0.5);    // rotator: js1 theta
  EXPECT_TRUE(in.enable);                     // js0 button 1 on
  EXPECT_FALSE(in.mode);                      // js1 button 2 not available is not "on"
  ASSERT_TRUE(s.link->joint(4));
  EXPECT_NEAR(*s.link->joint(4), 1.0, 1e-12);  // 0x2710 = 10000 * 1e-4
  EXPECT_NEAR(*s.link->joint(3), 2.5, 1e-12);
  EXPECT_DOUBLE_EQ(*s.link->jointStamp(3), 0.01);
}

TEST(CanLinkSeam, JoystickSilenceBeyondTheTimeoutIsJoystickLost) {
  Seam s;
  s.sendAllInputs();
  s.link->poll(0.0);
  EXPECT_FALSE(s.link->poll(0.19).joystick_lost);
  s.send(frame(kSensor0, {0, 0, 0, 0, 0, 0, 0, 0}));  // sensors keep going
  s.send(frame(kSensor1, {0, 0, 0, 0, 0, 0}));
  const LinkStatus& st = s.link->poll(0.21);
  EXPECT_TRUE(st.joystick_lost);
  EXPECT_NE(st.joystick_reason.find("joystick_lost: joystick 0 BJM1 silent for 0.210 s"), std::string::npos) << st.joystick_reason;
  EXPECT_FALSE(st.joint_feedback_stale) << st.sensor_reason;
  EXPECT_FALSE(s.link->operatorInput().valid);
}

TEST(CanLinkSeam, SensorSilenceBeyondTheTimeoutIsJointFeedbackStale) {
  Seam s;
  s.sendAllInputs();
  s.link->poll(0.0);
  s.send(frame(kSensor0, {0, 0, 0, 0, 0, 0, 0, 0}));
  s.link->poll(0.1);  // sensor 1 last heard at 0.0
  const LinkStatus& st = s.link->poll(0.25);
  EXPECT_TRUE(st.joint_feedback_stale);
  EXPECT_EQ(st.sensor_reason, "joint_feedback_stale: sensor frame 1 silent for 0.250 s");
}

TEST(CanLinkSeam, AnInvalidJoystickFrameWithdrawsTheReading) {
  Seam s;
  s.sendAllInputs();
  ASSERT_FALSE(s.link->poll(0.0).joystick_lost);
  s.send(frame(kBjm1Js0, {0x02, 0x00, 0x01, 0x00, 0xFF, 0x40, 0xFF, 0xFF}));  // x neutral "error"
  const LinkStatus& st = s.link->poll(0.01);
  EXPECT_TRUE(st.joystick_lost);
  EXPECT_EQ(st.joystick_reason, "joystick_lost: joystick 0 BJM1 invalid: axis x: neutral status is error");
  EXPECT_EQ(st.last_invalid, "joystick 0: axis x: neutral status is error");
  EXPECT_EQ(st.frames_invalid, 1);
  EXPECT_FALSE(s.link->operatorInput().valid);
  EXPECT_FALSE(s.link->operatorInputStamp());
  s.send(bjm1Sample(kBjm1Js0));  // a valid frame again: trusted again
  EXPECT_FALSE(s.link->poll(0.02).joystick_lost);
}

TEST(CanLinkSeam, TheInputStampIsTheOldestMessageTheInputIsMadeOf) {
  Seam s;
  s.sendAllInputs();
  s.link->poll(0.0);
  s.send(bjm1Sample(kBjm1Js0));
  s.send(bjm1Sample(kBjm1Js1));
  s.link->poll(0.05);  // EJM1 of joystick 1 (the rotator) still from 0.0
  ASSERT_TRUE(s.link->operatorInputStamp());
  EXPECT_DOUBLE_EQ(*s.link->operatorInputStamp(), 0.0);
  s.send(frame(kEjm1Js1, {0x01, 0x00, 0x01, 0x00, 0x04, 0x7D, 0xFF, 0xFF}));
  s.link->poll(0.08);
  EXPECT_DOUBLE_EQ(*s.link->operatorInputStamp(), 0.05);
}

TEST(CanLinkSeam, ValveCommandsGoOutAtThePeriodAndNeutralWhenCommandingStops) {
  Seam s;
  ValveCommand c;
  c.spool = {0.5, 0, 0, 0, 0};
  s.link->sendValves(c, 0.0);
  auto out = s.drain();
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[0].data[0], 0x80);
  EXPECT_EQ(out[0].data[1], 0x3E);
  s.link->sendValves(c, 0.01);  // within the 0.02 s period: held, not sent
  EXPECT_TRUE(s.drain().empty());
  s.link->poll(0.1);  // command 0.09 s old: repeated
  out = s.drain();
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[0].data[0], 0x80);
  EXPECT_FALSE(s.link->status().valves_neutral);
  s.link->poll(0.25);  // 0.24 s without a command > 0.2 s timeout: neutral
  out = s.drain();
  ASSERT_EQ(out.size(), 2u);
  EXPECT_TRUE(isNeutral(out[0]) && isNeutral(out[1]));
  EXPECT_TRUE(s.link->status().valves_neutral);
  s.link->poll(0.3);  // and it stays neutral
  out = s.drain();
  ASSERT_EQ(out.size(), 2u);
  EXPECT_TRUE(isNeutral(out[0]));
}

TEST(CanLinkSeam, NeutralSendsAtOnceAndForgetsTheCommand) {
  Seam s;
  ValveCommand c;
  c.spool = {0, 0, 0, 0, 1.0};
  s.link->sendValves(c, 0.0);
  s.drain();
  s.link->neutral(0.005);
  auto out = s.drain();
  ASSERT_EQ(out.size(), 2u);
  EXPECT_TRUE(isNeutral(out[1]));
  s.link->poll(0.05);
  out = s.drain();
  ASSERT_EQ(out.size(), 2u);
  EXPECT_TRUE(isNeutral(out[1]));
}

TEST(CanLinkSeam, ErrorFramesSetTheBusState) {
  Seam s;
  s.send(frame(CAN_ERR_FLAG | CAN_ERR_CRTL, {0, CAN_ERR_CRTL_RX_PASSIVE, 0, 0, 0, 0, 0, 0}));
  EXPECT_EQ(s.link->poll(0.0).bus, BusState::kPassive);
  s.send(frame(CAN_ERR_FLAG | CAN_ERR_BUSOFF, {0, 0, 0, 0, 0, 0, 0, 0}));
  const LinkStatus& st = s.link->poll(0.01);
  EXPECT_EQ(st.bus, BusState::kBusOff);
  EXPECT_EQ(st.last_bus_error, "bus-off");
  s.send(frame(CAN_ERR_FLAG | CAN_ERR_RESTARTED, {0, 0, 0, 0, 0, 0, 0, 0}));
  EXPECT_EQ(s.link->poll(0.02).bus, BusState::kActive);
}

TEST(CanLinkSeam, BusOffDropsTheHeldCommandAndTakesNoneUntilRestarted) {
  Seam s;
  ValveCommand c;
  c.spool = {0.5, 0, 0, 0, 0};
  ASSERT_TRUE(s.link->sendValves(c, 0.0));
  ASSERT_FALSE(isNeutral(s.drain().at(0)));
  s.send(frame(CAN_ERR_FLAG | CAN_ERR_BUSOFF, {0, 0, 0, 0, 0, 0, 0, 0}));
  s.link->poll(0.03);  // the command is 0.03 s old (fresh), but the bus went off
  auto out = s.drain();
  ASSERT_EQ(out.size(), 2u);
  EXPECT_TRUE(isNeutral(out[0]) && isNeutral(out[1]));
  EXPECT_FALSE(s.link->sendValves(c, 0.06));
  s.link->poll(0.07);
  for (const can_frame& f : s.drain()) EXPECT_TRUE(isNeutral(f));
  s.send(frame(CAN_ERR_FLAG | CAN_ERR_RESTARTED, {0, 0, 0, 0, 0, 0, 0, 0}));
  s.link->receive(0.08);
  EXPECT_TRUE(s.link->sendValves(c, 0.1));
  out = s.drain();
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[0].data[1], 0x3E);  // 0.5 * 32000 = 0x3E80 again
}

TEST(CanLinkSeam, ReceiveDrainsButSendsNothing) {
  Seam s;
  s.sendAllInputs();
  EXPECT_FALSE(s.link->receive(0.0).joystick_lost);
  EXPECT_TRUE(s.drain().empty());  // poll() would have sent neutral frames here
  s.link->poll(0.0);
  EXPECT_EQ(s.drain().size(), 2u);
}

TEST(CanSocketSeam, AShortDatagramIsReportedNotDecoded) {
  int sv[2];
  ASSERT_EQ(::socketpair(AF_UNIX, SOCK_SEQPACKET, 0, sv), 0);
  CanSocket sock = CanSocket::fromFd(sv[0]);
  EXPECT_FALSE(sock.readFrame());  // non-blocking: nothing pending
  const char junk[5] = {1, 2, 3, 4, 5};
  ASSERT_EQ(::write(sv[1], junk, sizeof junk), 5);
  auto r = sock.readFrame();
  ASSERT_TRUE(r);
  EXPECT_EQ(r->kind, Received::Kind::kFailure);
  EXPECT_EQ(r->failure, "short CAN read: 5 bytes (expected 16)");
  ::close(sv[1]);
}

TEST(CanLinkSeam, FailuresAreCountedByDirection) {
  Seam s;
  const char junk[3] = {1, 2, 3};
  ASSERT_EQ(::write(s.peer, junk, sizeof junk), 3);
  const LinkStatus& st = s.link->poll(0.0);  // the short read, then neutral frames written fine
  EXPECT_EQ(st.read_failures, 1);
  EXPECT_EQ(st.write_failures, 0);
  EXPECT_EQ(st.last_failure, "short CAN read: 3 bytes (expected 16)");
  EXPECT_EQ(st.last_read_failure, st.last_failure);
  EXPECT_EQ(st.last_write_failure, "");
  ::close(s.peer);  // now the writes fail too
  s.peer = ::socket(AF_UNIX, SOCK_SEQPACKET, 0);  // something for ~Seam to close
  ::signal(SIGPIPE, SIG_IGN);
  s.link->poll(0.05);
  EXPECT_EQ(st.write_failures, 2);  // both valve frames
  EXPECT_EQ(st.last_write_failure, "write(CAN) failed: Broken pipe");
  EXPECT_EQ(st.read_failures, 2);  // the peer's reset (it closed with frames unread)
  EXPECT_NE(st.last_read_failure.find("read(CAN) failed"), std::string::npos) << st.last_read_failure;
  EXPECT_EQ(st.last_failure, st.last_write_failure);  // the latest of the two
}

TEST(CanSocketSeam, WriteFailureCarriesTheErrnoText) {
  int sv[2];
  ASSERT_EQ(::socketpair(AF_UNIX, SOCK_SEQPACKET, 0, sv), 0);
  CanSocket sock = CanSocket::fromFd(sv[0]);
  ::close(sv[1]);
  ::signal(SIGPIPE, SIG_IGN);
  EXPECT_EQ(sock.writeFrame(frame(kSensor0, {1})), "write(CAN) failed: Broken pipe");
}

// ---------------------------------------------------------------- real SocketCAN

TEST(CanSocketOpen, AFailedOpenCarriesTheErrnoAndItsText) {
  // No such interface anywhere: here socket(PF_CAN) already fails (no AF_CAN), on a kernel
  // with CAN if_nametoindex does (ENODEV). Either way the caller gets the errno.
  try {
    CanSocket::openInterface("nosuchcan7", receiveFilters(mapFromRepo()));
    FAIL() << "opened an interface that does not exist";
  } catch (const std::system_error& e) {
    EXPECT_NE(e.code().value(), 0);
    const std::string what = e.what();
    EXPECT_NE(what.find(std::string(" failed: ") + std::strerror(e.code().value())), std::string::npos) << what;
  }
}

TEST(CanSocketVcan, RealSocketReceivesItsOwnLoopbackWhereTheKernelHasVcan) {
  if (::geteuid() == 0) {
    // best effort; failures show up as the skip reason below
    (void)std::system("ip link add dev vcan0 type vcan >/dev/null 2>&1");
    (void)std::system("ip link set up vcan0 >/dev/null 2>&1");
  }
  FrameMap m = mapFromRepo();
  std::optional<CanSocket> rx, tx;
  try {
    rx.emplace(CanSocket::openInterface("vcan0", receiveFilters(m)));
    tx.emplace(CanSocket::openInterface("vcan0", {}));
  } catch (const std::runtime_error& e) {
    GTEST_SKIP() << e.what();
  }
  ASSERT_EQ(tx->writeFrame(bjm1Sample(kBjm1Js0)), "");
  ASSERT_EQ(tx->writeFrame(frame(CAN_EFF_FLAG | 0x0CFDD699, {1, 2, 3})), "");  // filtered out
  std::optional<Received> r;
  for (int i = 0; i < 200 && !r; ++i) {
    r = rx->readFrame();
    if (!r) ::usleep(1000);
  }
  ASSERT_TRUE(r);
  ASSERT_EQ(r->kind, Received::Kind::kData);
  EXPECT_EQ(r->frame.can_id, kBjm1Js0);
  ::usleep(10000);
  EXPECT_FALSE(rx->readFrame());  // the other source address did not pass the filter
}
