// record_write_sample: the sample for the cross-check with @mcap/core.
//   record_write_sample OUT.mcap                  writes three channels, a few messages, two chunks
//   record_write_sample --expect OUT.mcap OUT.json checks web/test/mcap_read.mjs's report on it
// The sample's contents are the one table below, so the check compares the Node reader's
// view with what was written, not with this module's own reading.
#include <cstdint>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "record/mcap_writer.hpp"

namespace {

using craneassist::record::ChannelSpec;
using craneassist::record::McapWriter;

struct SampleMessage {
  std::size_t channel;  // index into channels()
  std::uint64_t log_time_ns;
  const char* data;
};

std::vector<ChannelSpec> channels() {
  ChannelSpec status;
  status.topic = "/craneassist/status";
  status.schema_name = "craneassist.status";
  status.schema_text = R"({"type":"object","required":["type","t","state"],"properties":{"t":{"type":"number"}}})";
  status.metadata = {{"rate_hz", "10"}};
  ChannelSpec event;
  event.topic = "/craneassist/event";
  event.schema_name = "craneassist.event";
  event.schema_text = R"({"type":"object","required":["type","kind"]})";
  ChannelSpec command;
  command.topic = "/craneassist/command";
  command.schema_name = "craneassist.command";
  command.schema_text = R"({"type":"object","required":["type","id"]})";
  return {status, event, command};
}

// In write order; one status message is older than the event before it.
const std::vector<SampleMessage> kMessages = {
    {0, 1'000'000'000, R"({"type":"status","t":1.0,"state":"idle"})"},
    {1, 1'050'000'000, R"({"type":"event","kind":"start"})"},
    {2, 1'060'000'000, R"({"type":"goal","id":"c1","pose":{"x":4,"y":2}})"},
    {0, 1'040'000'000, R"({"type":"status","t":1.04,"state":"idle"})"},
    {0, 1'100'000'000, R"({"type":"status","t":1.1,"state":"moving"})"},
    // a chunk ends here
    {1, 1'200'000'000, R"({"type":"event","kind":"plan","detail":"ok"})"},
    {0, 1'200'000'000, R"({"type":"status","t":1.2,"state":"moving"})"},
    {2, 1'300'000'000, R"({"type":"stop","id":"c2"})"},
};
constexpr std::size_t kFirstChunk = 5;

int write(const std::string& path) {
  McapWriter w(path);
  std::vector<std::uint16_t> ids;
  for (const ChannelSpec& c : channels()) ids.push_back(w.addChannel(c));
  for (std::size_t i = 0; i < kMessages.size(); ++i) {
    if (i == kFirstChunk) w.flushChunk();
    const SampleMessage& m = kMessages[i];
    w.write(ids[m.channel], m.log_time_ns, m.log_time_ns, m.data);
  }
  w.close();
  return 0;
}

int expect(const std::string& mcap, const std::string& json_path) {
  std::ifstream in(json_path);
  const nlohmann::json report = nlohmann::json::parse(in);
  std::vector<std::string> problems;
  const auto check = [&](bool ok, const std::string& what) {
    if (!ok) problems.push_back(what);
  };
  check(report.value("file", "") == mcap, "file is " + report.value("file", "?"));
  check(report.value("indexed", false), "not read as indexed");
  check(report.value("messages", 0u) == kMessages.size(), "messages " + report["messages"].dump());
  const std::vector<ChannelSpec> specs = channels();
  check(report["channels"].size() == specs.size(), "channels " + report["channels"].dump());
  for (std::size_t c = 0; c < specs.size(); ++c) {
    const nlohmann::json& seen = report["channels"][specs[c].topic];
    std::size_t count = 0;
    const SampleMessage* first = nullptr;  // by log time, as an indexed reader yields them
    for (const SampleMessage& m : kMessages) {
      if (m.channel != c) continue;
      ++count;
      if (!first || m.log_time_ns < first->log_time_ns) first = &m;
    }
    check(seen.value("schema", "") == specs[c].schema_name, specs[c].topic + ": schema " + seen["schema"].dump());
    check(seen.value("messages", 0u) == count, specs[c].topic + ": messages " + seen["messages"].dump());
    check(first && seen["first"] == nlohmann::json::parse(first->data), specs[c].topic + ": first " + seen["first"].dump());
  }
  for (const std::string& p : problems) std::cerr << json_path << ": " << p << '\n';
  if (problems.empty()) std::cout << json_path << ": @mcap/core read what was written\n";
  return problems.empty() ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    const std::vector<std::string> args(argv + 1, argv + argc);
    if (args.size() == 1) return write(args[0]);
    if (args.size() == 3 && args[0] == "--expect") return expect(args[1], args[2]);
    std::cerr << "usage: record_write_sample OUT.mcap | record_write_sample --expect OUT.mcap OUT.json\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "record_write_sample: " << e.what() << '\n';
    return 1;
  }
}
