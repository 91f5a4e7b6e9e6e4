// The stop codes: one list in C++ (stop_code.cpp), the same in the status schema and in
// the cab's words (web/src/protocol.js), each text a sentence.
#include "control/assist/stop_code.hpp"

#include <fstream>
#include <regex>
#include <set>
#include <sstream>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

namespace craneassist::assist {
namespace {

const std::string kRoot = CRANEASSIST_SOURCE_DIR;

std::string readFile(const std::string& path) {
  std::ifstream in(path);
  EXPECT_TRUE(in.good()) << "cannot read " << path;
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

std::set<std::string> cppCodes() {
  std::set<std::string> out;
  for (const StopCode c : allStopCodes()) out.insert(toString(c));
  return out;
}

TEST(StopCode, EveryCodeHasItsOwnWireCodeAndASentenceAndParsesBack) {
  ASSERT_EQ(allStopCodes().size(), 17u)
      << "DESIGN.md's stop reasons with unobserved_space and lidar_stale, and the two of issue 17: joint_feedback_invalid, planner_failure";
  EXPECT_EQ(cppCodes().size(), allStopCodes().size()) << "two codes share a wire code";
  for (const StopCode c : allStopCodes()) {
    ASSERT_TRUE(parseStopCode(toString(c)).has_value()) << toString(c);
    EXPECT_EQ(*parseStopCode(toString(c)), c) << toString(c);
    const std::string text = stopText(c);
    ASSERT_FALSE(text.empty()) << toString(c);
    EXPECT_EQ(text.back(), '.') << toString(c) << ": " << text;
  }
  EXPECT_FALSE(parseStopCode("blocked_by_obstacles").has_value());
  EXPECT_FALSE(parseStopCode("").has_value());
}

TEST(StopCode, TheStatusSchemaEnumeratesExactlyTheseCodes) {
  const nlohmann::json schema = nlohmann::json::parse(readFile(kRoot + "/protocol/schema/status.schema.json"));
  const nlohmann::json& code = schema.at("properties").at("stop_reason").at("properties").at("code");
  ASSERT_TRUE(code.contains("enum")) << code.dump();
  std::set<std::string> listed;
  for (const auto& c : code.at("enum")) listed.insert(c.get<std::string>());
  EXPECT_EQ(listed, cppCodes());
}

TEST(StopCode, TheCabHasWordsForExactlyTheseCodes) {
  const std::string js = readFile(kRoot + "/web/src/protocol.js");
  const std::size_t begin = js.find("export const STOP_WORDS = {");
  ASSERT_NE(begin, std::string::npos) << "STOP_WORDS not found in web/src/protocol.js";
  const std::size_t end = js.find("};", begin);
  ASSERT_NE(end, std::string::npos);
  const std::string body = js.substr(begin, end - begin);
  const std::regex key(R"(\n\s*([a-z][a-z0-9_]*)\s*:)");
  std::set<std::string> words;
  for (auto it = std::sregex_iterator(body.begin(), body.end(), key); it != std::sregex_iterator(); ++it) {
    words.insert((*it)[1].str());
  }
  EXPECT_EQ(words, cppCodes());
}

}  // namespace
}  // namespace craneassist::assist
