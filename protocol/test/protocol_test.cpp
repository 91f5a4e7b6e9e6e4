// The protocol's client frames: typed values, or refusals that name the field. Server
// messages and the edf_slice frame are in server_messages_test.cpp.
//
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

template <class T>
T parseAs(std::string_view text) {
  const ParseResult result = parseClientMessage(text);
  if (const auto* error = std::get_if<ParseError>(&result)) {
    ADD_FAILURE() << "refused: " << error->code << ": " << error->message << "\n  " << text;
    return T{};
  }
  const auto& message = std::get<ClientMessage>(result);
  if (!std::holds_alternative<T>(message)) {
    ADD_FAILURE() << "parsed as " << typeName(message) << ": " << text;
    return T{};
  }
  return std::get<T>(message);
}

ParseError refusal(std::string_view text) {
  const ParseResult result = parseClientMessage(text);
  if (const auto* error = std::get_if<ParseError>(&result)) return *error;
  ADD_FAILURE() << "accepted: " << text;
  return {};
}

bool contains(const std::string& text, std::string_view part) { return text.find(part) != std::string::npos; }

// ---- client messages that conform -------------------------------------------------------

TEST(ClientMessages, HelloCarriesRoleTokenAndTheOptionalFields) {
  const auto minimal = parseAs<Hello>(R"({"type":"hello","role":"operator","token":"cab-secret"})");
  EXPECT_EQ(minimal.role, Role::kOperator);
  EXPECT_EQ(minimal.token, "cab-secret");
  EXPECT_EQ(minimal.client, "");
  EXPECT_FALSE(minimal.protocol.has_value());

  const auto full = parseAs<Hello>(R"({"type":"hello","role":"viewer","token":"v","client":"Büro Süd","protocol":1})");
  EXPECT_EQ(full.role, Role::kViewer);
  EXPECT_EQ(full.client, "Büro Süd");
  EXPECT_EQ(full.protocol, 1);
  EXPECT_STREQ(toString(full.role), "viewer");
  EXPECT_STREQ(toString(Role::kOperator), "operator");
}

TEST(ClientMessages, HelloProtocolWrittenAsIntegralFloatIsAnInteger) {
  EXPECT_EQ(parseAs<Hello>(R"({"type":"hello","role":"viewer","token":"v","protocol":2.0})").protocol, 2);
}

TEST(ClientMessages, HeartbeatHasNoIdAndIsNoCommand) {
  const ParseResult r = parseClientMessage(R"({"type":"heartbeat"})");
  ASSERT_TRUE(std::holds_alternative<ClientMessage>(r));
  const auto& m = std::get<ClientMessage>(r);
  EXPECT_TRUE(std::holds_alternative<Heartbeat>(m));
  EXPECT_STREQ(typeName(m), "heartbeat");
  EXPECT_EQ(commandId(m), "");
  EXPECT_FALSE(isCommand(m));
}

TEST(ClientMessages, GoalCarriesTheFourPoseFields) {
  const auto goal = parseAs<Goal>(R"({"type":"goal","id":"g1","pose":{"x":5.5,"y":1.5,"z":1.5,"yaw":-0.25}})");
  EXPECT_EQ(goal.id, "g1");
  EXPECT_EQ(goal.pose.x, 5.5);
  EXPECT_EQ(goal.pose.y, 1.5);
  EXPECT_EQ(goal.pose.z, 1.5);
  EXPECT_EQ(goal.pose.yaw, -0.25);
}

TEST(ClientMessages, GoalAtTheBoundsAndAnIdOf64PrintableCharacters) {
  const std::string id = " !~" + std::string(61, 'a');
  const auto goal = parseAs<Goal>(R"({"type":"goal","id":")" + id + R"(","pose":{"x":-50,"y":50,"z":30,"yaw":6.3}})");
  EXPECT_EQ(goal.id, id);
  EXPECT_EQ(goal.pose.x, -50);
  EXPECT_EQ(goal.pose.z, 30);
}

TEST(ClientMessages, ModeCarriesTheModeName) {
  for (const char* mode : {"manual", "assist", "tip", "auto"}) {
    const auto request = parseAs<ModeRequest>(std::string(R"({"type":"mode","id":"m1","mode":")") + mode + "\"}");
    EXPECT_EQ(request.mode, mode);
    EXPECT_EQ(request.id, "m1");
  }
}

