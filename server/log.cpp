#include "server/log.hpp"

#include <array>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <stdexcept>
#include <thread>

namespace craneassist::server::log {

namespace {

constexpr std::size_t kRecordBytes = 480;
constexpr std::size_t kRingSize = 1024;

struct Record {
  Level level;
  char module[16];
  char text[kRecordBytes];
  double wall_s;  // seconds since the epoch, for the human format
};

struct Logger {
  std::atomic<int> level{static_cast<int>(Level::kInfo)};
  std::mutex mutex;  // guards the ring; producers only try-lock it
  std::condition_variable wake;
  std::array<Record, kRingSize> ring;
  std::size_t head = 0, size = 0;
  std::atomic<unsigned long> dropped{0};
  std::atomic<bool> running{false};
  std::thread writer;
  std::mutex start_mutex;
  const bool journal = std::getenv("JOURNAL_STREAM") != nullptr;
};

Logger& logger() {
  static Logger l;
  return l;
}

const char* levelName(Level l) {
  switch (l) {
    case Level::kDebug: return "debug";
    case Level::kInfo: return "info";
    case Level::kWarning: return "warning";
    case Level::kError: return "error";
  }
  return "info";
}

int syslogPriority(Level l) {
  switch (l) {
    case Level::kDebug: return 7;
    case Level::kInfo: return 6;
    case Level::kWarning: return 4;
    case Level::kError: return 3;
  }
  return 6;
}

double wallNow() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

void print(const Record& r) {
  Logger& l = logger();
  const unsigned long dropped = l.dropped.exchange(0);
  if (l.journal) {
    std::fprintf(stderr, "<%d>craneassist[%s] %s: %s\n", syslogPriority(r.level), r.module, levelName(r.level), r.text);
    if (dropped) std::fprintf(stderr, "<4>craneassist[log] warning: %lu records dropped\n", dropped);
  } else {
    const std::time_t secs = static_cast<std::time_t>(r.wall_s);
    std::tm tm{};
    gmtime_r(&secs, &tm);
    const int ms = static_cast<int>((r.wall_s - static_cast<double>(secs)) * 1000.0);
    std::fprintf(stderr, "%02d:%02d:%02d.%03d craneassist[%s] %s: %s\n", tm.tm_hour, tm.tm_min, tm.tm_sec, ms,
                 r.module, levelName(r.level), r.text);
    if (dropped) std::fprintf(stderr, "craneassist[log] warning: %lu log records dropped (ring busy or full)\n", dropped);
  }
}

void writerLoop() {
  Logger& l = logger();
  std::unique_lock lock(l.mutex);
  for (;;) {
    l.wake.wait_for(lock, std::chrono::milliseconds(50), [&] { return l.size > 0 || !l.running; });
    while (l.size > 0) {
      const Record r = l.ring[l.head];
      l.head = (l.head + 1) % kRingSize;
      --l.size;
      lock.unlock();
      print(r);
      lock.lock();
    }
    std::fflush(stderr);
    if (!l.running) return;
  }
}

}  // namespace

Level parseLevel(const std::string& name) {
  for (Level l : {Level::kDebug, Level::kInfo, Level::kWarning, Level::kError}) {
    if (name == levelName(l)) return l;
  }
  throw std::invalid_argument("'" + name + "' is not a log level (debug, info, warning, error)");
}

void setLevel(Level level) { logger().level = static_cast<int>(level); }

void startWriter() {
  Logger& l = logger();
  std::lock_guard start(l.start_mutex);
  if (l.running) return;
  l.running = true;
  l.writer = std::thread(writerLoop);
}

void stopWriter() {
  Logger& l = logger();
  std::lock_guard start(l.start_mutex);
  if (!l.running) return;
  {
    std::lock_guard lock(l.mutex);
    l.running = false;
  }
  l.wake.notify_all();
  l.writer.join();
}

void write(Level level, const char* module, const char* format, ...) {
  Logger& l = logger();
  if (static_cast<int>(level) < l.level.load(std::memory_order_relaxed)) return;
  Record r;
  r.level = level;
  std::snprintf(r.module, sizeof r.module, "%s", module);
  va_list args;
  va_start(args, format);
  std::vsnprintf(r.text, sizeof r.text, format, args);
  va_end(args);
  r.wall_s = wallNow();
  if (!l.running.load()) {
    static std::mutex sync;
    std::lock_guard lock(sync);
    print(r);
    return;
  }
  std::unique_lock lock(l.mutex, std::try_to_lock);
  if (!lock.owns_lock() || l.size == kRingSize) {
    l.dropped.fetch_add(1);
    return;
  }
  l.ring[(l.head + l.size) % kRingSize] = r;
  ++l.size;
  lock.unlock();
  l.wake.notify_one();
}

}  // namespace craneassist::server::log
