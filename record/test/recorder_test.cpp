#include "record/recorder.hpp"

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <future>
#include <set>
#include <stdexcept>
#include <thread>

#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include "record/test/mcap_check.hpp"
#include "record/test/test_files.hpp"

namespace craneassist::record {
namespace {

namespace fs = std::filesystem;
using test::checkMcap;
using test::checkMcapFile;
using test::freshFolder;

std::vector<ChannelSpec> threeChannels() {
  std::vector<ChannelSpec> out;
  for (const char* topic : {"/status", "/events", "/map"}) {
    ChannelSpec spec;
    spec.topic = topic;
    spec.schema_name = std::string("craneassist") + topic;
    spec.schema_text = R"({"type":"object","required":["i"]})";
    out.push_back(spec);
  }
  return out;
}

std::string message(int i, std::size_t padding = 0) {
  return "{\"i\":" + std::to_string(i) + ",\"pad\":\"" + std::string(padding, 'p') + "\"}";
}

// The recordings of `prefix` in `folder`, oldest first (their names sort so).
std::vector<fs::path> recordings(const fs::path& folder, const std::string& prefix) {
  std::vector<fs::path> out;
  for (const auto& e : fs::directory_iterator(folder)) {
    const std::string name = e.path().filename().string();
    if (name.rfind(prefix + "-", 0) == 0 && e.path().extension() == ".mcap") out.push_back(e.path());
  }
  std::sort(out.begin(), out.end());
  return out;
}

TEST(Recorder, FileModeRecordsEveryMessageOfSeveralPostingThreads) {
  const fs::path file = freshFolder() / "sub" / "run.mcap";  // its folder is created
  constexpr int kThreads = 4, kEach = 500;
  {
    RecorderConfig config;
    config.path = file.string();
    config.queue_messages = kThreads * kEach;  // room for all: nothing may be dropped
    Recorder recorder(config, threeChannels());
    std::vector<std::thread> posters;
    for (int t = 0; t < kThreads; ++t) {
      posters.emplace_back([&recorder, t] {
        for (int i = 0; i < kEach; ++i) {
          const int n = t * kEach + i;
          EXPECT_TRUE(recorder.post(static_cast<std::size_t>(n % 3), 1'000'000ull * n, message(n)));
        }
      });
    }
    for (auto& p : posters) p.join();
    recorder.flush();
    const RecorderStats s = recorder.stats();
    EXPECT_EQ(s.messages, std::uint64_t{kThreads * kEach});
    EXPECT_EQ(s.dropped, 0u);
    EXPECT_EQ(s.failures, 0u);
    EXPECT_EQ(s.files, 1u);
    EXPECT_EQ(s.current_file, file.string());
    EXPECT_EQ(s.bytes, fs::file_size(file));  // flushed: every chunk is in the file
  }
  const test::CheckedMcap m = checkMcapFile(file.string());
  ASSERT_EQ(m.messages.size(), std::size_t{kThreads * kEach});
  std::set<std::string> seen;
  std::map<std::uint16_t, std::uint32_t> last_sequence;
  for (const auto& msg : m.messages) {
    seen.insert(msg.data);
    EXPECT_EQ(msg.sequence, ++last_sequence[msg.channel_id]);
    EXPECT_EQ(msg.publish_time_ns, msg.log_time_ns);
  }
  for (int n = 0; n < kThreads * kEach; ++n) EXPECT_TRUE(seen.count(message(n))) << n;
  // n % 3 == 0: 667 of the 2000, 1 and 2: 667 and 666.
  EXPECT_EQ(m.statistics.channel_message_counts, (std::map<std::uint16_t, std::uint64_t>{{1, 667}, {2, 667}, {3, 666}}));
  EXPECT_EQ(m.statistics.start_ns, 0u);
  EXPECT_EQ(m.statistics.end_ns, 1'000'000ull * (kThreads * kEach - 1));
}

TEST(Recorder, FlushPutsEveryMessagePostedBeforeItIntoTheFile) {
  const fs::path file = freshFolder() / "flush.mcap";
  RecorderConfig config;
  config.path = file.string();
  Recorder recorder(config, threeChannels());
  for (int i = 0; i < 10; ++i) recorder.post(0, i, message(i));
  recorder.flush();
  // The file is not closed: read its data section as a crash would leave it.
  EXPECT_EQ(checkMcap(test::fileBytes(file), test::Completeness::cut).messages.size(), 10u);
  for (int i = 10; i < 15; ++i) recorder.post(1, i, message(i));
  recorder.flush();
  EXPECT_EQ(checkMcap(test::fileBytes(file), test::Completeness::cut).messages.size(), 15u);
}

TEST(Recorder, FolderModeRotatesIntoFilesEachCompleteWithEveryChannel) {
  const fs::path folder = freshFolder() / "recordings";
  constexpr double kMaxMiB = 0.1;
  constexpr int kCount = 120;  // of about 4 KiB: 480 KiB, about 5 files of 0.1 MiB
  RecorderStats stats;
  {
    RecorderConfig config;
    config.path = folder.string();
    config.folder = true;
    config.max_file_mib = kMaxMiB;
    Recorder recorder(config, threeChannels());
    for (int i = 0; i < kCount; ++i) ASSERT_TRUE(recorder.post(static_cast<std::size_t>(i % 3), 1000ull * i, message(i, 4096)));
    recorder.flush();
    stats = recorder.stats();
  }
  const auto files = recordings(folder, "craneassist");
  ASSERT_GE(files.size(), 4u);
  EXPECT_EQ(stats.files, files.size());
  EXPECT_EQ(stats.current_file, files.back().string());
  std::uint64_t total = 0, next_time = 0;
  for (std::size_t i = 0; i < files.size(); ++i) {
    const std::string name = files[i].filename().string();
    // craneassist-YYYYmmddTHHMMSSZ-NNN.mcap, NNN the file's number in this recording
    ASSERT_EQ(name.size(), std::string("craneassist-20250101T000000Z-000.mcap").size()) << name;
    EXPECT_EQ(name[20], 'T');
    EXPECT_EQ(name[27], 'Z');
    const test::CheckedMcap m = checkMcapFile(files[i].string());  // complete, indexed, on its own
    EXPECT_EQ(m.channels.size(), 3u) << name;
    EXPECT_EQ(m.schemas.size(), 3u) << name;
    ASSERT_FALSE(m.messages.empty()) << name;
    EXPECT_EQ(m.messages.front().log_time_ns, next_time) << name;  // files continue each other
    next_time = m.messages.back().log_time_ns + 1000;
    total += m.messages.size();
    const auto size = fs::file_size(files[i]);
    if (i + 1 < files.size()) {
      EXPECT_GE(size, kMaxMiB * 1024 * 1024) << name;
    }
    EXPECT_LT(size, kMaxMiB * 1024 * 1024 + 16 * 1024) << name;  // one message and the summary past it
  }
  EXPECT_EQ(total, std::uint64_t{kCount});
}

TEST(Recorder, MaxFilesKeepsOnlyTheNewestFilesOfItsPrefix) {
  const fs::path folder = freshFolder();
  // An older recording of the same prefix, and files that are not its recordings.
  std::ofstream(folder / "craneassist-20200101T000000Z-000.mcap") << "old";
  std::ofstream(folder / "other-20200101T000000Z-000.mcap") << "other";
  std::ofstream(folder / "craneassist-notes.txt") << "notes";
  RecorderStats stats;
  {
    RecorderConfig config;
    config.path = folder.string();
    config.folder = true;
    config.max_file_mib = 0.05;
    config.max_files = 2;
    Recorder recorder(config, threeChannels());
    for (int i = 0; i < 100; ++i) recorder.post(0, i, message(i, 2048));
    recorder.flush();
    stats = recorder.stats();
  }
  EXPECT_GE(stats.files, 4u);
  const auto files = recordings(folder, "craneassist");
  ASSERT_EQ(files.size(), 2u);
  EXPECT_EQ(files.back().string(), stats.current_file);
  // The kept two are the last two of this recording: numbers files-2 and files-1.
  char expected[8];
  std::snprintf(expected, sizeof expected, "-%03llu.", static_cast<unsigned long long>(stats.files - 2));
  EXPECT_NE(files.front().filename().string().find(expected), std::string::npos) << files.front();
  for (const auto& f : files) EXPECT_NO_THROW(checkMcapFile(f.string()));
  EXPECT_TRUE(fs::exists(folder / "other-20200101T000000Z-000.mcap"));
  EXPECT_TRUE(fs::exists(folder / "craneassist-notes.txt"));
  EXPECT_EQ(stats.failures, 0u);
}

TEST(Recorder, AFullQueueDropsCountsAndRefusesWithoutWaiting) {
  // The file is a FIFO that nobody reads yet: the writer blocks on its first chunk (1 MiB)
  // and the queue of 8 fills. The writer blocks at the latest on the 11th message of 100 KiB
  // (they fill that chunk), holding at most 7 more of the batch it took from the queue, and
  // the queue holds 8: of 220 posts at most 11 + 7 + 8 are accepted.
  const fs::path fifo = freshFolder() / "pipe.mcap";
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  std::promise<void> go;
  std::string received;
  std::thread reader([&] {
    const int fd = ::open(fifo.c_str(), O_RDONLY);
    fcntl(fd, F_SETPIPE_SZ, 4096);
    go.get_future().wait();
    char buffer[65536];
    for (ssize_t n; (n = ::read(fd, buffer, sizeof buffer)) > 0;) received.append(buffer, static_cast<std::size_t>(n));
    ::close(fd);
  });
  std::uint64_t accepted = 0, refused = 0;
  {
    RecorderConfig config;
    config.path = fifo.string();
    config.queue_messages = 8;
    Recorder recorder(config, threeChannels());
    const auto started = std::chrono::steady_clock::now();
    for (int i = 0; i < 220; ++i) {
      const bool ok = recorder.post(0, i, message(i, i < 20 ? 100 * 1024 : 0));
      (ok ? accepted : refused) += 1;
    }
    // A post that waited on the disk would wait until `go`, forever.
    EXPECT_LT(std::chrono::steady_clock::now() - started, std::chrono::seconds(10));
    EXPECT_LE(accepted, 26u);
    EXPECT_EQ(recorder.stats().dropped, refused);
    // Over the byte bound: refused whatever the queue holds.
    EXPECT_FALSE(recorder.post(1, 0, std::string(65 * 1024 * 1024, 'b')));
    ++refused;
    go.set_value();
    recorder.flush();
    const RecorderStats s = recorder.stats();
    EXPECT_EQ(s.messages, accepted);
    EXPECT_EQ(s.dropped, refused);
  }
  reader.join();
  const test::CheckedMcap m = checkMcap(received);
  EXPECT_EQ(m.messages.size(), accepted);
  EXPECT_EQ(m.statistics.message_count, accepted);
}

TEST(Recorder, AnUnwritablePathThrowsNamingIt) {
  const fs::path folder = freshFolder();
  std::ofstream(folder / "regular_file") << "x";
  for (const bool folder_mode : {false, true}) {
    RecorderConfig config;
    config.path = (folder / "regular_file" / (folder_mode ? "recordings" : "x.mcap")).string();
    config.folder = folder_mode;
    try {
      Recorder recorder(config, threeChannels());
      FAIL() << "no exception for " << config.path;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(config.path), std::string::npos) << e.what();
    }
  }
  RecorderConfig bad;
  bad.path = (folder / "ok.mcap").string();
  bad.queue_messages = 0;
  try {
    Recorder recorder(bad, threeChannels());
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("queue_messages"), std::string::npos) << e.what();
  }
}

