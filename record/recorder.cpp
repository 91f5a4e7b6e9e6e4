#include "record/recorder.hpp"

#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <ctime>
#include <deque>
#include <filesystem>
#include <iostream>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <thread>

namespace craneassist::record {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

constexpr double kMiB = 1024.0 * 1024.0;
constexpr std::size_t kStampLength = 16;  // YYYYmmddTHHMMSSZ

std::string utcStamp() {
  const std::time_t now = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm utc{};
  gmtime_r(&now, &utc);
  char text[kStampLength + 1];
  std::strftime(text, sizeof text, "%Y%m%dT%H%M%SZ", &utc);
  return text;
}

// The sort key of a recording's file name `<prefix>-<stamp>-<NNN>.mcap` (stamp, then NNN
// as a number), or nothing for any other name.
struct NameKey {
  std::string stamp;
  unsigned long number;
  auto operator<=>(const NameKey&) const = default;
};
std::optional<NameKey> recordingKey(const std::string& name, const std::string& prefix) {
  const std::string head = prefix + "-", tail = ".mcap";
  if (name.size() < head.size() + kStampLength + 2 + tail.size()) return std::nullopt;
  if (name.compare(0, head.size(), head) != 0 || name.compare(name.size() - tail.size(), tail.size(), tail) != 0) {
    return std::nullopt;
  }
  const std::string stamp = name.substr(head.size(), kStampLength);
  const std::string number = name.substr(head.size() + kStampLength + 1,
                                         name.size() - tail.size() - head.size() - kStampLength - 1);
  const auto digits = [](const std::string& s) {
    return !s.empty() && std::all_of(s.begin(), s.end(), [](char ch) { return ch >= '0' && ch <= '9'; });
  };
  if (name[head.size() + kStampLength] != '-' || stamp[8] != 'T' || stamp[15] != 'Z' ||
      !digits(stamp.substr(0, 8)) || !digits(stamp.substr(9, 6)) || !digits(number) || number.size() > 9) {
    return std::nullopt;
  }
  return NameKey{stamp, std::stoul(number)};
}

// Creates `folder` (and its parents) for the recording at `path`; throws naming both.
void createFolder(const std::string& path, const fs::path& folder) {
  if (folder.empty()) return;
  std::error_code ec;
  fs::create_directories(folder, ec);
  if (ec) {
    throw std::runtime_error("recorder '" + path + "': cannot create the folder '" + folder.string() + "': " + ec.message());
  }
}

}  // namespace

struct Recorder::Impl {
  struct Pending {
    std::size_t channel;
    std::uint64_t log_time_ns;
    std::string data;
  };

  const RecorderConfig c;
  const std::vector<ChannelSpec> channels;
  std::size_t queue_bytes_bound = 0;

  // The writer thread's own (and the constructor's, before the thread starts).
  std::unique_ptr<McapWriter> writer;
  std::vector<std::uint16_t> ids;  // ids[i]: the current file's id of channels[i]
  unsigned long file_number = 0;   // of the next file in folder mode
  std::uint64_t closed_bytes = 0;  // of the files no longer written
  Clock::time_point chunk_opened;  // when the open chunk got its first record
  Clock::time_point retry_at;      // folder mode, no writer after a failure: the next try
  bool failure_logged = false;
  RecorderStats own;  // `dropped` here: what the writer could not write

  mutable std::mutex m;
  std::condition_variable wake, done;
  // Under m. Serials: `posted` counts the accepted messages, `taken` those the writer took,
  // `settled` those in the file or lost; settled <= taken <= posted.
  std::deque<Pending> queue;
  std::size_t queued_bytes = 0;
  std::uint64_t posted = 0, taken = 0, settled = 0;
  std::uint64_t queue_dropped = 0;
  int flush_waiters = 0;
  bool stopping = false;
  RecorderStats published;  // the writer's `own`, as of its last batch
  std::thread thread;

