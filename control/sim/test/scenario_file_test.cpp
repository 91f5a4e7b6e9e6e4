// The scenario file format of DESIGN.md: the documented example parses completely, and
// every class of bad input is refused with a message that names the offending field.
#include "control/sim/scenario_file.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <fstream>

namespace craneassist::sim {
namespace {

using nlohmann::json;

// The example of DESIGN.md, section "Scenario file", verbatim.
constexpr const char* kDesignExample = R"({
  "name": "bypass_single",
  "crane": "deploy/config/crane.json",
  "duration": 30.0,
  "start": {"q": [0, 0.6, -1.6, 0.5, 0, 0, 0]},
  "goal": {"ee": [5.0, 3.0, 1.5, 0.0]},
  "scene": {
    "ground_z": 0.0,
    "boxes": [{"center": [4, 1, 1], "size": [0.6, 0.6, 2.0], "yaw": 0.0, "appear_at": 0.0}],
    "cylinders": [{"base": [3, -2, 0], "radius": 0.2, "height": 6.0, "appear_at": 5.0}]
  },
  "disturbances": [{"t": 2.0, "force": [300, 0, 0], "duration": 0.3}],
  "controller": {"mpc": true, "collision": true}
})";

json designExample() { return json::parse(kDesignExample); }

// The smallest valid scenario: only the required fields.
json minimal() {
  return {{"name", "hold"},
          {"crane", "deploy/config/crane.json"},
          {"duration", 10},
          {"start", {{"ee", {4, 0, 2, 0}}}}};
}

std::string errorOf(const json& j) {
  try {
    parseScenario(j);
  } catch (const ScenarioError& e) {
    return e.what();
  }
  return "no error";
}

// Expects parseScenario(j) to fail with a message containing every one of `parts`.
void expectError(const json& j, std::initializer_list<std::string> parts) {
  const std::string message = errorOf(j);
  for (const std::string& part : parts)
    EXPECT_NE(message.find(part), std::string::npos)
        << "message \"" << message << "\" lacks \"" << part << "\"";
}

TEST(ScenarioFile, DesignExampleParsesWithEveryField) {
  const Scenario s = parseScenario(designExample());
  EXPECT_EQ(s.name, "bypass_single");
  EXPECT_EQ(s.crane_path, "deploy/config/crane.json");
  EXPECT_EQ(s.duration, 30.0);
  ASSERT_TRUE(s.start.q.has_value());
  EXPECT_FALSE(s.start.ee.has_value());
  EXPECT_EQ(*s.start.q, (std::array<double, 7>{0, 0.6, -1.6, 0.5, 0, 0, 0}));
  ASSERT_TRUE(s.goal_ee.has_value());
  EXPECT_EQ(*s.goal_ee, (std::array<double, 4>{5.0, 3.0, 1.5, 0.0}));
  EXPECT_EQ(s.scene.ground_z, 0.0);
  ASSERT_EQ(s.scene.boxes.size(), 1u);
  EXPECT_EQ(s.scene.boxes[0].center, Eigen::Vector3d(4, 1, 1));
  EXPECT_EQ(s.scene.boxes[0].size, Eigen::Vector3d(0.6, 0.6, 2.0));
  ASSERT_EQ(s.scene.cylinders.size(), 1u);
  EXPECT_EQ(s.scene.cylinders[0].radius, 0.2);
  EXPECT_EQ(s.scene.cylinders[0].appear_at, 5.0);
  ASSERT_EQ(s.disturbances.size(), 1u);
  EXPECT_EQ(s.disturbances[0].t, 2.0);
  EXPECT_EQ(s.disturbances[0].force, Eigen::Vector3d(300, 0, 0));
  EXPECT_EQ(s.disturbances[0].duration, 0.3);
  EXPECT_TRUE(s.mpc);
  EXPECT_TRUE(s.collision);
  EXPECT_FALSE(s.has_operator);
  EXPECT_TRUE(s.operator_timeline.empty());
}