TEST(ClientMessages, AuthorityAndStopCommandsCarryTheirIds) {
  EXPECT_EQ(parseAs<Stop>(R"({"type":"stop","id":"s1"})").id, "s1");
  EXPECT_EQ(parseAs<Resume>(R"({"type":"resume","id":"r1"})").id, "r1");
  EXPECT_EQ(parseAs<Claim>(R"({"type":"claim","id":"c1"})").id, "c1");
  EXPECT_EQ(parseAs<Release>(R"({"type":"release","id":"l1"})").id, "l1");
}

TEST(ClientMessages, SubscribeListsEachStreamWithItsOptions) {
  const auto sub = parseAs<Subscribe>(
      R"({"type":"subscribe","id":"s1","streams":{"status":{"rate_hz":10},"edf_slice":{"rate_hz":1,"z":1.0},"map":{"rate_hz":1,"radius":12}}})");
  EXPECT_EQ(sub.id, "s1");
  ASSERT_EQ(sub.streams.size(), 3u);
  const auto stream = [&](const std::string& name) {
    for (const auto& s : sub.streams)
      if (s.name == name) return s;
    ADD_FAILURE() << "no stream " << name;
    return StreamRequest{};
  };
  EXPECT_EQ(stream("status").rate_hz, 10);
  EXPECT_FALSE(stream("status").z.has_value());
  EXPECT_FALSE(stream("status").radius.has_value());
  EXPECT_EQ(stream("edf_slice").rate_hz, 1);
  EXPECT_EQ(stream("edf_slice").z, 1.0);
  EXPECT_EQ(stream("map").radius, 12);
}

TEST(ClientMessages, HistoryTakesItsLimitOr200AndIsNotACommand) {
  EXPECT_EQ(parseAs<History>(R"({"type":"history","id":"h1"})").limit, 200);
  const auto h = parseAs<History>(R"({"type":"history","id":"h2","limit":7.0})");
  EXPECT_EQ(h.id, "h2");
  EXPECT_EQ(h.limit, 7);
  EXPECT_FALSE(isCommand(ClientMessage{h}));
}

TEST(ClientMessages, SubscribeWithRateZeroEndsAStream) {
  const auto sub = parseAs<Subscribe>(R"({"type":"subscribe","id":"s2","streams":{"horizon":{"rate_hz":0}}})");
  ASSERT_EQ(sub.streams.size(), 1u);
  EXPECT_EQ(sub.streams[0].name, "horizon");
  EXPECT_EQ(sub.streams[0].rate_hz, 0);
}

TEST(ClientMessages, DisturbCarriesForceAndDuration) {
  const auto d = parseAs<Disturb>(R"({"type":"disturb","id":"d1","force":[300,-20.5,5000],"duration":0.3})");
  EXPECT_EQ(d.force, (std::array<double, 3>{300, -20.5, 5000}));
  EXPECT_EQ(d.duration, 0.3);
}

TEST(ClientMessages, SceneAddBoxWithAndWithoutYaw) {
  const auto e = parseAs<SceneEdit>(R"({"type":"scene","id":"e1","op":"add","box":{"center":[4,1,1],"size":[0.6,0.6,2.0],"yaw":0.5}})");
  EXPECT_EQ(e.op, SceneEdit::Op::kAdd);
  ASSERT_TRUE(std::holds_alternative<SceneBox>(e.object));
  const auto& box = std::get<SceneBox>(e.object);
  EXPECT_EQ(box.center, (std::array<double, 3>{4, 1, 1}));
  EXPECT_EQ(box.size, (std::array<double, 3>{0.6, 0.6, 2.0}));
  EXPECT_EQ(box.yaw, 0.5);
  const auto no_yaw = parseAs<SceneEdit>(R"({"type":"scene","id":"e1","op":"add","box":{"center":[4,1,1],"size":[1,1,1]}})");
  EXPECT_EQ(std::get<SceneBox>(no_yaw.object).yaw, 0.0);
}

TEST(ClientMessages, SceneAddCylinder) {
  const auto e = parseAs<SceneEdit>(R"({"type":"scene","id":"e2","op":"add","cylinder":{"base":[3,-2,0],"radius":0.2,"height":6}})");
  ASSERT_TRUE(std::holds_alternative<SceneCylinder>(e.object));
  const auto& c = std::get<SceneCylinder>(e.object);
  EXPECT_EQ(c.base, (std::array<double, 3>{3, -2, 0}));
  EXPECT_EQ(c.radius, 0.2);
  EXPECT_EQ(c.height, 6);
}

