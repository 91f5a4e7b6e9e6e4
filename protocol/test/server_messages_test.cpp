// The protocol's server side: every server message's builder output conforms to its own
// schema, and the binary edf_slice frame (layout, round trip, refusals). The client
// frames are in protocol_test.cpp.
#include <bit>
#include <cmath>
#include <limits>
#include <set>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "protocol/messages.hpp"
#include "protocol/test/examples.hpp"

namespace craneassist::protocol {
namespace {

using nlohmann::json;

bool contains(const std::string& text, std::string_view part) { return text.find(part) != std::string::npos; }

// ---- server messages --------------------------------------------------------------------

TEST(ServerMessages, EveryBuilderOutputConformsToItsSchema) {
  std::set<std::string> types;
  for (const auto& sample : examples::serverSamples()) {
    const json message = json::parse(sample.text);
    EXPECT_EQ(validate(message, sample.type), "") << sample.text;
    EXPECT_EQ(message.at("type"), sample.type);
    EXPECT_EQ(sample.text.rfind(R"({"type":")" + sample.type + "\"", 0), 0u) << "type is not the first key: " << sample.text;
    EXPECT_EQ(nlohmann::ordered_json::parse(sample.text).dump(), sample.text) << "not compact";
    types.insert(sample.type);
  }
  EXPECT_EQ(types, (std::set<std::string>{"welcome", "ack", "error", "status", "reference", "horizon", "map", "event", "event_history"}));
}

TEST(ServerMessages, AckHasTheDesignDocumentShape) {
  EXPECT_EQ(ackJson("g1"), R"({"type":"ack","id":"g1","ok":true})");
  EXPECT_EQ(ackJson("g1", ErrorInfo{"forbidden", "Viewers cannot command."}),
            R"({"type":"ack","id":"g1","ok":false,"error":{"code":"forbidden","message":"Viewers cannot command."}})");
}

TEST(ServerMessages, ASchemaNoticesAnAckThatContradictsItself) {
  EXPECT_EQ(validate(json::parse(R"({"type":"ack","id":"g1","ok":false})"), "ack"), "error: is required");
  EXPECT_EQ(validate(json::parse(R"({"type":"ack","id":"g1","ok":true,"error":{"code":"x","message":"y"}})"), "ack"),
            "error: not allowed here");
}

TEST(ServerMessages, ErrorIsCodeAndMessage) {
  EXPECT_EQ(errorJson(ErrorInfo{"hello_required", "Send hello first."}),
            R"({"type":"error","code":"hello_required","message":"Send hello first."})");
}

TEST(ServerMessages, StatusStopReasonAndGoalAreNullOrObjects) {
  const json idle = json::parse(statusJson(examples::idleStatus()));
  EXPECT_TRUE(idle.at("stop_reason").is_null());
  EXPECT_TRUE(idle.at("goal").is_null());
  const json stopped = json::parse(statusJson(examples::stoppedStatus()));
  EXPECT_EQ(stopped.at("stop_reason"), json::parse(R"({"code":"operator_link_lost","text":"The operator's heartbeat lapsed for 0.5 s."})"));
  EXPECT_EQ(stopped.at("goal"), json::parse(R"({"x":5.5,"y":1.5,"z":1.5,"yaw":0.0})"));
  EXPECT_EQ(stopped.at("state"), "stopped");
}

TEST(ServerMessages, AGateHeldAtUnobservedSpaceSaysSo) {
  Status s = examples::movingStatus();
  s.mode = "manual";
  s.gate = 0.0;
  s.gate_link = "arm";
  s.gate_reason = "unobserved";
  const json j = json::parse(statusJson(s));
  EXPECT_EQ(j.at("gate_link"), "arm");
  EXPECT_EQ(j.at("gate_reason"), "unobserved");
  EXPECT_EQ(validate(j, "status"), "");
  json bad = j;
  bad["gate_reason"] = "fog";
  EXPECT_NE(validate(bad, "status"), "");
}

TEST(ServerMessages, AProvisionalPlanAndItsLooksAreInTheStatus) {
  Status s = examples::movingStatus();
  s.plan_provisional = true;
  s.looks = 2;
  const json j = json::parse(statusJson(s));
  EXPECT_EQ(j.at("plan_provisional"), true);
  EXPECT_EQ(j.at("looks"), 2);
  EXPECT_EQ(validate(j, "status"), "");
  json bad = j;
  bad["looks"] = -1;
  EXPECT_NE(validate(bad, "status"), "");
  bad = j;
  bad.erase("plan_provisional");
  EXPECT_NE(validate(bad, "status"), "");
}

TEST(ServerMessages, TheLiveLidarsLinksAreInTheStatus) {
  Status s = examples::movingStatus();
  s.lidars.push_back({"column_avia_left", "sampling", 0.04, 25000, 3, 1, 7, 0, ""});
  s.lidars.push_back({"boom_mid360", "searching", std::nullopt, 0, 0, 0, 0, 0, "work state idle"});
  const json j = json::parse(statusJson(s));
  ASSERT_EQ(j.at("lidars").size(), 2u);
  EXPECT_EQ(j.at("lidars")[0].at("name"), "column_avia_left");
  EXPECT_EQ(j.at("lidars")[0].at("lost"), 3);
  EXPECT_EQ(j.at("lidars")[0].at("foreign"), 7);
  EXPECT_NEAR(j.at("lidars")[0].at("age").get<double>(), 0.04, 1e-12);
  EXPECT_TRUE(j.at("lidars")[1].at("age").is_null()) << "no cloud yet";
  EXPECT_EQ(validate(j, "status"), "");
  json bad = j;
  bad["lidars"][0]["state"] = "dreaming";
  EXPECT_NE(validate(bad, "status"), "");
  bad = j;
  bad["lidars"][0].erase("lost");
  EXPECT_NE(validate(bad, "status"), "");
}

TEST(ServerMessages, StatusCarriesEveryMemberUnderItsOwnName) {
  const Status s = examples::movingStatus();
  const json j = json::parse(statusJson(s));
  EXPECT_EQ(j.size(), 31u);  // "type" and the 30 members of Status
  EXPECT_EQ(j.at("lidars"), json::array());
  EXPECT_EQ(j.at("plan_provisional"), false);
  EXPECT_EQ(j.at("looks"), 0);
  EXPECT_TRUE(j.at("gate").is_null()) << "auto mode: no gate";
  EXPECT_TRUE(j.at("gate_link").is_null());
  EXPECT_TRUE(j.at("gate_reason").is_null());
  EXPECT_EQ(j.at("seq"), s.seq);
  EXPECT_EQ(j.at("time"), s.time);
  EXPECT_EQ(j.at("q").get<std::vector<double>>(), std::vector<double>(s.q.begin(), s.q.end()));
  EXPECT_EQ(j.at("qd").at(2), s.qd[2]);
  EXPECT_EQ(j.at("gripper").at("z"), s.gripper.z);
  EXPECT_EQ(j.at("sway_angles").at(1), s.sway_angles[1]);
  EXPECT_EQ(j.at("clearance").at(2), s.clearance[2]);
  EXPECT_EQ(j.at("solve_ms"), s.solve_ms);
  EXPECT_EQ(j.at("iterations"), s.iterations);
  EXPECT_EQ(j.at("solver_status"), s.solver_status);
  EXPECT_EQ(j.at("eta"), s.eta);
  EXPECT_EQ(j.at("authority_holder"), s.authority_holder);
  EXPECT_EQ(j.at("loop_overruns"), s.loop_overruns);
  EXPECT_EQ(j.at("map_age"), s.map_age);
  EXPECT_EQ(j.at("map_version"), s.map_version);
}

TEST(ServerMessages, UnknownEtaAndMapAgeBecomeNull) {
  const json j = json::parse(statusJson(examples::idleStatus()));  // eta NaN, map_age +inf
  EXPECT_TRUE(j.at("eta").is_null());
  EXPECT_TRUE(j.at("map_age").is_null());
  EXPECT_EQ(validate(j, "status"), "");
}

TEST(ServerMessages, NonFiniteNumbersElsewhereAreRefusedByName) {
  Status s = examples::movingStatus();
  s.q[3] = std::numeric_limits<double>::quiet_NaN();
  try {
    statusJson(s);
    FAIL() << "a NaN joint was serialised";
  } catch (const std::invalid_argument& e) {
    EXPECT_TRUE(contains(e.what(), "status.q[3]")) << e.what();
  }
  Horizon h = examples::horizon();
  h.frames[1].points[2][0] = std::numeric_limits<double>::infinity();
  EXPECT_THROW(horizonJson(h), std::invalid_argument);
  MapVoxels m = examples::map();
  m.centres[0][2] = std::numeric_limits<float>::infinity();
  EXPECT_THROW(mapJson(m), std::invalid_argument);
}

TEST(ServerMessages, WelcomeNamesTheProtocolVersionAndNestsTheCrane) {
  const json j = json::parse(welcomeJson(examples::welcome()));
  EXPECT_EQ(j.at("protocol"), kVersion);
  EXPECT_EQ(j.at("role"), "operator");
  EXPECT_EQ(j.at("crane").at("joints").size(), 7u);
  EXPECT_EQ(j.at("crane").at("joints").at(3), json::parse(R"({"name":"telescope","unit":"m","actuated":true,"min":0.0,"max":2.0,"max_velocity":0.4})"));
  EXPECT_EQ(j.at("crane").at("boom_pivot"), json::parse("[0.25, 0.0, 2.45]"));
  EXPECT_EQ(j.at("crane").at("reach"), 9.55);
}

TEST(ServerMessages, FramesAreTimeAndSkeletonPoints) {
  const Reference r = examples::reference();
  const json j = json::parse(referenceJson(r));
  EXPECT_EQ(j.at("plan_id"), r.plan_id);
  EXPECT_EQ(j.at("frames").size(), r.frames.size());
  EXPECT_EQ(j.at("frames").at(1).at("t"), r.frames[1].t);
  EXPECT_EQ(j.at("frames").at(1).at("points").at(2).get<std::vector<double>>(),
            std::vector<double>(r.frames[1].points[2].begin(), r.frames[1].points[2].end()));
  const json h = json::parse(horizonJson(examples::horizon()));
  EXPECT_EQ(h.at("min_clearance"), json::parse("[1.7, 0.6, 0.31]"));
}

TEST(ServerMessages, MapVoxelsPrintAsTheirShortestDecimals) {
  const std::string text = mapJson(examples::map());
  EXPECT_TRUE(contains(text, R"("voxels":[[4.05,1.05,0.05],[4.05,1.15,0.05],[-2.95,3.05,1.95]])")) << text;
  EXPECT_NE(static_cast<double>(4.05f), 4.05);  // what a plain float-to-double conversion would print
}

TEST(ServerMessages, InvalidUtf8InAStringIsReplacedNotThrown) {
  Event e = examples::event();
  e.text = "bad \xff byte";
  std::string text;
  ASSERT_NO_THROW(text = eventJson(e));
  EXPECT_TRUE(contains(text, "bad \xEF\xBF\xBD byte")) << text;  // U+FFFD
}

TEST(ServerMessages, SchemaTextAndValidateKnowOnlyTheMessageTypes) {
  EXPECT_TRUE(contains(std::string(schemaText("goal")), "urn:craneassist:protocol:v1:goal"));
  EXPECT_TRUE(schemaText("nonsense").empty());
  EXPECT_FALSE(validate(json::parse(R"({"type":"nonsense"})"), "nonsense").empty());
}

// ---- edf_slice --------------------------------------------------------------------------

TEST(EdfSlice, RoundTripKeepsEveryField) {
  const EdfSlice s = examples::edfSlice();
  const EdfSlice back = decodeEdfSlice(encodeEdfSlice(s));
  EXPECT_EQ(back.version, s.version);
  EXPECT_EQ(back.stamp, s.stamp);
  EXPECT_EQ(back.z, s.z);
  EXPECT_EQ(back.x0, s.x0);
  EXPECT_EQ(back.y0, s.y0);
  EXPECT_EQ(back.resolution, s.resolution);
  EXPECT_EQ(back.max_distance, s.max_distance);
  EXPECT_EQ(back.nx, s.nx);
  EXPECT_EQ(back.ny, s.ny);
  EXPECT_EQ(back.cells, s.cells);
}

TEST(EdfSlice, EmptySliceRoundTrips) {
  EdfSlice s;
  const std::string bytes = encodeEdfSlice(s);
  EXPECT_EQ(bytes.size(), 56u);
  EXPECT_TRUE(decodeEdfSlice(bytes).cells.empty());
}

std::uint8_t byteAt(const std::string& b, std::size_t i) { return static_cast<std::uint8_t>(b[i]); }

// The layout of protocol/README.md, byte by byte; IEEE 754 patterns written out by hand.
TEST(EdfSlice, LayoutIsTheDocumentedLittleEndianHeader) {
  EdfSlice s;
  s.version = 0x0102030405060708ull;
  s.stamp = 1.0;           // 0x3FF0000000000000
  s.z = 1.0f;              // 0x3F800000
  s.x0 = -2.0f;            // 0xC0000000
  s.y0 = 0.5f;             // 0x3F000000
  s.resolution = 0.1f;     // 0x3DCCCCCD
  s.max_distance = 3.0f;   // 0x40400000
  s.nx = 3;
  s.ny = 0x0102;
  s.cells.assign(3 * 0x0102, 0);
  s.cells[0] = 7;
  s.cells[1] = 255;
  s.cells[3] = 9;  // (x 0, y 1)
  const std::string b = encodeEdfSlice(s);
  ASSERT_EQ(b.size(), 56u + 3 * 0x0102);
  EXPECT_EQ(b.substr(0, 4), "CEDF");
  EXPECT_EQ(byteAt(b, 4), kVersion);
  EXPECT_EQ(byteAt(b, 5), 0);
  EXPECT_EQ(byteAt(b, 6), 56);
  EXPECT_EQ(byteAt(b, 7), 0);
  for (int i = 0; i < 8; ++i) EXPECT_EQ(byteAt(b, 8 + i), 8 - i) << "version byte " << i;
  EXPECT_EQ(byteAt(b, 16 + 6), 0xF0);
  EXPECT_EQ(byteAt(b, 16 + 7), 0x3F);
  EXPECT_EQ(byteAt(b, 24 + 3), 0x3F);
  EXPECT_EQ(byteAt(b, 24 + 2), 0x80);
  EXPECT_EQ(byteAt(b, 28 + 3), 0xC0);
  EXPECT_EQ(byteAt(b, 32 + 3), 0x3F);
  EXPECT_EQ(byteAt(b, 36 + 0), 0xCD);
  EXPECT_EQ(byteAt(b, 36 + 1), 0xCC);
  EXPECT_EQ(byteAt(b, 36 + 2), 0xCC);
  EXPECT_EQ(byteAt(b, 36 + 3), 0x3D);
  EXPECT_EQ(byteAt(b, 40 + 3), 0x40);
  EXPECT_EQ(byteAt(b, 40 + 2), 0x40);
  EXPECT_EQ(byteAt(b, 44), 3);
  EXPECT_EQ(byteAt(b, 45), 0);
  EXPECT_EQ(byteAt(b, 48), 0x02);
  EXPECT_EQ(byteAt(b, 49), 0x01);
  for (int i = 52; i < 56; ++i) EXPECT_EQ(byteAt(b, i), 0) << "layers byte " << i;  // no unobserved plane
  EXPECT_EQ(byteAt(b, 56), 7);
  EXPECT_EQ(byteAt(b, 57), 255);
  EXPECT_EQ(byteAt(b, 56 + 3), 9);
}

std::string decodeError(std::string_view bytes) {
  try {
    decodeEdfSlice(bytes);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return {};
}

TEST(EdfSlice, TheUnobservedPlaneFollowsTheCellsWithLayersBitZero) {
  EdfSlice s = examples::edfSlice();  // 5 x 3
  s.unobserved.assign(s.cells.size(), 0);
  s.unobserved[0] = 1;
  s.unobserved[7] = 1;  // (x 2, y 1)
  const std::string b = encodeEdfSlice(s);
  ASSERT_EQ(b.size(), 56u + 2 * 15);
  EXPECT_EQ(byteAt(b, 52), 1);
  for (int i = 53; i < 56; ++i) EXPECT_EQ(byteAt(b, i), 0);
  EXPECT_EQ(byteAt(b, 56 + 15), 1);
  EXPECT_EQ(byteAt(b, 56 + 15 + 7), 1);
  const EdfSlice back = decodeEdfSlice(b);
  EXPECT_EQ(back.cells, s.cells);
  EXPECT_EQ(back.unobserved, s.unobserved);
  // The bit without its plane, or a plane without the bit, is refused.
  EXPECT_TRUE(contains(decodeError(b.substr(0, b.size() - 15)), "15 cells in 2 plane(s), but the frame carries 15"))
      << decodeError(b.substr(0, b.size() - 15));
  std::string no_bit = b;
  no_bit[52] = 0;
  EXPECT_TRUE(contains(decodeError(no_bit), "15 cells in 1 plane(s), but the frame carries 30")) << decodeError(no_bit);
  s.unobserved.pop_back();
  EXPECT_THROW(encodeEdfSlice(s), std::invalid_argument);
}

TEST(EdfSlice, AFiftyTwoByteHeaderOfTheFirstRevisionStillDecodes) {
  const EdfSlice s = examples::edfSlice();
  std::string frame = encodeEdfSlice(s);
  frame.erase(52, 4);  // no layers field
  frame[6] = 52;
  const EdfSlice back = decodeEdfSlice(frame);
  EXPECT_EQ(back.cells, s.cells);
  EXPECT_TRUE(back.unobserved.empty());
}

TEST(EdfSlice, ShortFrameIsRefused) {
  EXPECT_TRUE(contains(decodeError(""), "frame of 0 bytes is shorter than the 8-byte preamble"));
  EXPECT_TRUE(contains(decodeError("CEDF\x01"), "frame of 5 bytes"));
  const std::string frame = encodeEdfSlice(examples::edfSlice());
  EXPECT_TRUE(contains(decodeError(frame.substr(0, 30)), "shorter than its 56-byte header")) << decodeError(frame.substr(0, 30));
}

TEST(EdfSlice, WrongMagicIsRefused) {
  std::string frame = encodeEdfSlice(examples::edfSlice());
  frame[0] = 'X';
  EXPECT_TRUE(contains(decodeError(frame), "wrong magic"));
}

TEST(EdfSlice, OtherProtocolVersionIsRefused) {
  std::string frame = encodeEdfSlice(examples::edfSlice());
  frame[4] = static_cast<char>(kVersion + 1);
  EXPECT_TRUE(contains(decodeError(frame), "protocol version " + std::to_string(kVersion + 1))) << decodeError(frame);
}

TEST(EdfSlice, HeaderLengthBelowTheLayoutIsRefused) {
  std::string frame = encodeEdfSlice(examples::edfSlice());
  frame[6] = 40;
  EXPECT_TRUE(contains(decodeError(frame), "header length 40 is below the 52 bytes")) << decodeError(frame);
}

TEST(EdfSlice, CellCountMustMatchNxTimesNy) {
  const std::string frame = encodeEdfSlice(examples::edfSlice());  // 5 × 3
  EXPECT_TRUE(contains(decodeError(frame.substr(0, frame.size() - 1)), "5 × 3 = 15 cells in 1 plane(s), but the frame carries 14"))
      << decodeError(frame.substr(0, frame.size() - 1));
  EXPECT_TRUE(contains(decodeError(frame + "x"), "carries 16"));
  std::string huge = frame;
  for (int i = 44; i < 52; ++i) huge[i] = '\xff';  // nx = ny = 2^32 - 1: the product must not wrap
  EXPECT_TRUE(contains(decodeError(huge), "18446744065119617025 cells")) << decodeError(huge);
}

TEST(EdfSlice, ALongerHeaderIsSkipped) {
  const EdfSlice s = examples::edfSlice();
  std::string frame = encodeEdfSlice(s);
  frame.insert(56, "ext!");
  frame[6] = 60;
  EXPECT_EQ(decodeEdfSlice(frame).cells, s.cells);
}

TEST(EdfSlice, EncodeRefusesCellsThatDoNotFillTheGrid) {
  EdfSlice s = examples::edfSlice();
  s.cells.pop_back();
  EXPECT_THROW(encodeEdfSlice(s), std::invalid_argument);
}

}  // namespace
}  // namespace craneassist::protocol