  Impl(RecorderConfig config, std::vector<ChannelSpec> specs)
      : c(std::move(config)), channels(std::move(specs)) {
    validate();
    queue_bytes_bound = static_cast<std::size_t>(std::min(c.queue_mib * kMiB, 0x1p62));
    createFolder(c.path, c.folder ? fs::path(c.path) : fs::path(c.path).parent_path());
    openFile();
    own.bytes = writer->bytes();
    published = own;
    thread = std::thread([this] { run(); });
  }

  void validate() const {
    const auto bad = [](const std::string& what) { throw std::invalid_argument("recorder: " + what); };
    if (c.path.empty()) bad("path: must not be empty");
    if (c.folder && (c.prefix.empty() || c.prefix.find('/') != std::string::npos)) {
      bad("prefix: must be a non-empty file name part, not '" + c.prefix + "'");
    }
    if (!(c.max_file_mib > 0)) bad("max_file_mib: must be > 0");
    if (c.max_files < 0) bad("max_files: must be >= 0");
    if (c.queue_messages == 0) bad("queue_messages: must be >= 1");
    if (!(c.queue_mib > 0)) bad("queue_mib: must be > 0");
  }

  std::string nextFolderFile() {
    const std::string stamp = utcStamp();
    for (;; ++file_number) {
      char number[16];
      std::snprintf(number, sizeof number, "%03lu", file_number);
      const fs::path file = fs::path(c.path) / (c.prefix + "-" + stamp + "-" + number + ".mcap");
      std::error_code ec;
      if (!fs::exists(file, ec)) {
        ++file_number;
        return file.string();
      }
    }
  }

  // Throws (naming the file) when the file cannot be created or its header written.
  void openFile() {
    std::string file = c.path;
    if (c.folder) {
      createFolder(c.path, c.path);
      file = nextFolderFile();
    }
    auto next = std::make_unique<McapWriter>(file);
    ids.clear();
    for (const ChannelSpec& spec : channels) ids.push_back(next->addChannel(spec));
    writer = std::move(next);
    chunk_opened = Clock::now();
    ++own.files;
    own.current_file = file;
    if (c.folder && c.max_files > 0) pruneOldFiles();
  }

  // Deletes the oldest files of the prefix beyond max_files (never the current one).
  void pruneOldFiles() {
    std::vector<std::pair<NameKey, fs::path>> files;
    std::error_code ec;
    for (const fs::directory_entry& e : fs::directory_iterator(c.path, ec)) {
      if (const auto key = recordingKey(e.path().filename().string(), c.prefix)) files.emplace_back(*key, e.path());
    }
    if (ec) {
      fail("recorder: cannot list the folder '" + c.path + "': " + ec.message());
      return;
    }
    std::sort(files.begin(), files.end());
    const std::size_t keep = static_cast<std::size_t>(c.max_files);
    for (std::size_t i = 0; i + keep < files.size(); ++i) {
      if (files[i].second.string() == own.current_file) continue;
      if (!fs::remove(files[i].second, ec) && ec) fail("recorder: cannot delete '" + files[i].second.string() + "': " + ec.message());
    }
  }