TEST(Recorder, AWriteFailureIsCountedLoggedOnceAndNeverThrownIntoThePoster) {
  // File mode: the second chunk meets the size limit (a full disk); the file is left as
  // written, its first chunk readable, and nothing later is written (that would truncate it).
  const fs::path file = freshFolder() / "full.mcap";
  testing::internal::CaptureStderr();
  RecorderStats s;
  {
    test::FileSizeLimit limit(1536 * 1024);
    RecorderConfig config;
    config.path = file.string();
    Recorder recorder(config, threeChannels());
    for (int i = 0; i < 48; ++i) EXPECT_NO_THROW(recorder.post(0, i, message(i, 64 * 1024)));  // 3 MiB
    recorder.flush();
    for (int i = 48; i < 50; ++i) EXPECT_TRUE(recorder.post(0, i, message(i)));
    recorder.flush();
    s = recorder.stats();
  }
  const std::string log = testing::internal::GetCapturedStderr();
  EXPECT_EQ(s.failures, 1u);
  EXPECT_EQ(s.messages + s.dropped, 50u);
  EXPECT_GE(s.dropped, 2u);
  EXPECT_NE(log.find(file.string()), std::string::npos) << log;
  EXPECT_EQ(log.find(file.string()), log.rfind(file.string())) << "logged more than once: " << log;
  const test::CheckedMcap m = checkMcap(test::fileBytes(file), test::Completeness::cut);
  EXPECT_GE(m.chunks.size(), 1u);
}