TEST(ScenarioFile, OptionalFieldsTakeTheirDocumentedDefaults) {
  const Scenario s = parseScenario(minimal());
  ASSERT_TRUE(s.start.ee.has_value());
  EXPECT_FALSE(s.start.q.has_value());
  EXPECT_FALSE(s.goal_ee.has_value());
  EXPECT_EQ(s.scene.ground_z, 0);
  EXPECT_TRUE(s.scene.boxes.empty() && s.scene.cylinders.empty());
  EXPECT_TRUE(s.disturbances.empty());
  EXPECT_TRUE(s.mpc && s.collision);
  EXPECT_FALSE(s.has_operator);

  json off = minimal();
  off["controller"] = {{"mpc", false}};
  EXPECT_FALSE(parseScenario(off).mpc);
  EXPECT_TRUE(parseScenario(off).collision);
}

TEST(ScenarioFile, OperatorTimelineKeepsOnlyTheFieldsEachEntrySets) {
  json j = designExample();
  j["operator"] = json::parse(R"([
    {"t": 0.0, "mode": "assist", "axes": [0.0, 0.5, 0.0, 0.0, 0.0], "enable": true},
    {"t": 4.0, "axes": [-1, 1, 0, 0, 0.25]},
    {"t": 4.0, "mode": "tip"},
    {"t": 9.5, "mode": "auto", "enable": false},
    {"t": 12, "mode": "manual"}])");
  const Scenario s = parseScenario(j);
  EXPECT_TRUE(s.has_operator);
  ASSERT_EQ(s.operator_timeline.size(), 5u);
  const OperatorEntry& first = s.operator_timeline[0];
  EXPECT_EQ(first.t, 0.0);
  EXPECT_EQ(first.mode, OperatorMode::Assist);
  EXPECT_EQ(*first.axes, (std::array<double, 5>{0.0, 0.5, 0.0, 0.0, 0.0}));
  EXPECT_EQ(first.enable, true);
  EXPECT_FALSE(s.operator_timeline[1].mode.has_value());
  EXPECT_FALSE(s.operator_timeline[1].enable.has_value());
  EXPECT_EQ((*s.operator_timeline[1].axes)[4], 0.25);
  EXPECT_EQ(s.operator_timeline[2].mode, OperatorMode::Tip);
  EXPECT_FALSE(s.operator_timeline[2].axes.has_value());
  EXPECT_EQ(s.operator_timeline[3].mode, OperatorMode::Auto);
  EXPECT_EQ(s.operator_timeline[3].enable, false);
  EXPECT_EQ(s.operator_timeline[4].mode, OperatorMode::Manual);
}

TEST(ScenarioFile, OperatorTimelineDropsTheWatchedInputsAndResumes) {
  json j = designExample();
  j["operator"] = json::parse(R"([
    {"t": 0.0, "mode": "auto", "enable": true},
    {"t": 4.0, "heartbeat": false, "joystick": false, "joint_feedback": false},
    {"t": 5.0, "heartbeat": true},
    {"t": 6.0, "resume": true}])");
  const Scenario s = parseScenario(j);
  ASSERT_EQ(s.operator_timeline.size(), 4u);
  EXPECT_FALSE(s.operator_timeline[0].heartbeat.has_value());
  EXPECT_FALSE(s.operator_timeline[0].resume);
  EXPECT_EQ(s.operator_timeline[1].heartbeat, false);
  EXPECT_EQ(s.operator_timeline[1].joystick, false);
  EXPECT_EQ(s.operator_timeline[1].joint_feedback, false);
  EXPECT_EQ(s.operator_timeline[2].heartbeat, true);
  EXPECT_FALSE(s.operator_timeline[2].joystick.has_value());
  EXPECT_TRUE(s.operator_timeline[3].resume);
  j["operator"] = {{{"t", 0}, {"resume", false}}};
  expectError(j, {"scenario.operator[0].resume: only true"});
  j["operator"] = {{{"t", 0}, {"joint_feedback", 0}}};
  expectError(j, {"scenario.operator[0].joint_feedback: expected a boolean, got number"});
  j["operator"] = {{{"t", 0}, {"heartbeats", false}}};
  expectError(j, {"unknown field 'heartbeats' in scenario.operator[0]"});
}