TEST(ClientMessages, SceneRemoveAndClear) {
  const auto remove = parseAs<SceneEdit>(R"({"type":"scene","id":"e3","op":"remove","object_id":"obj3"})");
  EXPECT_EQ(remove.op, SceneEdit::Op::kRemove);
  EXPECT_EQ(remove.object_id, "obj3");
  EXPECT_TRUE(std::holds_alternative<std::monostate>(remove.object));
  const auto clear = parseAs<SceneEdit>(R"({"type":"scene","id":"e4","op":"clear"})");
  EXPECT_EQ(clear.op, SceneEdit::Op::kClear);
  EXPECT_EQ(clear.id, "e4");
}

TEST(ClientMessages, EverySampleParsesAsItsTypeWithItsId) {
  for (const auto& sample : examples::clientSamples()) {
    const ParseResult r = parseClientMessage(sample.text);
    ASSERT_TRUE(std::holds_alternative<ClientMessage>(r)) << sample.text << ": " << std::get<ParseError>(r).message;
    const auto& m = std::get<ClientMessage>(r);
    EXPECT_EQ(typeName(m), sample.type);
    EXPECT_EQ(commandId(m), json::parse(sample.text).value("id", std::string())) << sample.text;
  }
}

TEST(ClientMessages, CommandsAreTheMessagesThatNeedAuthority) {
  const std::set<std::string> commands{"goal", "mode", "stop", "resume", "claim", "release", "disturb", "scene"};
  std::set<std::string> seen;
  for (const auto& sample : examples::clientSamples()) {
    // By value: a reference into the temporary result would dangle (found by ASan).
    const ClientMessage m = std::get<ClientMessage>(parseClientMessage(sample.text));
    EXPECT_EQ(isCommand(m), commands.count(sample.type) == 1) << sample.type;
    seen.insert(sample.type);
  }
  EXPECT_EQ(seen.size(), 13u);  // every client type was tried (joystick needs authority too, but is a stream: no id, no ack)
}

// ---- client frames that are refused -----------------------------------------------------

TEST(ClientRefusals, NotJsonIsBadJsonWithThePosition) {
  const auto e = refusal(R"({"type":"goal", "id": })");
  EXPECT_EQ(e.code, "bad_json");
  EXPECT_TRUE(contains(e.message, "line 1, column 23")) << e.message;
  EXPECT_FALSE(e.id.has_value());
}

TEST(ClientRefusals, EmptyTextIsBadJson) {
  const auto e = refusal("");
  EXPECT_EQ(e.code, "bad_json");
  EXPECT_EQ(e.message, "not JSON: the frame is empty");
}

TEST(ClientRefusals, TrailingGarbageIsBadJson) {
  EXPECT_EQ(refusal(R"({"type":"heartbeat"} x)").code, "bad_json");
}

TEST(ClientRefusals, NaNAndOverflowingLiteralsAreBadJson) {
  EXPECT_EQ(refusal(R"({"type":"goal","id":"g1","pose":{"x":NaN,"y":0,"z":0,"yaw":0}})").code, "bad_json");
  const auto overflow = refusal(R"({"type":"goal","id":"g1","pose":{"x":1e400,"y":0,"z":0,"yaw":0}})");
  EXPECT_EQ(overflow.code, "bad_json");
  EXPECT_TRUE(contains(overflow.message, "1e400")) << overflow.message;
}

TEST(ClientRefusals, JsonThatIsNoObjectIsBadMessage) {
  for (const char* text : {"[]", R"([{"type":"heartbeat"}])", "42", R"("hello")", "null"}) {
    const auto e = refusal(text);
    EXPECT_EQ(e.code, "bad_message") << text;
    EXPECT_TRUE(contains(e.message, "message: must be a JSON object")) << e.message;
  }
}

TEST(ClientRefusals, TypeMustBeAString) {
  EXPECT_EQ(refusal(R"({"id":"g1"})").message, "type: is required");
  const auto e = refusal(R"({"type":7,"id":"g1"})");
  EXPECT_EQ(e.code, "bad_message");
  EXPECT_EQ(e.message, "type: must be a string");
  EXPECT_EQ(e.id, "g1");
}

TEST(ClientRefusals, UnknownTypeListsTheKnownOnes) {
  const auto e = refusal(R"({"type":"publish","id":"p1"})");
  EXPECT_EQ(e.code, "unknown_type");
  EXPECT_EQ(e.id, "p1");
  for (const char* type : {"hello", "heartbeat", "goal", "mode", "stop", "resume", "claim", "release", "subscribe",
                           "disturb", "scene", "history"})
    EXPECT_TRUE(contains(e.message, type)) << e.message;
  EXPECT_TRUE(contains(e.message, "\"publish\"")) << e.message;
}

