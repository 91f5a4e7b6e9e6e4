// What can-dump prints (frame_format.hpp): the text line and the JSON object for every
// kind of frame, against lines written by hand.
#include <numbers>
#include <string>

#include <gtest/gtest.h>
#include <linux/can/error.h>

#include "server/can/frame_format.hpp"
#include "server/can/test/tools_test_support.hpp"

using namespace craneassist::can;
using namespace craneassist::can::test;
using nlohmann::json;

TEST(DumpText, Bjm1ShowsEachAxisWithItsFunctionAndEveryButtonState) {
  // byte 8 = 0xFE: buttons 9-11 n/a, button 12 (bits 1-2) error
  const can_frame f = frame(kBjm1Js0, {0x10, 0x96, 0x44, 0x3F, 0xFF, 0x70, 0xFF, 0xFE});
  EXPECT_EQ(formatFrameText(shippedMap(), data(f), 1.5),
            "1.500000 0CFDD633 [8] 10 96 44 3F FF 70 FF FE  joystick 0 (SA 0x33) BJM1: x +0.600 (slew +0.600), "
            "y -0.253 (boom +0.253); buttons 1:on(enable) 2:n/a 3:off 4:off 5:n/a 6:n/a 7:n/a 8:n/a 9:n/a 10:n/a "
            "11:n/a 12:error");
}

TEST(DumpText, Ejm1AndTheSecondJoysticksBjm1NameTheirBindingsAndTheModeButton) {
  const FrameMap map = shippedMap();
  EXPECT_EQ(formatFrameText(map, data(frame(kEjm1Js1, {0x01, 0x00, 0x04, 0x19, 0x10, 0xFA, 0xFF, 0xFF})), 0.25),
            "0.250000 0CFDD734 [8] 01 00 04 19 10 FA FF FF  joystick 1 (SA 0x34) EJM1: grip_x +0.000 (unbound), "
            "grip_y -0.100 (unbound), theta +1.000 (rotator +1.000)");
  // x neutral, y positive 1000 (arm sign -1: -1.000); button 2 (mode) on
  EXPECT_EQ(formatFrameText(map, data(frame(kBjm1Js1, {0x01, 0x00, 0x10, 0xFA, 0xFF, 0x10, 0x00, 0x00})), 0.0),
            "0.000000 0CFDD634 [8] 01 00 10 FA FF 10 00 00  joystick 1 (SA 0x34) BJM1: x +0.000 (telescope +0.000), "
            "y +1.000 (arm -1.000); buttons 1:off 2:on(mode) 3:off 4:off 5:off 6:off 7:off 8:off 9:off 10:off "
            "11:off 12:off");
}

TEST(DumpText, SensorFieldsAreShownInSiUnitsWithTheirJoints) {
  const FrameMap map = shippedMap();
  // 12345 * 1e-4 rad, -5000 * 1e-4 rad, 0, 2500 * 1e-3 m
  EXPECT_EQ(formatFrameText(map, data(frame(kSensor0, {0x39, 0x30, 0x78, 0xEC, 0x00, 0x00, 0xC4, 0x09})), 2.0),
            "2.000000 18FF1080 [8] 39 30 78 EC 00 00 C4 09  sensor 0 (0x18FF1080): slew_angle 1.2345 rad (joint 0 slew), "
            "boom_angle -0.5 rad (joint 1 boom), arm_angle 0 rad (joint 2 arm), telescope_length 2.5 m (joint 3 telescope)");
  // rotator 10000 * 1e-4 rad; sway 1500 and -1000 * 0.01 deg: 15 deg = 0.261799 rad, -10 deg = -0.174533 rad
  EXPECT_EQ(formatFrameText(map, data(frame(kSensor1, {0x10, 0x27, 0xDC, 0x05, 0x18, 0xFC})), 2.0),
            "2.000000 18FF1180 [6] 10 27 DC 05 18 FC  sensor 1 (0x18FF1180): rotator_angle 1 rad (joint 4 rotator), "
            "sway_x 0.261799 rad = 15 deg (joint 5 sway 1), sway_y -0.174533 rad = -10 deg (joint 6 sway 2)");
}

