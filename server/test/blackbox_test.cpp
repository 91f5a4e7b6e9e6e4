// The black box on its own: records committed and read back in order across rotations,
// its size bounded by max_mib and files, the commit's completion only once a record can be
// read, and `log`'s times.
#include "server/blackbox.hpp"

#include <algorithm>
#include <atomic>
#include <future>
#include <mutex>
#include <thread>
#include <tuple>
#include <filesystem>

#include <gtest/gtest.h>

#include "server/blackbox_command.hpp"
#include "server/net/history_reader.hpp"

namespace craneassist::server {
namespace {

std::string freshDir(const std::string& name) {
  const std::string d = ::testing::TempDir() + "/craneassist_blackbox_" + name;
  std::filesystem::remove_all(d);
  return d;
}

TEST(BlackBox, RecordsAreReadBackInOrderAcrossRotationsAndTheFilesStayWithinTheirBound) {
  const std::string dir = freshDir("rotation");
  BlackBoxConfig c;
  c.path = dir + "/box.db";
  c.max_mib = 0.6;  // 0.2 MiB a file
  c.files = 3;
  std::uint64_t rotations = 0;
  {
    BlackBox box(c);
    for (int i = 0; i < 6000; ++i) {
      BlackBoxRecord r;
      r.utc = 1000.0 + i;
      r.kind = i % 2 ? "command" : "state";
      r.command_id = std::to_string(i);
      r.text = std::string(80, 'x');
      box.append(std::move(r));
      if (i % 500 == 0) box.flush();  // batches of many sizes
    }
    box.flush();
    rotations = box.stats().rotations;
    EXPECT_EQ(box.stats().dropped, 0u);
    EXPECT_EQ(box.stats().failures, 0u);
  }
  EXPECT_GE(rotations, 3u) << "6000 records of ~150 bytes should fill more than three 0.2 MiB files";
  double bytes = 0;
  int files = 0;
  for (const auto& f : std::filesystem::directory_iterator(dir)) {
    bytes += static_cast<double>(f.file_size());
    files += f.path().extension() != ".db-wal" && f.path().extension() != ".db-shm" ? 1 : 0;
  }
  EXPECT_LE(files, 3);
  EXPECT_LT(bytes, 1.5 * c.max_mib * 1024 * 1024) << "the black box outgrew its bound";
  const std::vector<BlackBoxRow> rows = readBlackBox(c.path, 0, 1e300, "");
  ASSERT_FALSE(rows.empty());
  for (std::size_t i = 1; i < rows.size(); ++i) {
    ASSERT_LT(std::stoi(rows[i - 1].record.command_id), std::stoi(rows[i].record.command_id)) << "out of order at " << i;
  }
  EXPECT_EQ(rows.back().record.command_id, "5999") << "the newest record is there";
  EXPECT_NE(rows.front().record.command_id, "0") << "the oldest rotated out";
  // Filters: a window of time and a kind.
  const std::vector<BlackBoxRow> window = readBlackBox(c.path, 6990, 6995, "command");
  ASSERT_EQ(window.size(), 3u);  // 5991, 5993, 5995
  EXPECT_EQ(window.front().record.command_id, "5991");
}

TEST(BlackBox, ACommitsCompletionRunsOnlyOnceTheRecordCanBeRead) {
  const std::string dir = freshDir("completion");
  BlackBoxConfig c;
  c.path = dir + "/box.db";
  BlackBox box(c);
  std::atomic<int> readable{0}, completions{0};
  for (int i = 0; i < 50; ++i) {
    BlackBoxRecord r;
    r.utc = utcNow();
    r.kind = "command";
    r.command_id = std::string("c").append(std::to_string(i));
    box.append(std::move(r), [&, i] {
      ++completions;
      for (const BlackBoxRow& row : readBlackBox(c.path, 0, 1e300, "command")) {
        if (row.record.command_id == std::string("c").append(std::to_string(i))) {
          ++readable;
          break;
        }
      }
    });
  }
  box.flush();
  EXPECT_EQ(completions.load(), 50);
  EXPECT_EQ(readable.load(), 50) << "a completion ran before its record was committed";
}

TEST(BlackBox, AFolderThatCannotBeMadeIsNamed) {
  BlackBoxConfig c;
  c.path = "/proc/craneassist-no/box.db";
  try {
    BlackBox box(c);
    FAIL() << "opened a black box under /proc";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("/proc/craneassist-no/box.db"), std::string::npos) << e.what();
  }
  EXPECT_THROW(readBlackBox(::testing::TempDir() + "/craneassist_no_such_box.db", 0, 1, ""), std::runtime_error);
}

TEST(BlackBox, TheEventHistoryIsTheNewestEventsBeforeItsTimeAcrossRotationsWithoutCommands) {
  // 3000 events interleaved with 3000 commands over rotated files: the history holds the
  // events (and the service's starts), never a command nor the refusal summaries, the
  // newest `limit` of those before its time, oldest first, and says when older ones exist.
  const std::string dir = freshDir("history");
  BlackBoxConfig c;
  c.path = dir + "/box.db";
  c.max_mib = 1.2;  // 0.3 MiB a file
  c.files = 4;
  {
    BlackBox box(c);
    for (int i = 0; i < 6000; ++i) {
      BlackBoxRecord r;
      r.utc = 1000.0 + i;
      r.service_time = i;
      if (i % 2) {
        r.kind = "command";
        r.command_id = std::to_string(i);
        r.text = "ack";
      } else {
        r.kind = i % 1000 == 0 ? "start" : i % 10 == 2 ? "refusal_summary" : "stop";
        r.text = std::to_string(i);
      }
      r.detail = std::string(120, 'x');
      box.append(std::move(r));
      if (i % 500 == 0) box.flush();  // rotation is judged per committed batch
    }
    box.flush();
    EXPECT_GE(box.stats().rotations, 2u) << "the test means to read across rotated files";
  }
  const EventRows h = readEventRows(c.path, 1000.0 + 5990, 50);
  EXPECT_TRUE(h.error.empty()) << h.error;
  ASSERT_EQ(h.rows.size(), 50u);
  EXPECT_TRUE(h.more);
  for (std::size_t i = 0; i < h.rows.size(); ++i) {
    const BlackBoxRecord& r = h.rows[i].record;
    EXPECT_TRUE(r.command_id.empty()) << "a command in the history: " << r.command_id;
    EXPECT_NE(r.kind, "refusal_summary");
    EXPECT_LT(r.utc, 1000.0 + 5990);
    if (i > 0) {
      EXPECT_GT(r.utc, h.rows[i - 1].record.utc) << "not oldest first at " << i;
    }
  }
  // The newest before 5990 is event 5988; events are every 2nd record less every 10th's summary.
  EXPECT_EQ(h.rows.back().record.text, "5988");
  EXPECT_EQ(h.rows.front().record.text, "5866");
  // Across a rotation: far enough back that the newest file cannot hold it all.
  const EventRows all = readEventRows(c.path, 1e300, 100000);
  EXPECT_FALSE(all.more);
  ASSERT_GT(all.rows.size(), 1000u);
  EXPECT_EQ(all.rows.back().record.text, "5998");
  EXPECT_TRUE(std::any_of(all.rows.begin(), all.rows.end(), [](const BlackBoxRow& r) { return r.record.kind == "start"; }));
  for (std::size_t i = 1; i < all.rows.size(); ++i) ASSERT_GT(all.rows[i].record.utc, all.rows[i - 1].record.utc) << i;
  // Nothing before the first record; no black box at all reads as empty, not as an error.
  EXPECT_TRUE(readEventRows(c.path, 0, 10).rows.empty());
  EXPECT_TRUE(readEventRows(dir + "/none.db", 1e300, 10).rows.empty());
}

TEST(HistoryReader, ReadsOffTheCallersThreadNamesRunsAndSaysBusyPastItsQueue) {
  // While one read is held in its answer, kMaxWaiting more may wait and the next is
  // refused; every accepted one is answered, starts and stops as service events, rows from
  // before the run's start as earlier-run ones.
  const std::string dir = freshDir("reader");
  BlackBoxConfig c;
  c.path = dir + "/box.db";
  BlackBox box(c);
  for (const auto& [utc, kind, text] : std::vector<std::tuple<double, std::string, std::string>>{
           {100, "start", "craneassist 0.1.0 started on the sim backend"}, {101, "stop", "Stopped by the operator."},
           {102, "shutdown", "stopped (stopped)"}, {200, "start", "craneassist 0.1.0 started on the sim backend"},
           {201, "mode", "Mode: assist."}}) {
    BlackBoxRecord r;
    r.utc = utc;
    r.kind = kind;
    r.text = text;
    box.append(std::move(r));
  }
  std::promise<void> release;
  std::shared_future<void> released = release.get_future().share();
  std::mutex m;
  std::vector<protocol::EventHistory> answers;
  std::atomic<int> answered{0};
  const std::thread::id caller = std::this_thread::get_id();
  std::atomic<bool> off_thread{true};
  {
    net::HistoryReader reader(box, 150.0);
    const auto done = [&](protocol::EventHistory h) {
      if (std::this_thread::get_id() == caller) off_thread = false;
      if (h.id == "first") released.wait();
      std::lock_guard lock(m);
      answers.push_back(std::move(h));
      ++answered;
    };
    ASSERT_TRUE(reader.submit("first", 1e300, 10, done));
    // The first is taken up (and held in its answer) before the queue is filled.
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    int accepted = 0;
    for (int i = 0; i < 10; ++i) accepted += reader.submit("more" + std::to_string(i), 150.0, 10, done) ? 1 : 0;
    EXPECT_EQ(accepted, static_cast<int>(net::HistoryReader::kMaxWaiting));
    release.set_value();
    for (int i = 0; i < 400 && answered.load() < 1 + accepted; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(5));
    EXPECT_EQ(answered.load(), 1 + accepted);
  }
  EXPECT_TRUE(off_thread.load()) << "an answer was read on the caller's thread";
  const auto first = std::find_if(answers.begin(), answers.end(), [](const auto& h) { return h.id == "first"; });
  ASSERT_NE(first, answers.end());
  ASSERT_EQ(first->events.size(), 5u);
  EXPECT_EQ(first->events[0].kind, "service");
  EXPECT_EQ(first->events[0].text, "Service started: craneassist 0.1.0 started on the sim backend.");
  EXPECT_FALSE(first->events[0].this_run);
  EXPECT_EQ(first->events[2].kind, "service");
  EXPECT_EQ(first->events[2].text, "Service stopped (stopped).");
  EXPECT_TRUE(first->events[3].this_run);
  EXPECT_TRUE(first->events[4].this_run);
  EXPECT_EQ(first->events[4].kind, "mode");
  for (const auto& h : answers) {
    if (h.id == "first") continue;
    EXPECT_EQ(h.events.size(), 3u) << "before 150: the earlier run's three";
    EXPECT_FALSE(h.more);
  }
}

TEST(LogTimes, UtcTimesAndSpansBackFromNowAreReadAndAnythingElseIsNamed) {
  EXPECT_DOUBLE_EQ(parseLogTime("2026-12-18T14:05:00Z", "--since", 0), 1797602700.0);
  EXPECT_DOUBLE_EQ(parseLogTime("2026-12-18", "--since", 0), 1797552000.0);
  EXPECT_DOUBLE_EQ(parseLogTime("2026-12-18T14:05:00.5Z", "--since", 0), 1797602700.5);
  EXPECT_DOUBLE_EQ(parseLogTime("90s", "--since", 1000), 910);
  EXPECT_DOUBLE_EQ(parseLogTime("15m", "--since", 1000), 100);
  EXPECT_DOUBLE_EQ(parseLogTime("2h", "--since", 10000), 2800);
  EXPECT_DOUBLE_EQ(parseLogTime("1d", "--since", 100000), 13600);
  for (const char* bad : {"yesterday", "2026-13-01", "15 m", "-5m", ""}) {
    try {
      parseLogTime(bad, "--until", 0);
      ADD_FAILURE() << "accepted '" << bad << "'";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("--until"), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace craneassist::server