TEST(ClientRefusals, ServerMessageTypesAreUnknownFromAClient) {
  EXPECT_EQ(refusal(R"({"type":"ack","id":"g1","ok":true})").code, "unknown_type");
  EXPECT_EQ(refusal(R"({"type":"status"})").code, "unknown_type");
}

TEST(ClientRefusals, WrongTypesNameTheField) {
  const auto e = refusal(R"({"type":"goal","id":"g1","pose":{"x":5,"y":"1.5","z":1.5,"yaw":0}})");
  EXPECT_EQ(e.code, "bad_message");
  EXPECT_EQ(e.message, "pose.y: must be a number, not a string");
  EXPECT_EQ(e.id, "g1");
  EXPECT_EQ(refusal(R"({"type":"goal","id":"g1","pose":[5,1,1,0]})").message, "pose: must be an object, not an array");
  EXPECT_EQ(refusal(R"({"type":"hello","role":"viewer","token":42})").message, "token: must be a string, not a number");
  EXPECT_EQ(refusal(R"({"type":"disturb","id":"d1","force":[1,true,0],"duration":1})").message,
            "force[1]: must be a number, not a boolean");
}

TEST(ClientRefusals, NaNLikeStringsAreNotNumbers) {
  for (const char* value : {"NaN", "Infinity", "-inf", "1e3"}) {
    const auto e = refusal(std::string(R"({"type":"goal","id":"g1","pose":{"x":")") + value + R"(","y":0,"z":0,"yaw":0}})");
    EXPECT_EQ(e.message, "pose.x: must be a number, not a string") << value;
  }
}

TEST(ClientRefusals, MissingFieldsAreNamed) {
  EXPECT_EQ(refusal(R"({"type":"goal","id":"g1","pose":{"x":5,"y":1,"z":1}})").message, "pose.yaw: is required");
  EXPECT_EQ(refusal(R"({"type":"goal","id":"g1"})").message, "pose: is required");
  EXPECT_EQ(refusal(R"({"type":"stop"})").message, "id: is required");
  EXPECT_EQ(refusal(R"({"type":"hello","role":"operator"})").message, "token: is required");
  EXPECT_EQ(refusal(R"({"type":"disturb","id":"d1","force":[0,0,0]})").message, "duration: is required");
}

TEST(ClientRefusals, UnknownKeysAreNamed) {
  const auto e = refusal(R"({"type":"goal","id":"g1","pose":{"x":5,"y":1,"z":1,"yaw":0},"speed":2})");
  EXPECT_EQ(e.code, "bad_message");
  EXPECT_EQ(e.message, "speed: unknown field (known: id, pose, type)");
  EXPECT_EQ(e.id, "g1");
  EXPECT_TRUE(contains(refusal(R"({"type":"goal","id":"g1","pose":{"x":5,"y":1,"z":1,"yaw":0,"roll":0}})").message,
                       "pose.roll: unknown field"));
  EXPECT_TRUE(contains(refusal(R"({"type":"heartbeat","t":1.5})").message, "t: unknown field"));
}

TEST(ClientRefusals, OutOfRangeNumbersNameTheFieldAndTheBound) {
  EXPECT_EQ(refusal(R"({"type":"goal","id":"g1","pose":{"x":50.01,"y":1,"z":1,"yaw":0}})").message, "pose.x: must be ≤ 50");
  EXPECT_EQ(refusal(R"({"type":"goal","id":"g1","pose":{"x":0,"y":1,"z":-10.5,"yaw":0}})").message, "pose.z: must be ≥ -10");
  EXPECT_EQ(refusal(R"({"type":"goal","id":"g1","pose":{"x":0,"y":1,"z":1,"yaw":7}})").message, "pose.yaw: must be ≤ 6.3");
  EXPECT_EQ(refusal(R"({"type":"disturb","id":"d1","force":[0,-5000.5,0],"duration":1})").message, "force[1]: must be ≥ -5000");
  EXPECT_EQ(refusal(R"({"type":"disturb","id":"d1","force":[0,0,0],"duration":5.5})").message, "duration: must be ≤ 5");
  EXPECT_EQ(refusal(R"({"type":"disturb","id":"d1","force":[0,0,0],"duration":0})").message, "duration: must be > 0");
  EXPECT_EQ(refusal(R"({"type":"subscribe","id":"s1","streams":{"status":{"rate_hz":-1}}})").message,
            "streams.status.rate_hz: must be ≥ 0");
  EXPECT_EQ(refusal(R"({"type":"subscribe","id":"s1","streams":{"map":{"rate_hz":1,"radius":50.5}}})").message,
            "streams.map.radius: must be ≤ 50");
  EXPECT_EQ(refusal(R"({"type":"subscribe","id":"s1","streams":{"edf_slice":{"rate_hz":1,"z":31}}})").message,
            "streams.edf_slice.z: must be ≤ 30");
  EXPECT_EQ(refusal(R"({"type":"scene","id":"e1","op":"add","box":{"center":[0,0,0],"size":[1,20.5,1]}})").message,
            "box.size[1]: must be ≤ 20");
  EXPECT_EQ(refusal(R"({"type":"scene","id":"e1","op":"add","cylinder":{"base":[0,0,0],"radius":0.2,"height":0}})").message,
            "cylinder.height: must be > 0");
  EXPECT_EQ(refusal(R"({"type":"hello","role":"viewer","token":"t","protocol":0})").message, "protocol: must be ≥ 1");
}

TEST(ClientRefusals, EnumsListTheAllowedValues) {
  EXPECT_EQ(refusal(R"({"type":"mode","id":"m1","mode":"fast"})").message,
            R"(mode: must be one of "manual", "assist", "tip", "auto")");
  EXPECT_EQ(refusal(R"({"type":"hello","role":"admin","token":"t"})").message, R"(role: must be one of "operator", "viewer")");
  EXPECT_EQ(refusal(R"({"type":"subscribe","id":"s1","streams":{"events":{"rate_hz":1}}})").message,
            R"(streams: field name "events" must be one of "status", "reference", "horizon", "map", "edf_slice")");
}

TEST(ClientRefusals, SubscribeNeedsAStreamAndOnlyItsOwnOptions) {
  EXPECT_EQ(refusal(R"({"type":"subscribe","id":"s1","streams":{}})").message, "streams: must have at least 1 field(s)");
  EXPECT_EQ(refusal(R"({"type":"subscribe","id":"s1","streams":{"status":{"rate_hz":1,"radius":3}}})").message,
            "streams.status.radius: unknown field (known: rate_hz)");
  EXPECT_EQ(refusal(R"({"type":"subscribe","id":"s1","streams":{"map":{}}})").message, "streams.map.rate_hz: is required");
}

TEST(ClientRefusals, SceneFieldsMustFitTheOp) {
  EXPECT_TRUE(contains(refusal(R"({"type":"scene","id":"e1","op":"add"})").message, "box: is required"));
  EXPECT_EQ(refusal(R"({"type":"scene","id":"e1","op":"add","box":{"center":[0,0,0],"size":[1,1,1]},"cylinder":{"base":[0,0,0],"radius":1,"height":1}})")
                .message,
            "message: must match exactly one alternative, matches a box and a cylinder");
  EXPECT_EQ(refusal(R"({"type":"scene","id":"e1","op":"add","object_id":"o","box":{"center":[0,0,0],"size":[1,1,1]}})").message,
            "object_id: not allowed here");
  EXPECT_EQ(refusal(R"({"type":"scene","id":"e1","op":"remove"})").message, "object_id: is required");
  EXPECT_EQ(refusal(R"({"type":"scene","id":"e1","op":"remove","object_id":"o","cylinder":{"base":[0,0,0],"radius":1,"height":1}})")
                .message,
            "cylinder: not allowed here");
  EXPECT_EQ(refusal(R"({"type":"scene","id":"e1","op":"clear","box":{"center":[0,0,0],"size":[1,1,1]}})").message,
            "box: not allowed here");
  EXPECT_EQ(refusal(R"({"type":"scene","id":"e1","op":"move"})").message, R"(op: must be one of "add", "remove", "clear")");
  EXPECT_EQ(refusal(R"({"type":"scene","id":"e1","op":"add","box":{"center":[0,0],"size":[1,1,1]}})").message,
            "box.center: must have at least 3 item(s), has 2");
}

TEST(ClientRefusals, OverLongAndMalformedIdsAreRefusedAndNotRecovered) {
  const auto too_long = refusal(R"({"type":"stop","id":")" + std::string(65, 'a') + "\"}");
  EXPECT_EQ(too_long.code, "bad_message");
  EXPECT_EQ(too_long.message, "id: must be at most 64 characters long (is 65)");
  EXPECT_FALSE(too_long.id.has_value());
  const auto empty = refusal(R"({"type":"stop","id":""})");
  EXPECT_EQ(empty.message, "id: must be at least 1 character(s) long");
  EXPECT_FALSE(empty.id.has_value());
  const auto control = refusal(R"({"type":"stop","id":"a\nb"})");
  EXPECT_EQ(control.message, "id: must match the pattern ^[ -~]*$");
  EXPECT_FALSE(control.id.has_value());
  const auto accented = refusal(R"({"type":"stop","id":"é"})");
  EXPECT_EQ(accented.message, "id: must match the pattern ^[ -~]*$");
  EXPECT_FALSE(accented.id.has_value());
  const auto number = refusal(R"({"type":"stop","id":5})");
  EXPECT_EQ(number.message, "id: must be a string, not a number");
  EXPECT_FALSE(number.id.has_value());
}

