// The protocol's messages: client frames in (typed values or refusals that name the field),
// server messages out (each builder's output conforms to its own schema), and the binary
// edf_slice frame.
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
    const auto& m = std::get<ClientMessage>(parseClientMessage(sample.text));
    EXPECT_EQ(isCommand(m), commands.count(sample.type) == 1) << sample.type;
    seen.insert(sample.type);
  }
  EXPECT_EQ(seen.size(), 12u);  // every client type was tried (joystick needs authority too, but is a stream: no id, no ack)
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
                           "disturb", "scene"})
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
  EXPECT_EQ(types, (std::set<std::string>{"welcome", "ack", "error", "status", "reference", "horizon", "map", "event"}));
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

TEST(ServerMessages, StatusCarriesEveryMemberUnderItsOwnName) {
  const Status s = examples::movingStatus();
  const json j = json::parse(statusJson(s));
  EXPECT_EQ(j.size(), 30u);  // "type" and the 29 members of Status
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