TEST(ScenarioFile, ModesAreSpelledAsInTheFile) {
  EXPECT_STREQ(toString(OperatorMode::Manual), "manual");
  EXPECT_STREQ(toString(OperatorMode::Assist), "assist");
  EXPECT_STREQ(toString(OperatorMode::Tip), "tip");
  EXPECT_STREQ(toString(OperatorMode::Auto), "auto");
}

TEST(ScenarioFile, RefusesMissingOrMalformedRequiredFields) {
  json j = designExample();
  j.erase("crane");
  expectError(j, {"scenario.crane: required field is missing"});
  j = designExample();
  j.erase("start");
  expectError(j, {"scenario.start: required field is missing"});
  j = designExample();
  j["name"] = "";
  expectError(j, {"scenario.name: must not be empty"});
  j = designExample();
  j["crane"] = 7;
  expectError(j, {"scenario.crane: expected a string, got number"});
  expectError(json::array(), {"scenario: expected an object, got array"});
}

TEST(ScenarioFile, PerceptionMaySetTheUnknownPolicyAndNothingElse) {
  EXPECT_FALSE(parseScenario(minimal()).unknown_policy) << "without the key: perception.json's policy";
  json j = minimal();
  j["perception"] = {{"unknown_policy", "not_known_free"}};
  EXPECT_EQ(parseScenario(j).unknown_policy, perception::UnknownPolicy::kNotKnownFree);
  j["perception"] = {{"unknown_policy", "free"}};
  EXPECT_EQ(parseScenario(j).unknown_policy, perception::UnknownPolicy::kFree);
  j["perception"] = {{"unknown_policy", "optimistic"}};
  expectError(j, {"scenario.perception.unknown_policy", "\"optimistic\""});
  j["perception"] = {{"resolution", 0.05}};
  expectError(j, {"scenario.perception", "resolution"});
  j["perception"] = "not_known_free";
  expectError(j, {"scenario.perception: expected an object"});
}

TEST(ScenarioFile, StartNeedsExactlyOneOfJointsOrGripperPose) {
  json j = designExample();
  j["start"]["ee"] = {4, 0, 2, 0};
  expectError(j, {"scenario.start", "exactly one of 'q' and 'ee'"});
  j["start"] = json::object();
  expectError(j, {"scenario.start", "needs one of 'q'"});
  j["start"] = {{"q", {0, 0.6, -1.6, 0.5, 0, 0}}};
  expectError(j, {"scenario.start.q: expected an array of 7 numbers, got an array of 6"});
  j["start"] = {{"ee", "home"}};
  expectError(j, {"scenario.start.ee: expected an array of 4 numbers, got string"});
  j["start"] = {{"q", {0, 0.6, -1.6, "0.5", 0, 0, 0}}};
  expectError(j, {"scenario.start.q[3]: expected a number, got string"});
}

TEST(ScenarioFile, RefusesWrongTypesAndOutOfRangeNumbers) {
  json j = designExample();
  j["duration"] = "30";
  expectError(j, {"scenario.duration: expected a number, got string"});
  for (double bad : {0.0, -1.0, 3600.5}) {
    j["duration"] = bad;
    expectError(j, {"scenario.duration: must be"});
  }
  j["duration"] = 3600;
  EXPECT_EQ(errorOf(j), "no error");
  // JSON text cannot hold inf, but a document built in code can.
  j["duration"] = INFINITY;
  expectError(j, {"scenario.duration: must be a finite number"});
  j = designExample();
  j["goal"]["ee"][2] = nullptr;
  expectError(j, {"scenario.goal.ee[2]: expected a number, got null"});
  j = designExample();
  j["controller"]["mpc"] = 1;
  expectError(j, {"scenario.controller.mpc: expected a boolean, got number"});
  j = designExample();
  j["disturbances"][0]["force"] = {300, 0};
  expectError(j, {"scenario.disturbances[0].force: expected an array of 3 numbers"});
  j = designExample();
  j["disturbances"][0]["duration"] = 0;
  expectError(j, {"scenario.disturbances[0].duration: must be > 0"});
  j = designExample();
  j["disturbances"] = {{"t", 1}};
  expectError(j, {"scenario.disturbances: expected an array, got object"});
}

