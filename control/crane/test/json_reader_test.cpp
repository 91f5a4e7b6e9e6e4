// The validated JSON reader: unknown keys anywhere in the tree are reported by the root's
// finish(), named by their path; no destructor throws.
#include "control/crane/json_reader.hpp"

#include <gtest/gtest.h>

namespace craneassist::config {
namespace {

std::string errorOf(const json& j) {
  try {
    Reader r(j, "cfg");
    r.number("a");
    {
      Reader inner(r.at("inner"), r.pathOf("inner"));
      inner.number("b");
    }
    r.finish();
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

TEST(JsonReader, UnknownKeysAnywhereAreNamedByTheRootsFinish) {
  EXPECT_EQ(errorOf(json::parse(R"({"a": 1, "inner": {"b": 2}})")), "");
  EXPECT_EQ(errorOf(json::parse(R"({"a": 1, "inner": {"b": 2, "c": 3}})")), "cfg.inner.c: unknown field");
  EXPECT_EQ(errorOf(json::parse(R"({"a": 1, "inner": {"b": 2}, "d": 4})")), "cfg.d: unknown field");
  // The first one found: the inner object's, which ended first.
  EXPECT_EQ(errorOf(json::parse(R"({"d": 4, "a": 1, "inner": {"b": 2, "c": 3}})")), "cfg.inner.c: unknown field");
  // A missing field is reported where it is read, before the check of unknown keys.
  EXPECT_EQ(errorOf(json::parse(R"({"inner": {"b": 2, "c": 3}})")), "cfg.a: missing");
}

TEST(JsonReader, ANestedReaderInAnotherFunctionIsAChildOfTheOpenOne) {
  const auto child = [](const json& j) {
    Reader c(j, "cfg.part");
    c.number("x");
  };
  const json j = json::parse(R"({"part": {"x": 1, "y": 2}, "deep": {"x": 1, "z": {"w": 1}}})");
  Reader r(j, "cfg");
  child(r.at("part"));
  {
    Reader deep(r.at("deep"), r.pathOf("deep"));
    deep.number("x");
    Reader z(deep.at("z"), deep.pathOf("z"));  // reads nothing: its w is unknown, two levels down
  }
  try {
    r.finish();
    FAIL() << "the child's unknown key was lost";
  } catch (const ConfigError& e) {
    EXPECT_STREQ(e.what(), "cfg.part.y: unknown field");
  }
  // The grandchild's finding reaches the root too.
  const json k = json::parse(R"({"deep": {"z": {"w": 1}}})");
  Reader r2(k, "cfg");
  {
    Reader deep(r2.at("deep"), r2.pathOf("deep"));
    Reader z(deep.at("z"), deep.pathOf("z"));
  }
  try {
    r2.finish();
    FAIL() << "the grandchild's unknown key was lost";
  } catch (const ConfigError& e) {
    EXPECT_STREQ(e.what(), "cfg.deep.z.w: unknown field");
  }
}

TEST(JsonReaderDeathTest, ARootEndingWithoutFinishIsABugThatAborts) {
  const json j = json::parse(R"({"a": 1})");
  EXPECT_DEATH(
      {
        Reader r(j, "cfg");
        r.number("a");
      },
      "config::Reader for cfg ended without finish\\(\\)");
}

}  // namespace
}  // namespace craneassist::config
