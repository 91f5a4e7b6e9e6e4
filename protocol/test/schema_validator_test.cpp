// The JSON Schema subset validator (protocol/schema_validator.hpp), keyword by keyword, and
// the schema files themselves: each loads, matches its embedded copy, and follows the rules
// the protocol sets for itself (closed objects, described properties, one file per type).
#include <filesystem>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "protocol/embedded_schemas.hpp"
#include "protocol/messages.hpp"
#include "protocol/schema_validator.hpp"

namespace craneassist::protocol::detail {
namespace {

using nlohmann::json;

constexpr const char* kDraft = "https://json-schema.org/draft/2020-12/schema";

CompiledSchema schemaOf(std::string_view body) {
  json schema = json::parse(body);
  schema["$schema"] = kDraft;
  return CompiledSchema::compile(schema, "test.schema.json");
}

std::string check(const CompiledSchema& schema, std::string_view instance) {
  return schema.validate(json::parse(instance));
}

// The message of compile()'s exception, empty when the schema compiles.
std::string compileError(std::string_view body) {
  try {
    schemaOf(body);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return {};
}

// ---- assertions -------------------------------------------------------------------------

TEST(SchemaValidator, TypeNamesOneTypeAndTheInstanceFound) {
  const auto s = schemaOf(R"({"type": "number"})");
  EXPECT_EQ(check(s, "1.5"), "");
  EXPECT_EQ(check(s, "-3"), "");
  EXPECT_EQ(check(s, R"("1.5")"), "message: must be a number, not a string");
  EXPECT_EQ(check(s, "true"), "message: must be a number, not a boolean");
  EXPECT_EQ(check(s, "null"), "message: must be a number, not null");
}

TEST(SchemaValidator, IntegerIsANumberWithoutFraction) {
  const auto s = schemaOf(R"({"type": "integer"})");
  EXPECT_EQ(check(s, "3"), "");
  EXPECT_EQ(check(s, "3.0"), "");  // JSON Schema: 3.0 is an integer
  EXPECT_EQ(check(s, "18446744073709551615"), "");
  EXPECT_EQ(check(s, "3.5"), "message: must be an integer, not a number");
}

TEST(SchemaValidator, TypeArrayAcceptsAnyOfItsTypes) {
  const auto s = schemaOf(R"({"type": ["object", "null"]})");
  EXPECT_EQ(check(s, "null"), "");
  EXPECT_EQ(check(s, "{}"), "");
  EXPECT_EQ(check(s, "[]"), "message: must be an object or null, not an array");
  EXPECT_EQ(check(schemaOf(R"({"type": ["string", "boolean", "array"]})"), "1"),
            "message: must be an array, a string or a boolean, not a number");
}

TEST(SchemaValidator, NonFiniteNumbersAreRefused) {
  const auto s = schemaOf(R"({"type": "number", "maximum": 1e308})");
  EXPECT_EQ(s.validate(json(std::numeric_limits<double>::quiet_NaN())), "message: must be a finite number");
  EXPECT_EQ(s.validate(json(-std::numeric_limits<double>::infinity())), "message: must be a finite number");
  EXPECT_EQ(s.validate(json(1.0)), "");
}

TEST(SchemaValidator, EnumListsTheAllowedValues) {
  const auto s = schemaOf(R"({"enum": ["tip", "auto", 3]})");
  EXPECT_EQ(check(s, R"("auto")"), "");
  EXPECT_EQ(check(s, "3.0"), "");  // numbers compare by value
  EXPECT_EQ(check(s, R"("Auto")"), R"(message: must be one of "tip", "auto", 3)");
}

TEST(SchemaValidator, ConstComparesWholeValues) {
  const auto s = schemaOf(R"({"const": {"a": [1, 2]}})");
  EXPECT_EQ(check(s, R"({"a": [1, 2.0]})"), "");
  EXPECT_EQ(check(s, R"({"a": [2, 1]})"), R"(message: must be {"a":[1,2]})");
}

TEST(SchemaValidator, InclusiveBoundsAcceptTheBoundItself) {
  const auto s = schemaOf(R"({"minimum": -50, "maximum": 50})");
  EXPECT_EQ(check(s, "50"), "");
  EXPECT_EQ(check(s, "-50"), "");
  EXPECT_EQ(check(s, "50.000001"), "message: must be ≤ 50");
  EXPECT_EQ(check(s, "-50.5"), "message: must be ≥ -50");
  EXPECT_EQ(check(s, R"("60")"), "");  // bounds constrain numbers only
}

TEST(SchemaValidator, ExclusiveBoundsRefuseTheBoundItself) {
  const auto s = schemaOf(R"({"exclusiveMinimum": 0, "exclusiveMaximum": 6.3})");
  EXPECT_EQ(check(s, "0.001"), "");
  EXPECT_EQ(check(s, "0"), "message: must be > 0");
  EXPECT_EQ(check(s, "6.3"), "message: must be < 6.3");
}

TEST(SchemaValidator, StringLengthCountsCodePointsNotBytes) {
  const auto s = schemaOf(R"({"type": "string", "minLength": 2, "maxLength": 3})");
  EXPECT_EQ(check(s, R"("üüü")"), "");  // 6 bytes, 3 code points
  EXPECT_EQ(check(s, R"("ü")"), "message: must be at least 2 character(s) long");
  EXPECT_EQ(check(s, R"("üüüü")"), "message: must be at most 3 characters long (is 4)");
}

TEST(SchemaValidator, PatternSearchesUnlessAnchored) {
  EXPECT_EQ(check(schemaOf(R"({"type": "string", "maxLength": 10, "pattern": "b+"})"), R"("abbc")"), "");
  const auto anchored = schemaOf(R"({"type": "string", "maxLength": 10, "pattern": "^[a-z]+$"})");
  EXPECT_EQ(check(anchored, R"("abc")"), "");
  EXPECT_EQ(check(anchored, R"("abc1")"), "message: must match the pattern ^[a-z]+$");
}

TEST(SchemaValidator, NoControlCharacterPatternLetsMultibyteTextThrough) {
  const auto s = schemaOf(R"({"type": "string", "maxLength": 64, "pattern": "^[^\\x00-\\x1f\\x7f]*$"})");
  EXPECT_EQ(check(s, R"("Kabine Süd – 2")"), "");
  EXPECT_NE(check(s, R"("tab\there")"), "");
  EXPECT_NE(check(s, R"("del\u007f")"), "");
}

TEST(SchemaValidator, MinAndMaxItems) {
  const auto s = schemaOf(R"({"type": "array", "minItems": 2, "maxItems": 3})");
  EXPECT_EQ(check(s, "[1, 2]"), "");
  EXPECT_EQ(check(s, "[1]"), "message: must have at least 2 item(s), has 1");
  EXPECT_EQ(check(s, "[1, 2, 3, 4]"), "message: must have at most 3 item(s), has 4");
}

TEST(SchemaValidator, MinPropertiesCountsFields) {
  const auto s = schemaOf(R"({"type": "object", "minProperties": 1})");
  EXPECT_EQ(check(s, R"({"a": 1})"), "");
  EXPECT_EQ(check(s, "{}"), "message: must have at least 1 field(s)");
}

TEST(SchemaValidator, RequiredNamesTheMissingFieldItself) {
  const auto s = schemaOf(R"({"type": "object", "properties": {"pose": {"type": "object", "required": ["x", "yaw"]}}})");
  EXPECT_EQ(check(s, R"({"pose": {"x": 1, "yaw": 0}})"), "");
  EXPECT_EQ(check(s, R"({"pose": {"x": 1}})"), "pose.yaw: is required");
}

// ---- applicators ------------------------------------------------------------------------

TEST(SchemaValidator, PropertiesCheckTheirFieldsWithTheFieldPath) {
  const auto s = schemaOf(R"({"properties": {"pose": {"properties": {"x": {"maximum": 50}}}}})");
  EXPECT_EQ(check(s, R"({"pose": {"x": 50}, "other": 1})"), "");
  EXPECT_EQ(check(s, R"({"pose": {"x": 51}})"), "pose.x: must be ≤ 50");
}

TEST(SchemaValidator, AdditionalPropertiesFalseNamesTheUnknownFieldAndTheKnownOnes) {
  const auto s = schemaOf(R"({"type": "object", "properties": {"x": {}, "y": {}}, "additionalProperties": false})");
  EXPECT_EQ(check(s, R"({"x": 1})"), "");
  EXPECT_EQ(check(s, R"({"x": 1, "w": 2})"), "w: unknown field (known: x, y)");
}

TEST(SchemaValidator, UnknownFieldIsReportedBeforeTheMissingOneItReplaces) {
  const auto s = schemaOf(R"({"type": "object", "properties": {"pose": {}}, "required": ["pose"], "additionalProperties": false})");
  EXPECT_EQ(check(s, R"({"pos": 1})"), "pos: unknown field (known: pose)");
}

TEST(SchemaValidator, AdditionalPropertiesSchemaChecksTheOtherFields) {
  const auto s = schemaOf(R"({"properties": {"name": {"type": "string"}}, "additionalProperties": {"type": "number"}})");
  EXPECT_EQ(check(s, R"({"name": "a", "k": 2})"), "");
  EXPECT_EQ(check(s, R"({"name": "a", "k": "2"})"), "k: must be a number, not a string");
}

TEST(SchemaValidator, PropertyNamesChecksEveryKey) {
  const auto s = schemaOf(R"({"type": "object", "propertyNames": {"enum": ["status", "map"]}})");
  EXPECT_EQ(check(s, R"({"status": 1, "map": 2})"), "");
  EXPECT_EQ(check(s, R"({"status": 1, "events": 2})"), R"(message: field name "events" must be one of "status", "map")");
}

TEST(SchemaValidator, ItemsCheckEveryElementWithItsIndex) {
  const auto s = schemaOf(R"({"type": "array", "items": {"type": "number", "exclusiveMinimum": 0}})");
  EXPECT_EQ(check(s, "[1, 2, 3]"), "");
  EXPECT_EQ(check(s, "[1, 0, 3]"), "[1]: must be > 0");
}

TEST(SchemaValidator, PrefixItemsCheckByPositionAndItemsFalseClosesTheTuple) {
  const auto s = schemaOf(
      R"({"properties": {"p": {"prefixItems": [{"maximum": 50}, {"maximum": 30}], "items": false}}})");
  EXPECT_EQ(check(s, R"({"p": [50, 30]})"), "");
  EXPECT_EQ(check(s, R"({"p": [50]})"), "");  // prefixItems alone does not require the items
  EXPECT_EQ(check(s, R"({"p": [50, 31]})"), "p[1]: must be ≤ 30");
  EXPECT_EQ(check(s, R"({"p": [1, 2, 3]})"), "p[2]: not allowed here");
}

TEST(SchemaValidator, AllOfNeedsEverySubschema) {
  const auto s = schemaOf(R"({"allOf": [{"minimum": 0}, {"maximum": 10}]})");
  EXPECT_EQ(check(s, "5"), "");
  EXPECT_EQ(check(s, "11"), "message: must be ≤ 10");
}

TEST(SchemaValidator, AnyOfNeedsOneOrMore) {
  const auto s = schemaOf(R"({"anyOf": [{"type": "string", "title": "a name"}, {"minimum": 0}]})");
  EXPECT_EQ(check(s, R"("x")"), "");
  EXPECT_EQ(check(s, "1"), "");
  EXPECT_EQ(check(s, "-1"),
            "message: must match at least one of: a name (message: must be a string, not a number); or alternative 2 "
            "(message: must be ≥ 0)");
}

TEST(SchemaValidator, OneOfNeedsExactlyOne) {
  const auto s = schemaOf(R"({"oneOf": [{"title": "a box", "required": ["box"]}, {"title": "a cylinder", "required": ["cylinder"]}]})");
  EXPECT_EQ(check(s, R"({"box": 1})"), "");
  EXPECT_EQ(check(s, R"({"cylinder": 1})"), "");
  EXPECT_EQ(check(s, R"({"box": 1, "cylinder": 1})"), "message: must match exactly one alternative, matches a box and a cylinder");
  EXPECT_EQ(check(s, "{}"),
            "message: must match exactly one of: a box (box: is required); or a cylinder (cylinder: is required)");
}

TEST(SchemaValidator, IfSelectsThenOrElse) {
  const auto s = schemaOf(R"({
    "if": {"properties": {"ok": {"const": false}}, "required": ["ok"]},
    "then": {"required": ["error"]},
    "else": {"properties": {"error": false}}})");
  EXPECT_EQ(check(s, R"({"ok": false, "error": 1})"), "");
  EXPECT_EQ(check(s, R"({"ok": true})"), "");
  EXPECT_EQ(check(s, R"({"ok": false})"), "error: is required");
  EXPECT_EQ(check(s, R"({"ok": true, "error": 1})"), "error: not allowed here");
}

TEST(SchemaValidator, IfWithoutThenOnlyAppliesElse) {
  const auto s = schemaOf(R"({"if": {"type": "string"}, "else": {"minimum": 0}})");
  EXPECT_EQ(check(s, R"("x")"), "");
  EXPECT_EQ(check(s, "-1"), "message: must be ≥ 0");
}

TEST(SchemaValidator, RefUsesTheDefinitionAndItsSiblings) {
  const auto s = schemaOf(R"({
    "$defs": {"small": {"type": "number", "maximum": 10}},
    "properties": {"a": {"$ref": "#/$defs/small", "minimum": 5, "description": "five to ten"}}})");
  EXPECT_EQ(check(s, R"({"a": 7})"), "");
  EXPECT_EQ(check(s, R"({"a": 11})"), "a: must be ≤ 10");
  EXPECT_EQ(check(s, R"({"a": 4})"), "a: must be ≥ 5");
}

TEST(SchemaValidator, RecursiveRefFollowsTheInstanceDown) {
  const auto s = schemaOf(R"({
    "$ref": "#/$defs/node",
    "$defs": {"node": {"type": "object", "properties": {"child": {"$ref": "#/$defs/node"}}, "additionalProperties": false}}})");
  EXPECT_EQ(check(s, R"({"child": {"child": {}}})"), "");
  EXPECT_EQ(check(s, R"({"child": {"child": {"x": 1}}})"), "child.child.x: unknown field (known: child)");
}