TEST(ScenarioFile, SceneErrorsNameTheSceneFieldAndAreScenarioErrors) {
  json j = designExample();
  j["scene"]["boxes"][0]["size"][1] = -0.6;
  EXPECT_THROW(parseScenario(j), ScenarioError);
  EXPECT_EQ(errorOf(j), "scene.boxes[0].size[1]: must be > 0");
  j = designExample();
  j["scene"]["cylinders"][0]["appear_at"] = -5;
  expectError(j, {"scene.cylinders[0].appear_at: must be >= 0"});
}

TEST(ScenarioFile, RefusesUnknownFieldsAtEveryLevel) {
  const std::vector<std::pair<json::json_pointer, std::string>> places = {
      {json::json_pointer(""), "in scenario"},
      {json::json_pointer("/start"), "in scenario.start"},
      {json::json_pointer("/goal"), "in scenario.goal"},
      {json::json_pointer("/scene"), "in scene"},
      {json::json_pointer("/scene/boxes/0"), "in scene.boxes[0]"},
      {json::json_pointer("/scene/cylinders/0"), "in scene.cylinders[0]"},
      {json::json_pointer("/disturbances/0"), "in scenario.disturbances[0]"},
      {json::json_pointer("/controller"), "in scenario.controller"},
      {json::json_pointer("/operator/0"), "in scenario.operator[0]"},
  };
  for (const auto& [where, path] : places) {
    json j = designExample();
    j["operator"] = {{{"t", 0}, {"mode", "assist"}}};
    j[where]["speed"] = 1;
    expectError(j, {"unknown field 'speed' " + path + " "});
  }
}

TEST(ScenarioFile, RefusesBadOperatorEntries) {
  json j = designExample();
  j["operator"] = {{{"t", 0}, {"mode", "fly"}}};
  expectError(j, {"scenario.operator[0].mode: unknown mode 'fly'"});
  j["operator"] = {{{"t", 0}, {"axes", {0, 0, 1.5, 0, 0}}}};
  expectError(j, {"scenario.operator[0].axes[2]: must be in [-1, 1]"});
  j["operator"] = {{{"t", 0}, {"axes", {0, 0, -1.0001, 0, 0}}}};
  expectError(j, {"scenario.operator[0].axes[2]: must be in [-1, 1]"});
  j["operator"] = {{{"t", 0}, {"axes", {0, 0, 0, 0}}}};
  expectError(j, {"scenario.operator[0].axes: expected an array of 5 numbers, got an array of 4"});
  j["operator"] = {{{"t", 0}, {"enable", "yes"}}};
  expectError(j, {"scenario.operator[0].enable: expected a boolean, got string"});
  j["operator"] = {{{"mode", "assist"}}};
  expectError(j, {"scenario.operator[0].t: required field is missing"});
  j["operator"] = {{{"t", -0.1}, {"mode", "assist"}}};
  expectError(j, {"scenario.operator[0].t: must be >= 0"});
  j["operator"] = json::array();
  expectError(j, {"scenario.operator: must hold at least one entry"});
  j["operator"] = {{"t", 0}};
  expectError(j, {"scenario.operator: expected an array, got object"});
}

