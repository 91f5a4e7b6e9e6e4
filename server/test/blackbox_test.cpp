// The black box on its own: records committed and read back in order across rotations,
// its size bounded by max_mib and files, the commit's completion only once a record can be
// read, and `log`'s times.
#include "server/blackbox.hpp"

#include <atomic>
#include <filesystem>

#include <gtest/gtest.h>

#include "server/blackbox_command.hpp"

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