TEST(ClientRefusals, TheIdOfARefusedCommandIsRecoveredForItsAck) {
  EXPECT_EQ(refusal(R"({"type":"goal","id":"g7","pose":{"x":99,"y":0,"z":0,"yaw":0}})").id, "g7");
  EXPECT_EQ(refusal(R"({"type":"scene","id":"e9","op":"remove"})").id, "e9");
  EXPECT_EQ(refusal(R"({"type":"nonsense","id":"n1"})").id, "n1");
  EXPECT_EQ(refusal(R"({"type":"heartbeat","id":"h1"})").id, "h1");  // refused (no id allowed) but readable
  EXPECT_EQ(refusal(R"({"id":"x1"})").id, "x1");
  EXPECT_FALSE(refusal(R"({"type":"goal","pose":{}})").id.has_value());
}

TEST(ClientRefusals, AMebibyteStringIsRefusedByItsLength) {
  const std::string huge(1 << 20, 'x');
  const auto token = refusal(R"({"type":"hello","role":"operator","token":")" + huge + "\"}");
  EXPECT_EQ(token.code, "bad_message");
  EXPECT_EQ(token.message, "token: must be at most 256 characters long (is 1048576)");
  const auto id = refusal(R"({"type":"goal","id":")" + huge + R"(","pose":{"x":0,"y":0,"z":0,"yaw":0}})");
  EXPECT_EQ(id.message, "id: must be at most 64 characters long (is 1048576)");
  EXPECT_FALSE(id.id.has_value());
  const auto key = refusal(R"({"type":"stop","id":"s1",")" + huge + R"(":1})");
  EXPECT_TRUE(contains(key.message, "…: unknown field")) << key.message.substr(0, 200);
  EXPECT_LT(key.message.size(), 200u);
  const auto type = refusal(R"({"type":")" + huge + R"(","id":"s1"})");
  EXPECT_EQ(type.code, "unknown_type");
  EXPECT_LT(type.message.size(), 300u);
}

