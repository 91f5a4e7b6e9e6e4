// API tests, what the service keeps: the black box (every command with its answer, the
// control loop's events), the event history a viewer asks for, and the MCAP recordings,
// against the service on the simulated crane through real sockets (tests/api_test_support.hpp).
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>

#include "protocol/messages.hpp"
#include "tests/api_test_support.hpp"

namespace craneassist::tests {
namespace {

TEST_F(Api, EveryCommandWithItsAnswerAndSessionAndTheControlLoopsEventsAreInTheBlackBox) {
  // The black box of this test process: the start with the software and configuration it
  // ran, each command as received with its ack or refusal and the session that sent it,
  // the control loop's stop with its reason, and the shutdown.
  start();
  ASSERT_TRUE(config_.blackbox.has_value());
  auto op = join("operator");
  auto viewer = join("viewer");
  waitForMap(*op);
  op->send(json({{"type", "mode"}, {"id", "bb-mode"}, {"mode", "auto"}}));
  op->send(msg::goal("bb-goal", 4.0, 2.5, 1.5, 0.0));
  ASSERT_TRUE(op->ack("bb-mode", 3.0).has_value());
  ASSERT_TRUE(op->ack("bb-goal", 3.0).has_value());
  EXPECT_TRUE(readStatusesUntil(*op, [](const json& s) { return s.at("state") == "moving"; }, 10.0).matched);
  op->send(msg::stop("bb-stop"));
  op->send(json({{"type", "mode"}, {"id", "bb-fly"}, {"mode", "fly"}}));
  viewer->send(msg::goal("bb-viewer", 4.0, 2.5, 1.5, 0.0));
  ASSERT_TRUE(op->ack("bb-stop", 3.0).has_value());
  const std::optional<json> fly = op->ack("bb-fly", 3.0);
  ASSERT_TRUE(fly.has_value());
  const std::optional<json> forbidden = viewer->ack("bb-viewer", 3.0);
  ASSERT_TRUE(forbidden.has_value());
  EXPECT_TRUE(readStatusesUntil(*op, [](const json& s) { return s.at("state") == "stopped"; }, 10.0).matched);
  const std::string path = config_.blackbox->path;
  service_->shutdown();
  const std::vector<server::BlackBoxRow> rows = server::readBlackBox(path, 0, 1e300, "");
  auto find = [&](const std::function<bool(const server::BlackBoxRecord&)>& pred) -> const server::BlackBoxRecord* {
    for (const auto& r : rows) {
      if (pred(r.record)) return &r.record;
    }
    return nullptr;
  };
  const server::BlackBoxRecord* start_record = find([](const auto& r) { return r.kind == "start"; });
  ASSERT_NE(start_record, nullptr);
  const json facts = json::parse(start_record->detail);
  EXPECT_EQ(facts.at("config_sha256").get<std::string>().size(), 64u);
  EXPECT_FALSE(facts.at("version").get<std::string>().empty());
  for (const char* id : {"bb-mode", "bb-goal", "bb-stop"}) {
    const server::BlackBoxRecord* r = find([&](const auto& x) { return x.kind == "command" && x.command_id == id; });
    ASSERT_NE(r, nullptr) << id << " is not in the black box";
    EXPECT_EQ(r->role, "operator");
    EXPECT_EQ(r->code, "") << id;
    EXPECT_EQ(r->text, "ack");
    EXPECT_NE(r->detail.find(id), std::string::npos) << "the command as received: " << r->detail;
  }
  const server::BlackBoxRecord* fly_record = find([](const auto& x) { return x.command_id == "bb-fly"; });
  ASSERT_NE(fly_record, nullptr);
  EXPECT_EQ(fly_record->code, fly->at("error").at("code").get<std::string>());
  const server::BlackBoxRecord* viewer_record = find([](const auto& x) { return x.command_id == "bb-viewer"; });
  ASSERT_NE(viewer_record, nullptr);
  EXPECT_EQ(viewer_record->code, "forbidden");
  EXPECT_EQ(viewer_record->role, "viewer");
  EXPECT_NE(viewer_record->session, find([](const auto& x) { return x.command_id == "bb-goal"; })->session)
      << "the viewer's refusal is recorded with its own session";
  EXPECT_NE(find([](const auto& x) { return x.kind == "stop" && x.code == "operator_stop"; }), nullptr)
      << "the control loop's stop is not in the black box";
  EXPECT_NE(find([](const auto& x) { return x.kind == "shutdown"; }), nullptr);
}

// What a dashboard's history request answers: the black box's events from before that
// session's welcome, oldest first, this run's and (after a restart) the earlier run's.
std::optional<json> askHistory(WsTestClient& c, const std::string& id, std::optional<int> limit = std::nullopt) {
  json request = {{"type", "history"}, {"id", id}};
  if (limit) request["limit"] = *limit;
  c.send(request);
  const std::optional<json> a = c.ack(id, 5.0);
  EXPECT_TRUE(a.has_value()) << "no ack for " << id;
  if (!a || !a->at("ok").get<bool>()) return a;
  const std::optional<json> h = c.waitFor([&](const json& m) { return m.at("type") == "event_history" && m.at("id") == id; }, 5.0);
  EXPECT_TRUE(h.has_value()) << "no event_history for " << id;
  if (h) {
    EXPECT_EQ(protocol::validate(*h, "event_history"), "");
  }
  return h;
}

std::size_t countEvents(const json& history, const std::function<bool(const json&)>& pred) {
  return static_cast<std::size_t>(std::count_if(history.at("events").begin(), history.at("events").end(), pred));
}

TEST_F(Api, AViewersHistoryHoldsTheEventsBeforeItsWelcomeAndTheEarlierRunsAfterARestart) {
  const std::string dir = (std::filesystem::temp_directory_path() / ("craneassist-test-history-" + std::to_string(::getpid()))).string();
  std::filesystem::remove_all(dir);
  const auto own_box = [&](ServerConfig& c) { c.blackbox->path = dir + "/blackbox.db"; };
  start(own_box);
  {
    auto op = join("operator");
    ASSERT_NO_FATAL_FAILURE(driveTo(*op, "h-goal", kGoalX, kGoalY, kGoalZ));
    op->send(msg::stop("h-stop"));
    ASSERT_TRUE(op->ack("h-stop", 3.0).has_value());
    EXPECT_TRUE(readStatusesUntil(*op, stateIs("stopped"), 10.0).matched);
    op->send(json({{"type", "mode"}, {"id", "h-mode"}, {"mode", "assist"}}));
    ASSERT_TRUE(op->ack("h-mode", 3.0).has_value());
    ASSERT_TRUE(op->waitFor([](const json& m) { return m.at("type") == "event" && m.at("kind") == "mode"; }, 5.0).has_value());

    auto viewer = join("viewer");
    const std::optional<json> h1 = askHistory(*viewer, "h1");
    ASSERT_TRUE(h1.has_value());
    const json& events = h1->at("events");
    ASSERT_FALSE(events.empty());
    EXPECT_EQ(events.front().at("kind"), "service") << "the run's start comes first";
    EXPECT_EQ(countEvents(*h1, [](const json& e) { return e.at("kind") == "mode"; }), 1u) << h1->dump();
    EXPECT_EQ(countEvents(*h1, [](const json& e) { return e.at("kind") == "stop" && e.at("code") == "operator_stop"; }), 1u);
    EXPECT_EQ(countEvents(*h1, [](const json& e) { return e.at("kind") == "connection"; }), 1u) << "the operator's connection";
    EXPECT_EQ(countEvents(*h1, [](const json& e) { return !e.at("this_run").get<bool>(); }), 0u);
    for (std::size_t i = 1; i < events.size(); ++i) EXPECT_LE(events[i - 1].at("utc"), events[i].at("utc")) << i;
    EXPECT_FALSE(h1->at("more").get<bool>());

    // After the welcome, events come live and are not in the history.
    op->send(json({{"type", "mode"}, {"id", "h-mode2"}, {"mode", "auto"}}));
    ASSERT_TRUE(op->ack("h-mode2", 3.0).has_value());
    ASSERT_TRUE(viewer->waitFor([](const json& m) { return m.at("type") == "event" && m.at("kind") == "mode"; }, 5.0).has_value());
    const std::optional<json> h2 = askHistory(*viewer, "h2");
    ASSERT_TRUE(h2.has_value());
    EXPECT_EQ(h2->at("events"), events) << "a later request reads the same span: up to the welcome";
    // The limit keeps the newest.
    const std::optional<json> h3 = askHistory(*viewer, "h3", 2);
    ASSERT_TRUE(h3.has_value());
    ASSERT_EQ(h3->at("events").size(), 2u);
    EXPECT_TRUE(h3->at("more").get<bool>());
    EXPECT_EQ(h3->at("events").back(), events.back());
  }
  service_->shutdown();
  service_.reset();

  start(own_box);
  auto viewer = join("viewer");
  const std::optional<json> after = askHistory(*viewer, "h4");
  ASSERT_TRUE(after.has_value());
  EXPECT_EQ(countEvents(*after, [](const json& e) { return !e.at("this_run").get<bool>() && e.at("kind") == "stop" && e.at("code") == "operator_stop"; }), 1u)
      << "the earlier run's stop, with its reason";
  EXPECT_EQ(countEvents(*after, [](const json& e) {
              return !e.at("this_run").get<bool>() && e.at("kind") == "service" && e.at("text").get<std::string>().rfind("Service stopped", 0) == 0;
            }), 1u) << "the earlier run's shutdown";
  EXPECT_EQ(countEvents(*after, [](const json& e) { return e.at("this_run").get<bool>() && e.at("kind") == "service"; }), 1u)
      << "this run's start";
  service_->shutdown();
  std::filesystem::remove_all(dir);
}

TEST_F(Api, HistoryWithoutABlackBoxIsRefusedAsNotAvailable) {
  start([](ServerConfig& c) { c.blackbox.reset(); });
  auto viewer = join("viewer");
  const std::optional<json> a = askHistory(*viewer, "h1");
  ASSERT_TRUE(a.has_value());
  EXPECT_EQ(a->at("type"), "ack");
  EXPECT_EQ(a->at("error").at("code"), "not_available");
  EXPECT_TRUE(viewer->isOpen());
}

// @mcap/core's reading of a recording (web/test/mcap_read.mjs: its indexed and stream
// readers agree, every message has its schema's required fields), with every message of
// the topics in `all`; nullopt when it refused the file (its message on stderr).
std::optional<json> readWithMcapCore(const std::string& file, const std::vector<std::string>& all) {
  std::string command = "node '" + kRoot + "/web/test/mcap_read.mjs' '" + file + "'";
  for (const std::string& t : all) command.append(" --all ").append(t);
  FILE* pipe = ::popen(command.c_str(), "r");
  if (!pipe) return std::nullopt;
  std::string out;
  char buffer[65536];
  for (std::size_t n; (n = std::fread(buffer, 1, sizeof buffer, pipe)) > 0;) out.append(buffer, n);
  if (::pclose(pipe) != 0) return std::nullopt;
  return json::parse(out);
}

bool mcapCoreAvailable() {
  return std::system("command -v node > /dev/null") == 0 && std::filesystem::is_directory(kRoot + "/web/node_modules/@mcap/core");
}

TEST_F(Api, ARecordingHoldsEveryChannelInRotatedFilesThatMcapCoreReads) {
  // serve --record with 1 MiB files: a goal driven to, a refused command, the joystick in
  // assist mode. Every file is a complete indexed MCAP with all eight channels; together
  // they hold every message recorded, none dropped: the cycles, the plan, the events, the
  // commands with their answers, the clouds and the slices.
  if (!mcapCoreAvailable()) GTEST_SKIP() << "node or web/node_modules/@mcap/core missing (npm ci in web/)";
  const std::string dir = (std::filesystem::temp_directory_path() / ("craneassist-test-recording-" + std::to_string(::getpid()))).string();
  std::filesystem::remove_all(dir);
  start([&](ServerConfig& c) {
    c.record_dir = dir;
    c.recording.max_file_mib = 1;
    c.recording.edf_hz = 2;
  });
  {
    auto op = join("operator");
    ASSERT_NO_FATAL_FAILURE(driveTo(*op, "rec-goal", kGoalX, kGoalY, kGoalZ));
    op->send(json({{"type", "mode"}, {"id", "rec-fly"}, {"mode", "fly"}}));
    ASSERT_TRUE(op->ack("rec-fly", 3.0).has_value());
    readStatusesUntil(*op, stateIs("reached"), 15.0);
    op->send(json({{"type", "mode"}, {"id", "rec-assist"}, {"mode", "assist"}}));
    ASSERT_TRUE(op->ack("rec-assist", 3.0).has_value());
    for (int i = 0; i < 10; ++i) {
      op->send(json({{"type", "joystick"}, {"axes", {0.3, 0, 0, 0, 0}}, {"enable", true}}));
      op->pump(0.05);
    }
    op->send(json({{"type", "joystick"}, {"axes", {0, 0, 0, 0, 0}}, {"enable", true}}));
    op->pump(1.0);
  }
  service_->shutdown();
  const std::optional<record::RecorderStats> stats = service_->recording();
  ASSERT_TRUE(stats.has_value());
  EXPECT_EQ(stats->dropped, 0u);
  EXPECT_EQ(stats->failures, 0u);
  std::vector<std::string> files;
  for (const auto& f : std::filesystem::directory_iterator(dir)) files.push_back(f.path().string());
  std::sort(files.begin(), files.end());
  ASSERT_GE(files.size(), 2u) << "1 MiB files: the run should rotate";
  EXPECT_EQ(files.size(), stats->files);
  const std::vector<std::string> topics = {"/joint_states", "/status", "/events", "/commands", "/horizon", "/reference", "/lidar/points", "/edf_slice"};
  std::map<std::string, std::size_t> counts;
  std::vector<json> commands, events;
  std::size_t total = 0;
  for (const std::string& file : files) {
    SCOPED_TRACE(file);
    const std::optional<json> report = readWithMcapCore(file, {"/commands", "/events"});
    ASSERT_TRUE(report.has_value()) << "@mcap/core does not read it";
    EXPECT_TRUE(report->at("indexed").get<bool>());
    for (const std::string& t : topics) {
      ASSERT_TRUE(report->at("channels").contains(t)) << t << " is not a channel of this file";
      const json& c = report->at("channels").at(t);
      counts[t] += c.at("messages").get<std::size_t>();
      // The protocol's channels carry the protocol's messages.
      static const std::map<std::string, std::string> kProtocolType = {
          {"/status", "status"}, {"/horizon", "horizon"}, {"/reference", "reference"}, {"/events", "event"}};
      if (const auto it = kProtocolType.find(t); it != kProtocolType.end() && !c.at("first").is_null()) {
        EXPECT_EQ(protocol::validate(c.at("first"), it->second), "") << t;
      }
    }
    for (const json& m : report->at("channels").at("/commands").at("all")) commands.push_back(m);
    for (const json& m : report->at("channels").at("/events").at("all")) events.push_back(m);
    total += report->at("messages").get<std::size_t>();
  }
  EXPECT_EQ(total, stats->messages) << "what the service recorded is what the files hold";
  for (const std::string& t : topics) EXPECT_GT(counts[t], 0u) << t;
  EXPECT_EQ(counts["/joint_states"], counts["/status"]) << "one joint state per status";
  EXPECT_EQ(counts["/horizon"], counts["/status"]);
  const auto command = [&](const std::string& id) -> const json* {
    for (const json& c : commands) {
      if (c.at("id") == id) return &c;
    }
    return nullptr;
  };
  ASSERT_NE(command("rec-goal"), nullptr);
  EXPECT_TRUE(command("rec-goal")->at("ok").get<bool>());
  EXPECT_EQ(command("rec-goal")->at("role"), "operator");
  EXPECT_NE(command("rec-goal")->at("frame").get<std::string>().find("\"rec-goal\""), std::string::npos) << "the frame as received";
  ASSERT_NE(command("rec-fly"), nullptr);
  EXPECT_FALSE(command("rec-fly")->at("ok").get<bool>());
  EXPECT_EQ(command("rec-fly")->at("code"), "bad_message");
  EXPECT_GE(std::count_if(commands.begin(), commands.end(), [](const json& c) { return c.at("message") == "joystick"; }), 11)
      << "every joystick frame that drove the crane";
  EXPECT_TRUE(std::any_of(events.begin(), events.end(), [](const json& e) { return e.at("kind") == "plan"; }));
  EXPECT_TRUE(std::any_of(events.begin(), events.end(), [](const json& e) { return e.at("kind") == "mode"; }));
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace craneassist::tests