TEST(ScenarioFile, RefusesOperatorTimesThatGoBackwardsOrPastTheEnd) {
  json j = designExample();  // duration 30 s
  j["operator"] = {{{"t", 0}, {"mode", "assist"}}, {{"t", 5}}, {{"t", 4.5}}};
  expectError(j, {"scenario.operator[2].t: must not be earlier than scenario.operator[1].t (5 s)"});
  j["operator"] = {{{"t", 0}, {"mode", "assist"}}, {{"t", 30.5}}};
  expectError(j, {"scenario.operator[1].t: must be <= the scenario's duration (30 s)"});
}

TEST(ScenarioFile, RefusesAutoModeWithoutAGoal) {
  json j = minimal();
  j["operator"] = {{{"t", 0}, {"mode", "auto"}, {"enable", true}}};
  expectError(j, {"scenario.operator[0].mode", "scenario.goal is missing"});
  j["operator"][0]["mode"] = "assist";
  EXPECT_EQ(errorOf(j), "no error");
}

TEST(ScenarioFile, RefusesDisturbancesOutsideTheRun) {
  json j = designExample();  // duration 30 s
  j["disturbances"][0]["t"] = 31;
  expectError(j, {"scenario.disturbances[0].t: must be <= the scenario's duration (30 s)"});
  j["disturbances"][0]["t"] = 29.8;  // lasts 0.3 s, so it would end at 30.1 s
  expectError(j, {"scenario.disturbances[0].duration", "ends at 30.1 s"});
  j["disturbances"][0]["t"] = -1;
  expectError(j, {"scenario.disturbances[0].t: must be >= 0"});
  j["disturbances"][0]["t"] = 29.7;
  EXPECT_EQ(errorOf(j), "no error");
}

// ---------------------------------------------------------------------------------
// Files.

std::string writeFile(const std::string& name, const std::string& text) {
  const std::string path = ::testing::TempDir() + "scenario_file_test_" + name;
  std::ofstream(path) << text;
  return path;
}

std::string loadError(const std::string& file) {
  try {
    loadScenarioFile(file);
  } catch (const ScenarioError& e) {
    return e.what();
  }
  return "no error";
}

TEST(ScenarioFileLoading, ReadsTheDesignExampleFromDisk) {
  const Scenario s = loadScenarioFile(writeFile("example.json", kDesignExample));
  EXPECT_EQ(s.name, "bypass_single");
  EXPECT_EQ(s.scene.cylinders.size(), 1u);
}

TEST(ScenarioFileLoading, ReportsInvalidJsonWithFileAndLine) {
  const std::string file = writeFile("broken.json", "{\n  \"name\": \"x\",\n  \"crane\": ]\n}\n");
  const std::string message = loadError(file);
  EXPECT_EQ(message.rfind(file + ": invalid JSON: ", 0), 0u) << message;
  EXPECT_NE(message.find("line 3"), std::string::npos) << message;
  EXPECT_EQ(message.find("[json.exception"), std::string::npos) << message;

  const std::string huge = writeFile("huge.json", R"({"name": "x", "duration": 1e400})");
  EXPECT_NE(loadError(huge).find("1e400"), std::string::npos) << loadError(huge);
  const std::string empty = writeFile("empty.json", "");
  EXPECT_EQ(loadError(empty).rfind(empty + ": invalid JSON", 0), 0u) << loadError(empty);
}

TEST(ScenarioFileLoading, ReportsAMissingFileByName) {
  const std::string file = ::testing::TempDir() + "no_such_scenario.json";
  EXPECT_EQ(loadError(file), file + ": no such file");
  EXPECT_NE(loadError(::testing::TempDir()).find("is a directory"), std::string::npos);
}

TEST(ScenarioFileLoading, PrefixesValidationErrorsWithTheFileName) {
  json j = designExample();
  j["start"]["q"].erase(0);
  const std::string file = writeFile("short_q.json", j.dump(2));
  EXPECT_EQ(loadError(file),
            file + ": scenario.start.q: expected an array of 7 numbers, got an array of 6");
}