TEST(SchemaValidator, RefLoopWithoutProgressEndsWithAnError) {
  const auto s = schemaOf(R"({"$ref": "#/$defs/a", "$defs": {"a": {"$ref": "#/$defs/a"}}})");
  EXPECT_NE(check(s, "1").find("nested too deeply"), std::string::npos);
}

TEST(SchemaValidator, BooleanSchemas) {
  const auto s = schemaOf(R"({"properties": {"any": true, "none": false}})");
  EXPECT_EQ(check(s, R"({"any": [1, {"x": null}]})"), "");
  EXPECT_EQ(check(s, R"({"none": 1})"), "none: not allowed here");
}

TEST(SchemaValidator, PathsJoinFieldsAndIndices) {
  const auto s = schemaOf(R"({"properties": {"box": {"properties": {"center": {"items": {"maximum": 1}}}}}})");
  EXPECT_EQ(check(s, R"({"box": {"center": [0, 1, 2]}})"), "box.center[2]: must be ≤ 1");
}

TEST(SchemaValidator, AHugeUnknownKeyIsShortenedInTheMessage) {
  const auto s = schemaOf(R"({"type": "object", "additionalProperties": false})");
  const std::string key(100000, 'k');
  const std::string problem = s.validate(json{{key, 1}});
  EXPECT_EQ(problem, std::string(64, 'k') + "…: unknown field");
}

// ---- what compile() refuses -------------------------------------------------------------

TEST(SchemaValidatorCompile, UnsupportedKeywordsAreRefusedWithTheirPlace) {
  for (const char* keyword : {"format", "uniqueItems", "patternProperties", "unevaluatedProperties", "not",
                              "dependentRequired", "contains", "multipleOf", "maxProperties", "$anchor"}) {
    const std::string body = std::string(R"({"properties": {"a": {")") + keyword + R"(": 1}}})";
    const std::string error = compileError(body);
    EXPECT_NE(error.find(std::string("/properties/a/") + keyword + ": unsupported keyword"), std::string::npos)
        << keyword << ": " << error;
  }
}

TEST(SchemaValidatorCompile, UnsupportedKeywordInAnUnreferencedDefinitionIsRefused) {
  EXPECT_NE(compileError(R"({"$defs": {"unused": {"format": "date"}}})").find("/$defs/unused/format"), std::string::npos);
}

TEST(SchemaValidatorCompile, MalformedKeywordValuesAreRefused) {
  EXPECT_NE(compileError(R"({"type": "float"})").find("unknown type \"float\""), std::string::npos);
  EXPECT_NE(compileError(R"({"type": []})").find("empty array"), std::string::npos);
  EXPECT_NE(compileError(R"({"minimum": "0"})").find("minimum must be a number"), std::string::npos);
  EXPECT_NE(compileError(R"({"maxLength": -1})").find("non-negative integer"), std::string::npos);
  EXPECT_NE(compileError(R"({"enum": []})").find("non-empty array"), std::string::npos);
  EXPECT_NE(compileError(R"({"required": [1]})").find("array of strings"), std::string::npos);
  EXPECT_NE(compileError(R"({"oneOf": {}})").find("non-empty array of schemas"), std::string::npos);
  EXPECT_NE(compileError(R"({"properties": {"a": 3}})").find("/properties/a: a schema must be an object or a boolean"),
            std::string::npos);
  EXPECT_NE(compileError(R"({"then": {}})").find("then / else without if"), std::string::npos);
}

TEST(SchemaValidatorCompile, OnlyLocalDefinitionsCanBeReferenced) {
  EXPECT_NE(compileError(R"({"$ref": "other.schema.json#/$defs/a"})").find("is not supported"), std::string::npos);
  EXPECT_NE(compileError(R"({"$ref": "#/properties/a"})").find("is not supported"), std::string::npos);
  EXPECT_NE(compileError(R"({"$ref": "#/$defs/missing", "$defs": {}})").find("names no entry of $defs"), std::string::npos);
}

TEST(SchemaValidatorCompile, PatternsMustCompileAndBeBoundedInLength) {
  EXPECT_NE(compileError(R"({"maxLength": 8, "pattern": "([a-z"})").find("does not compile"), std::string::npos);
  EXPECT_NE(compileError(R"({"pattern": "^a$"})").find("needs maxLength"), std::string::npos);
  EXPECT_NE(compileError(R"({"maxLength": 100000, "pattern": "^a$"})").find("needs maxLength"), std::string::npos);
  EXPECT_EQ(compileError(R"({"maxLength": 4096, "pattern": "^a$"})"), "");
}

TEST(SchemaValidatorCompile, DraftMustBe202012) {
  json schema = json::parse(R"({"type": "object"})");
  EXPECT_THROW(CompiledSchema::compile(schema, "x"), std::invalid_argument);  // no $schema
  schema["$schema"] = "http://json-schema.org/draft-07/schema#";
  EXPECT_THROW(CompiledSchema::compile(schema, "x"), std::invalid_argument);
  schema["$schema"] = kDraft;
  EXPECT_NO_THROW(CompiledSchema::compile(schema, "x"));
  EXPECT_NE(compileError(R"({"properties": {"a": {"$schema": "https://json-schema.org/draft/2020-12/schema"}}})")
                .find("only allowed at the root"),
            std::string::npos);
}

// ---- the protocol's schema files --------------------------------------------------------

const std::filesystem::path kSchemaDir = std::filesystem::path(CRANEASSIST_SOURCE_DIR) / "protocol" / "schema";

std::string readFile(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

TEST(ProtocolSchemas, EmbeddedCopiesAreTheFilesOnDisk) {
  std::set<std::string> on_disk, embedded;
  for (const auto& entry : std::filesystem::directory_iterator(kSchemaDir)) {
    const std::string name = entry.path().filename().string();
    if (name.ends_with(".schema.json")) on_disk.insert(name.substr(0, name.size() - std::string(".schema.json").size()));
  }
  for (const auto& schema : embeddedSchemas()) {
    embedded.insert(std::string(schema.type));
    EXPECT_EQ(schema.text, readFile(kSchemaDir / (std::string(schema.type) + ".schema.json"))) << schema.type;
  }
  EXPECT_EQ(on_disk, embedded);
}

TEST(ProtocolSchemas, OneFilePerMessageType) {
  std::set<std::string> types;
  for (const auto& schema : embeddedSchemas()) types.insert(std::string(schema.type));
  const std::set<std::string> expected{"hello",  "heartbeat", "joystick", "goal", "mode",    "stop",      "resume",    "claim",
                                       "release", "subscribe", "disturb", "scene", "welcome", "ack", "error",
                                       "status", "reference", "horizon", "map",   "event", "history", "event_history"};
  EXPECT_EQ(types, expected);
}

TEST(ProtocolSchemas, EveryFileLoadsAndNamesItself) {
  std::set<std::string> ids;
  for (const auto& embedded : embeddedSchemas()) {
    SCOPED_TRACE(std::string(embedded.type));
    const json schema = json::parse(embedded.text);
    EXPECT_NO_THROW(CompiledSchema::compile(schema, embedded.type));
    EXPECT_EQ(schema.at("$schema"), kDraft);
    EXPECT_TRUE(schema.at("title").is_string());
    EXPECT_TRUE(schema.at("description").is_string());
    EXPECT_TRUE(ids.insert(schema.at("$id").get<std::string>()).second) << "duplicate $id";
    EXPECT_EQ(schema.at("type"), "object");
    EXPECT_EQ(schema.at("properties").at("type").at("const"), std::string(embedded.type));
    const auto& required = schema.at("required");
    EXPECT_NE(std::find(required.begin(), required.end(), "type"), required.end());
    EXPECT_EQ(schemaText(embedded.type), embedded.text);
  }
}

// Every object schema is closed, and each of its properties says what it is.
void expectClosedAndDescribed(const json& node, const std::string& pointer) {
  if (!node.is_object()) return;
  const auto type = node.find("type");
  const bool is_object = type != node.end() && (*type == "object" || (type->is_array() &&
                                               std::find(type->begin(), type->end(), "object") != type->end()));
  if (is_object) {
    EXPECT_EQ(node.value("additionalProperties", json(true)), json(false)) << pointer << " is not closed";
    const json properties = node.value("properties", json::object());
    for (const auto& [name, property] : properties.items())
      EXPECT_TRUE(property.contains("description")) << pointer << "/properties/" << name << " has no description";
  }
  for (const auto& [key, value] : node.items()) {
    if (key == "examples" || key == "const" || key == "enum") continue;
    if (value.is_object()) {
      expectClosedAndDescribed(value, pointer + "/" + key);
    } else if (value.is_array()) {
      for (std::size_t i = 0; i < value.size(); ++i) expectClosedAndDescribed(value[i], pointer + "/" + key + "/" + std::to_string(i));
    }
  }
}

TEST(ProtocolSchemas, ObjectsAreClosedAndPropertiesDescribed) {
  for (const auto& embedded : embeddedSchemas()) expectClosedAndDescribed(json::parse(embedded.text), std::string(embedded.type));
}

TEST(ProtocolSchemas, ExamplesInTheFilesConform) {
  int examples = 0;
  for (const auto& embedded : embeddedSchemas()) {
    const json schema = json::parse(embedded.text);
    for (const auto& example : schema.value("examples", json::array())) {
      EXPECT_EQ(validate(example, embedded.type), "") << embedded.type << ": " << example.dump();
      ++examples;
    }
  }
  EXPECT_GE(examples, 11);  // at least one per client message
}

}  // namespace
}  // namespace craneassist::protocol::detail