TEST(DumpText, InvalidFramesSayWhyAndUnknownIdsAreNotInTheMap) {
  const FrameMap map = shippedMap();
  EXPECT_EQ(formatFrameText(map, data(frame(kBjm1Js0, {0x02, 0x00, 0x01, 0x00, 0xFF, 0x40, 0xFF, 0xFF})), 0.0),
            "0.000000 0CFDD633 [8] 02 00 01 00 FF 40 FF FF  joystick 0 (SA 0x33) BJM1: INVALID: axis x: neutral status "
            "is error");
  EXPECT_EQ(formatFrameText(map, data(frame(kBjm1Js1, {0x01, 0x00})), 0.0),
            "0.000000 0CFDD634 [2] 01 00  joystick 1 (SA 0x34) BJM1: INVALID: dlc 2 (expected 8)");
  EXPECT_EQ(formatFrameText(map, data(frame(kSensor0, {0x39, 0x30, 0x78, 0xEC, 0x00, 0x00, 0xFF, 0xFF})), 0.0),
            "0.000000 18FF1080 [8] 39 30 78 EC 00 00 FF FF  sensor 0 (0x18FF1080): INVALID: telescope_length: not available");
  EXPECT_EQ(formatFrameText(map, data(frame(0x080, {0x01, 0x02})), 0.0), "0.000000      080 [2] 01 02  not in the map");
  EXPECT_EQ(formatFrameText(map, data(frame(CAN_EFF_FLAG | 0x0CFDD699, {})), 0.0),
            "0.000000 0CFDD699 [0]  not in the map");  // a joystick PGN from a source the map does not know
  EXPECT_EQ(formatFrameText(map, data(frame(CAN_EFF_FLAG | CAN_RTR_FLAG | 0x18FF1080, {})), 0.0),
            "0.000000 18FF1080 [0]  remote request (not decoded)");
}

TEST(DumpText, ErrorFramesAndReadFailuresAreInWords) {
  const FrameMap map = shippedMap();
  // CAN_ERR_CRTL (0x004) | CAN_ERR_CNT (0x200): tx passive, counters 130 / 12
  EXPECT_EQ(formatFrameText(map, errorFrame(frame(CAN_ERR_FLAG | CAN_ERR_CRTL | CAN_ERR_CNT,
                                                  {0, CAN_ERR_CRTL_TX_PASSIVE, 0, 0, 0, 0, 130, 12})), 3.0),
            "3.000000 00000204 [8] 00 20 00 00 00 00 82 0C  error frame: error passive (tx errors 130, rx errors 12)");
  EXPECT_EQ(formatFrameText(map, errorFrame(frame(CAN_ERR_FLAG | CAN_ERR_BUSOFF, {0, 0, 0, 0, 0, 0, 0, 0})), 3.0),
            "3.000000 00000040 [8] 00 00 00 00 00 00 00 00  error frame: bus-off");
  Received failure;
  failure.kind = Received::Kind::kFailure;
  failure.failure = "short CAN read: 5 bytes (expected 16)";
  EXPECT_EQ(formatFrameText(map, failure, 4.0), "4.000000 READ FAILURE: short CAN read: 5 bytes (expected 16)");
}