TEST(ScenarioFileLoading, RefusesAKeyGivenTwiceInsteadOfKeepingTheLastOne) {
  std::string text = kDesignExample;
  text.insert(text.find("\"goal\""), "\"goal\": {\"ee\": [1, 1, 1, 0]},\n  ");
  const std::string twice = writeFile("twice.json", text);
  EXPECT_EQ(loadError(twice), twice + ": duplicate field 'goal' in scenario");

  const std::string nested = writeFile("nested.json", R"({"scene": {"boxes": [
      {"center": [0, 0, 0], "size": [1, 1, 1]},
      {"center": [0, 0, 0], "size": [1, 1, 1], "size": [2, 2, 2]}]}})");
  EXPECT_EQ(loadError(nested), nested + ": duplicate field 'size' in scene.boxes[1]");

  const std::string in_operator = writeFile("in_operator.json", R"({"operator": [
      {"t": 0, "axes": [0, 0, 0, 0, 0]}, {"t": 1, "t": 2}]})");
  EXPECT_EQ(loadError(in_operator), in_operator + ": duplicate field 't' in scenario.operator[1]");
}

}  // namespace
}  // namespace craneassist::sim

namespace craneassist::sim {
namespace {

TEST(ScenarioFaults, EveryKindParsesWithItsFields) {
  json j = minimal();
  j["faults"] = json::parse(R"([
    {"kind": "perception_stall", "t": 1, "duration": 2},
    {"kind": "planner_throws", "t": 0},
    {"kind": "joint_nan", "t": 3, "duration": 0.5, "joint": "arm"},
    {"kind": "joint_inf", "t": 3, "joint": "boom"},
    {"kind": "joint_frozen", "t": 3, "joint": "slew"},
    {"kind": "joint_jump", "t": 3, "joint": "telescope", "offset": -0.2},
    {"kind": "lidar_dropout", "t": 4, "duration": 1, "sensor": 1},
    {"kind": "lidar_dropout", "t": 4},
    {"kind": "can_bus_off", "t": 5, "duration": 1},
    {"kind": "clock_step", "t": 6, "offset": 2.5}
  ])");
  const Scenario s = parseScenario(j);
  ASSERT_EQ(s.faults.size(), 10u);
  EXPECT_EQ(s.faults[0].kind, FaultKind::kPerceptionStall);
  EXPECT_DOUBLE_EQ(s.faults[0].duration, 2);
  EXPECT_DOUBLE_EQ(s.faults[1].duration, 0) << "0: to the end";
  EXPECT_EQ(s.faults[2].joint, 2);
  EXPECT_EQ(s.faults[5].joint, 3);
  EXPECT_DOUBLE_EQ(s.faults[5].offset, -0.2);
  EXPECT_EQ(s.faults[6].sensor, 1);
  EXPECT_EQ(s.faults[7].sensor, -1) << "no sensor: every sensor";
  EXPECT_EQ(s.faults[9].kind, FaultKind::kClockStep);
  for (const Fault& f : s.faults) EXPECT_STRNE(toString(f.kind), "unknown");
}

TEST(ScenarioFaults, BadEntriesAreRefusedNamingTheEntryAndTheField) {
  json j = minimal();
  j["faults"] = json::parse(R"([{"kind": "joint_melted", "t": 1}])");
  expectError(j, {"scenario.faults[0].kind", "unknown fault 'joint_melted'", "joint_nan"});
  j["faults"] = json::parse(R"([{"kind": "joint_nan", "t": 1}])");
  expectError(j, {"scenario.faults[0].joint", "missing"});
  j["faults"] = json::parse(R"([{"kind": "joint_nan", "t": 1, "joint": "knee"}])");
  expectError(j, {"scenario.faults[0].joint", "unknown joint 'knee'", "slew"});
  j["faults"] = json::parse(R"([{"kind": "perception_stall", "t": 1, "joint": "arm"}])");
  expectError(j, {"scenario.faults[0].joint", "unknown field for a perception_stall fault"});
  j["faults"] = json::parse(R"([{"kind": "joint_jump", "t": 1, "joint": "arm"}])");
  expectError(j, {"scenario.faults[0].offset", "missing"});
  j["faults"] = json::parse(R"([{"kind": "clock_step", "t": 1, "offset": 0}])");
  expectError(j, {"scenario.faults[0].offset", "must not be 0"});
  j["faults"] = json::parse(R"([{"kind": "can_bus_off", "t": -1}])");
  expectError(j, {"scenario.faults[0].t", ">= 0"});
  j["faults"] = json::parse(R"([{"kind": "can_bus_off", "t": 11}])");
  expectError(j, {"scenario.faults[0].t", "after the scenario's end"});
  j["faults"] = json::parse(R"([{"kind": "lidar_dropout", "t": 1, "sensor": 1.5}])");
  expectError(j, {"scenario.faults[0].sensor", "lidar_mounts"});
  j["faults"] = json::parse(R"({"kind": "can_bus_off"})");
  expectError(j, {"scenario.faults", "expected an array"});
}

TEST(FaultInjector, CorruptsOnlyTheNamedJointOnlyWhileActiveAndHoldsAFrozenValue) {
  std::vector<Fault> faults(3);
  faults[0] = Fault{FaultKind::kJointNan, 1.0, 0.5, 2};
  faults[1] = Fault{FaultKind::kJointFrozen, 2.0, 1.0, 0};
  faults[2] = Fault{FaultKind::kJointJump, 3.0, 0.0, 1, -1, 0.25};
  FaultInjector inj(faults);
  crane::JointVectorD q = crane::JointVectorD::Constant(0.1), qd = crane::JointVectorD::Constant(0.2);
  crane::JointVectorD a = q, ad = qd;
  inj.corruptJoints(0.9, a, ad);
  EXPECT_EQ(a, q);
  inj.corruptJoints(1.2, a, ad);
  EXPECT_TRUE(std::isnan(a[2]) && std::isnan(ad[2]));
  EXPECT_EQ(a[1], 0.1);
  a = q, ad = qd;
  inj.corruptJoints(1.5, a, ad);  // [t, t + duration): over
  EXPECT_EQ(a, q);
  inj.corruptJoints(2.0, a, ad);  // frozen at 0.1
  crane::JointVectorD b = crane::JointVectorD::Constant(0.7), bd = qd;
  inj.corruptJoints(2.5, b, bd);
  EXPECT_EQ(b[0], 0.1) << "held at its value at the onset";
  EXPECT_EQ(bd[0], 0.0);
  EXPECT_EQ(b[3], 0.7);
  b = crane::JointVectorD::Constant(0.7);
  inj.corruptJoints(10.0, b, bd);  // the jump lasts to the end
  EXPECT_DOUBLE_EQ(b[1], 0.95);
  EXPECT_EQ(b[0], 0.7);
}

TEST(FaultInjector, ClockStepsAddUpFromTheirOnsetAndDropoutsNameTheirSensor) {
  FaultInjector inj({Fault{FaultKind::kClockStep, 1.0, 0, -1, -1, 2.0}, Fault{FaultKind::kClockStep, 5.0, 0, -1, -1, -0.5},
                     Fault{FaultKind::kLidarDropout, 2.0, 1.0, -1, 1}, Fault{FaultKind::kPerceptionStall, 3.0, 0.0}});
  EXPECT_DOUBLE_EQ(inj.clockOffset(0.5), 0);
  EXPECT_DOUBLE_EQ(inj.clockOffset(1.0), 2.0);
  EXPECT_DOUBLE_EQ(inj.clockOffset(6.0), 1.5);
  EXPECT_FALSE(inj.lidarDropped(2.5, 0));
  EXPECT_TRUE(inj.lidarDropped(2.5, 1));
  EXPECT_FALSE(inj.lidarDropped(3.0, 1));
  EXPECT_FALSE(inj.activeUntil(FaultKind::kPerceptionStall, 2.9));
  EXPECT_TRUE(std::isinf(*inj.activeUntil(FaultKind::kPerceptionStall, 3.5)));
}

}  // namespace
}  // namespace craneassist::sim