TEST(Recorder, FolderModeStartsANewFileAfterAFailure) {
  const fs::path folder = freshFolder();
  RecorderConfig config;
  config.path = folder.string();
  config.folder = true;
  config.prefix = "run";
  Recorder recorder(config, threeChannels());
  {
    test::FileSizeLimit limit(256 * 1024);
    for (int i = 0; i < 20; ++i) recorder.post(0, i, message(i, 64 * 1024));  // 1.3 MiB: the first chunk fails
    recorder.flush();
  }
  EXPECT_EQ(recorder.stats().failures, 1u);
  std::this_thread::sleep_for(std::chrono::duration<double>(Recorder::kRetryAfterS + 0.1));
  EXPECT_TRUE(recorder.post(2, 100, message(100)));
  recorder.flush();
  const RecorderStats s = recorder.stats();
  EXPECT_EQ(s.files, 2u);
  const auto files = recordings(folder, "run");
  ASSERT_EQ(files.size(), 2u) << ::testing::PrintToString(files);
  EXPECT_EQ(s.current_file, files.back().string());
  const test::CheckedMcap m = checkMcap(test::fileBytes(files.back()), test::Completeness::cut);
  ASSERT_EQ(m.messages.size(), 1u);
  EXPECT_EQ(m.messages[0].channel_id, 3);
}

TEST(Recorder, APostToAnUnknownChannelThrowsOutOfRange) {
  RecorderConfig config;
  config.path = (freshFolder() / "unknown.mcap").string();
  Recorder recorder(config, threeChannels());
  EXPECT_THROW(recorder.post(3, 0, "{}"), std::out_of_range);
}

}  // namespace
}  // namespace craneassist::record