TEST(DumpJson, JoystickObjectCarriesAxesFunctionsAndButtonStates) {
  const json j = formatFrameJson(
      shippedMap(), data(frame(kBjm1Js0, {0x10, 0x96, 0x44, 0x3F, 0xFF, 0x70, 0xFF, 0xFE})), 1.5);
  EXPECT_EQ(j["t"], 1.5);
  EXPECT_EQ(j["id"], "0x0CFDD633");
  EXPECT_EQ(j["extended"], true);
  EXPECT_EQ(j["dlc"], 8);
  EXPECT_EQ(j["data"], "1096443FFF70FFFE");
  EXPECT_EQ(j["kind"], "joystick");
  EXPECT_EQ(j["joystick"], 0);
  EXPECT_EQ(j["source_address"], 0x33);
  EXPECT_EQ(j["message"], "BJM1");
  EXPECT_EQ(j["valid"], true);
  ASSERT_EQ(j["axes"].size(), 2u);
  EXPECT_EQ(j["axes"][0]["axis"], "x");
  EXPECT_DOUBLE_EQ(j["axes"][0]["value"].get<double>(), 0.6);
  EXPECT_EQ(j["axes"][0]["functions"][0]["function"], "slew");
  EXPECT_DOUBLE_EQ(j["axes"][0]["functions"][0]["value"].get<double>(), 0.6);
  EXPECT_EQ(j["axes"][1]["functions"][0]["function"], "boom");
  EXPECT_DOUBLE_EQ(j["axes"][1]["functions"][0]["value"].get<double>(), 0.253);
  ASSERT_EQ(j["buttons"].size(), 12u);
  EXPECT_EQ(j["buttons"][0], "on");
  EXPECT_EQ(j["buttons"][1], "not_available");
  EXPECT_EQ(j["buttons"][2], "off");
  EXPECT_EQ(j["buttons"][11], "error");
  EXPECT_EQ(j["enable"], "on");
  EXPECT_FALSE(j.contains("mode"));  // the mode button is on joystick 1
  // the line a script reads is the object's compact dump: one line, parseable
  EXPECT_EQ(json::parse(j.dump()), j);
  EXPECT_EQ(j.dump().find('\n'), std::string::npos);
}

TEST(DumpJson, SensorErrorUnknownInvalidAndFailureObjects) {
  const FrameMap map = shippedMap();
  json j = formatFrameJson(map, data(frame(kSensor1, {0x10, 0x27, 0xDC, 0x05, 0x18, 0xFC})), 0.0);
  EXPECT_EQ(j["kind"], "sensor");
  EXPECT_EQ(j["frame"], 1);
  ASSERT_EQ(j["fields"].size(), 3u);
  EXPECT_EQ(j["fields"][1]["name"], "sway_x");
  EXPECT_EQ(j["fields"][1]["joint"], 5);
  EXPECT_EQ(j["fields"][1]["unit"], "rad");
  EXPECT_NEAR(j["fields"][1]["value"].get<double>(), 15.0 * std::numbers::pi / 180.0, 1e-12);
  EXPECT_NEAR(j["fields"][1]["deg"].get<double>(), 15.0, 1e-9);
  EXPECT_FALSE(j["fields"][0].contains("deg"));

  j = formatFrameJson(map, errorFrame(frame(CAN_ERR_FLAG | CAN_ERR_BUSOFF, {0, 0, 0, 0, 0, 0, 0, 0})), 0.0);
  EXPECT_EQ(j["kind"], "error");
  EXPECT_EQ(j["error"], "bus-off");
  EXPECT_EQ(j["bus_off"], true);
  EXPECT_FALSE(j.contains("tx_error_count"));

  j = formatFrameJson(map, data(frame(0x080, {1})), 0.0);
  EXPECT_EQ(j["kind"], "unknown");
  EXPECT_EQ(j["id"], "0x080");
  EXPECT_EQ(j["extended"], false);
  EXPECT_EQ(j["meaning"], "not in the map");

  j = formatFrameJson(map, data(frame(kSensor0, {0x39, 0x30, 0x78, 0xEC, 0x00, 0x00, 0xFE, 0xFF})), 0.0);
  EXPECT_EQ(j["kind"], "sensor");
  EXPECT_EQ(j["valid"], false);
  EXPECT_EQ(j["why_invalid"], "telescope_length: error");
  EXPECT_FALSE(j.contains("fields"));

  j = formatFrameJson(map, data(frame(kBjm1Js0, {0x01, 0x00})), 0.0);
  EXPECT_EQ(j["valid"], false);
  EXPECT_EQ(j["why_invalid"], "dlc 2 (expected 8)");

  Received failure;
  failure.kind = Received::Kind::kFailure;
  failure.failure = "read(CAN) failed: Network is down";
  j = formatFrameJson(map, failure, 7.0);
  EXPECT_EQ(j, json({{"t", 7.0}, {"kind", "failure"}, {"failure", "read(CAN) failed: Network is down"}}));
}
