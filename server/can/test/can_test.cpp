// Frame codecs against frames written by hand, the frame-map validation and error frames.
// The socket path over the transport seam is in can_link_test.cpp.
#include "server/can/test/can_test_support.hpp"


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

TEST(SensorCodec, EncodingWritesTheHandWrittenBytesAndDecodesBackToTheCounts) {
  FrameMap m = mapFromRepo();
  std::array<double, kJointSlots> q{};
  q[0] = 1.2345;
  q[1] = -0.5;
  q[3] = 2.5;
  const can_frame f = encodeSensor(m, 0, q);
  EXPECT_EQ(f.can_id, kSensor0);
  ASSERT_EQ(f.can_dlc, 8);
  const std::array<std::uint8_t, 8> expected = {0x39, 0x30, 0x78, 0xEC, 0x00, 0x00, 0xC4, 0x09};
  for (int i = 0; i < 8; ++i) EXPECT_EQ(f.data[i], expected[i]) << "byte " << i;
  // Degrees, a value between counts (rounded), and a NaN (the offset, never "error").
  std::array<double, kJointSlots> r{};
  r[4] = 0.123456;
  r[5] = 15.0 * std::numbers::pi / 180.0;
  r[6] = std::numeric_limits<double>::quiet_NaN();
  const Decoded d = decodeFrame(m, encodeSensor(m, 1, r));
  ASSERT_TRUE(d.sensor.valid) << d.sensor.why_invalid;
  EXPECT_NEAR(d.sensor.joints[4], 0.123456, 0.5e-4 + 1e-12);
  EXPECT_NEAR(d.sensor.joints[5], r[5], 1e-12);
  EXPECT_EQ(d.sensor.joints[6], 0.0);
}

TEST(SensorCodec, ValuesBeyondAFieldsRangeAreClippedNotWrappedNorSentAsNotAvailable) {
  FrameMap m = mapFromRepo();
  std::array<double, kJointSlots> q{};
  q[0] = 1e6;    // signed slew: the largest count
  q[1] = -1e6;   // signed boom: the smallest
  q[3] = 1e6;    // unsigned telescope: below "error" and "not available"
  const Decoded d = decodeFrame(m, encodeSensor(m, 0, q));
  ASSERT_TRUE(d.sensor.valid) << d.sensor.why_invalid;
  EXPECT_GT(d.sensor.joints[0], 0.0);
  EXPECT_LT(d.sensor.joints[1], 0.0);
  EXPECT_GT(d.sensor.joints[3], 0.0);
  q[3] = -5.0;  // unsigned: 0 counts, not a wrap to the top
  const Decoded low = decodeFrame(m, encodeSensor(m, 0, q));
  ASSERT_TRUE(low.sensor.valid) << low.sensor.why_invalid;
  EXPECT_EQ(low.sensor.joints[3], m.sensors[0].fields[3].offset);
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

TEST(ValveCodec, DecodingIsTheInverseOfEncodingAndIgnoresOtherFrames) {
  FrameMap m = mapFromRepo();
  ValveCommand c;
  c.spool = {0.5, -0.25, 1.0, -1.0, 0.125};
  ValveCommand back;
  std::vector<int> seen;
  for (const can_frame& f : encodeValves(m, c)) seen.push_back(decodeValves(m, f, back));
  ASSERT_EQ(seen.size(), m.valves.size());
  for (std::size_t i = 0; i < seen.size(); ++i) EXPECT_EQ(seen[i], static_cast<int>(i));
  for (int k = 0; k < kFunctions; ++k) EXPECT_NEAR(back.spool[k], c.spool[k], 0.5 / m.valves[0].full_scale) << k;
  ValveCommand untouched;
  EXPECT_EQ(decodeValves(m, frame(kSensor0, {0, 0, 0, 0, 0, 0, 0, 0}), untouched), -1);
  can_frame short_frame = encodeValves(m, c)[0];
  short_frame.can_dlc = 1;
  EXPECT_EQ(decodeValves(m, short_frame, untouched), -1);
  for (int k = 0; k < kFunctions; ++k) EXPECT_EQ(untouched.spool[k], 0.0);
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
      {[](json& j) { j["timeouts"].erase("valve_controller_timeout_s"); }, "can.timeouts.valve_controller_timeout_s: missing"},
      {[](json& j) { j["timeouts"]["valve_controller_timeout_s"] = 0.03; },
       "can.timeouts.valve_controller_timeout_s: must be at least two valve periods"},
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