TEST(ClientRefusals, DuplicateKeysAreRefusedByName) {
  const auto e = refusal(R"({"type":"goal","id":"g1","pose":{"x":1,"x":40,"y":0,"z":0,"yaw":0}})");
  EXPECT_EQ(e.code, "bad_message");
  EXPECT_TRUE(contains(e.message, "x: appears twice")) << e.message;
  EXPECT_EQ(e.id, "g1");
}

TEST(ClientRefusals, DeepNestingIsRefusedBeforeTheSchema) {
  const std::string deep = std::string(1000, '[') + std::string(1000, ']');
  const auto e = refusal(R"({"type":"stop","id":"s1","x":)" + deep + "}");
  EXPECT_EQ(e.code, "bad_message");
  EXPECT_TRUE(contains(e.message, "nested deeper than 32 levels")) << e.message;
  EXPECT_EQ(e.id, "s1");
}

TEST(ClientRefusals, EveryTruncationOfEverySampleIsRefusedWithoutThrowing) {
  int refused = 0;
  for (const auto& sample : examples::clientSamples()) {
    for (std::size_t n = 0; n < sample.text.size(); ++n) {
      ParseResult r;
      ASSERT_NO_THROW(r = parseClientMessage(std::string_view(sample.text).substr(0, n))) << sample.text.substr(0, n);
      refused += std::holds_alternative<ParseError>(r);
    }
  }
  EXPECT_GT(refused, 500);
}

}  // namespace
}  // namespace craneassist::protocol