  // A failed file operation: counted, logged once; a failed writer is given up.
  void fail(const std::string& what) {
    ++own.failures;
    if (!failure_logged) {
      std::cerr << what << " (recorder: further failures are counted, not logged)" << std::endl;
      failure_logged = true;
    }
  }
  void giveUpWriter(const std::string& what) {
    fail(what);
    if (writer) closed_bytes += writer->bytes();
    writer.reset();  // a failed writer only releases its file
    retry_at = Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(kRetryAfterS));
  }

  bool ensureWriter() {
    if (writer) return true;
    if (!c.folder || Clock::now() < retry_at) return false;
    try {
      openFile();
      return true;
    } catch (const std::exception& e) {
      giveUpWriter(e.what());
      return false;
    }
  }

  void closeFile() {
    if (!writer) return;
    try {
      writer->close();
      closed_bytes += writer->bytes();
      writer.reset();
    } catch (const std::exception& e) {
      giveUpWriter(e.what());
    }
  }

  void writeOne(const Pending& p) {
    if (writer && c.folder && static_cast<double>(writer->bytes() + writer->bufferedBytes()) >= c.max_file_mib * kMiB) {
      closeFile();
      try {
        openFile();
      } catch (const std::exception& e) {
        giveUpWriter(e.what());
      }
    }
    if (!ensureWriter()) {
      ++own.dropped;
      return;
    }
    try {
      const bool starts_chunk = writer->bufferedBytes() == 0;
      writer->write(ids[p.channel], p.log_time_ns, p.log_time_ns, p.data);
      if (starts_chunk) chunk_opened = Clock::now();
      ++own.messages;
    } catch (const std::exception& e) {
      ++own.dropped;
      giveUpWriter(e.what());
    }
  }

  void flushChunk() {
    if (!writer) return;
    try {
      writer->flushChunk();
    } catch (const std::exception& e) {
      giveUpWriter(e.what());
    }
  }

  Clock::time_point chunkDeadline() const {
    return chunk_opened + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(kChunkMaxAgeS));
  }

  void run() {
    // Below every thread of the process that matters more than a recording (nice > 0);
    // a failure leaves it where it was, which is only worse for the recording.
    if (c.nice > 0) ::setpriority(PRIO_PROCESS, static_cast<id_t>(::gettid()), c.nice);
    std::unique_lock lock(m);
    for (;;) {
      const auto ready = [&] { return !queue.empty() || stopping || (flush_waiters > 0 && settled < taken); };
      if (writer && writer->bufferedBytes() > 0) {
        wake.wait_until(lock, chunkDeadline(), ready);
      } else {
        wake.wait(lock, ready);
      }
      std::deque<Pending> batch;
      batch.swap(queue);
      queued_bytes = 0;
      taken += batch.size();
      const std::uint64_t batch_end = taken;
      const bool stop = stopping, flush_wanted = flush_waiters > 0;
      lock.unlock();

      for (const Pending& p : batch) writeOne(p);
      batch.clear();
      const bool aged = writer && writer->bufferedBytes() > 0 && Clock::now() >= chunkDeadline();
      const bool settle = stop || flush_wanted || aged;
      if (stop) {
        closeFile();
      } else if (settle) {
        flushChunk();
      }
      own.bytes = closed_bytes + (writer ? writer->bytes() : 0);

      lock.lock();
      published = own;
      if (settle) {
        settled = batch_end;
        done.notify_all();
      }
      if (stop && queue.empty()) return;
    }
  }
};

Recorder::Recorder(RecorderConfig config, std::vector<ChannelSpec> channels)
    : impl_(std::make_unique<Impl>(std::move(config), std::move(channels))) {}

Recorder::~Recorder() {
  {
    std::lock_guard lock(impl_->m);
    impl_->stopping = true;
  }
  impl_->wake.notify_one();
  impl_->thread.join();
}

bool Recorder::post(std::size_t channel_index, std::uint64_t log_time_ns, std::string data) {
  Impl& s = *impl_;
  if (channel_index >= s.channels.size()) {
    throw std::out_of_range("recorder: no channel " + std::to_string(channel_index) + " (it has " +
                            std::to_string(s.channels.size()) + ")");
  }
  std::lock_guard lock(s.m);
  if (s.stopping || s.queue.size() >= s.c.queue_messages || s.queued_bytes + data.size() > s.queue_bytes_bound) {
    ++s.queue_dropped;
    return false;
  }
  s.queued_bytes += data.size();
  s.queue.push_back({channel_index, log_time_ns, std::move(data)});
  ++s.posted;
  // The writer waits only on an empty queue; a notify for every message would be a
  // system call per message.
  if (s.queue.size() == 1) s.wake.notify_one();
  return true;
}

void Recorder::flush() {
  Impl& s = *impl_;
  std::unique_lock lock(s.m);
  const std::uint64_t target = s.posted;
  if (s.settled >= target) return;
  ++s.flush_waiters;
  s.wake.notify_one();
  s.done.wait(lock, [&] { return s.settled >= target; });
  --s.flush_waiters;
}

RecorderStats Recorder::stats() const {
  std::lock_guard lock(impl_->m);
  RecorderStats out = impl_->published;
  out.dropped += impl_->queue_dropped;
  return out;
}

const RecorderConfig& Recorder::config() const { return impl_->c; }

}  // namespace craneassist::record
