// The black box: what the crane was told, by whom, what it answered, and why it stopped,
// kept in SQLite (WAL) so that it outlives the process. One writer thread owns the
// database; the network thread hands it records through a bounded queue and never waits
// on the disk; the control thread never touches it (its events reach the black box through
// the network thread, which receives them anyway).
//
// Records: the start (software version, the configuration's SHA-256), every command with
// its ack or refusal and the session that sent it, and every event of the control loop and
// the network (state, stop reasons and watchdogs, modes, plans, authority, connections).
// A command's ack is sent only once its record is committed (the network thread posts the
// ack from the commit's completion), so a command the client saw acknowledged is in the
// log even if the process is killed the next instant; if a commit takes longer than
// `ack_wait_s` the ack goes out anyway and the late ack is counted. Refusals (which change
// nothing) go out at once and are recorded behind them.
//
// Size: the database rotates to <path>.1 (then .2, ...) when it grows past max_mib / files;
// the oldest file beyond `files` is deleted. Commits use synchronous=NORMAL: a commit
// survives the process's death (SIGKILL, a crash); a power cut may lose the last ones.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

namespace craneassist::server {

struct BlackBoxConfig {
  std::string path;        // the database file; its folder is created
  double max_mib = 256;    // all files together
  int files = 4;           // the current one and the rotated ones
  double ack_wait_s = 0.2; // a command's ack waits at most this long for its record's commit
  // SCHED_FIFO priority of the writer (0: normal scheduling). The service puts it just above
  // the perception thread's: an ack waits for the writer, and a writer starved by a 30 ms
  // perception step put 20 ms into the ack's tail. It mostly sleeps (on its queue or in
  // the disk); the checkpointer, which fsyncs, stays at normal scheduling.
  int realtime_priority = 0;
};

struct BlackBoxRecord {
  double utc = 0;          // s since 1970 (wall clock)
  double service_time = 0; // s since the service started (the protocol's time)
  std::string kind;        // start | command | state | stop | mode | plan | authority | connection | refusal | ...
  std::string session;     // who sent it or caused it, may be empty
  std::string role;        // operator | viewer, for commands
  std::string command_id;  // for commands
  std::string code;        // refusal or stop code, may be empty
  std::string text;        // a sentence for a person, or the answer
  std::string detail;      // JSON: the command as received, the start's version and hash, ...
};

// One row as read back by `craneassist log`.
struct BlackBoxRow {
  std::int64_t id = 0;
  BlackBoxRecord record;
};

struct BlackBoxStats {
  std::uint64_t written = 0, dropped = 0, late_acks = 0, rotations = 0, failures = 0;
  double commit_ms_max = 0;                   // the writer's longest batch (insert + commit)
  std::uint64_t appends = 0;
  double append_us_total = 0, append_us_max = 0;  // what append() cost the recording thread
};

class BlackBox {
 public:
  // Opens (creates) the database and starts the writer; throws std::runtime_error naming
  // the path when it cannot.
  explicit BlackBox(BlackBoxConfig config);
  ~BlackBox();  // writes what is queued, then closes
  BlackBox(const BlackBox&) = delete;
  BlackBox& operator=(const BlackBox&) = delete;

  // Queues a record; `committed` (may be empty) runs on the writer thread once it is in the
  // database (or failed to be). Never blocks on the disk; past the queue's bound the record
  // is dropped and counted (the next committed record says how many).
  void append(BlackBoxRecord record, std::function<void()> committed = {});
  // Waits until everything queued so far is committed (tests, shutdown).
  void flush();
  BlackBoxStats stats() const;
  void countLateAck();
  const BlackBoxConfig& config() const { return config_; }

 private:
  struct Impl;
  BlackBoxConfig config_;
  std::unique_ptr<Impl> impl_;
};

// Reads the rows of every file of the black box at `path` (the rotated ones first),
// oldest first, with utc in [since, until] and, when `kind` is not empty, that kind.
// Opens read-only; throws std::runtime_error naming the file when it cannot.
std::vector<BlackBoxRow> readBlackBox(const std::string& path, double since, double until, const std::string& kind);

// What a client's event list shows, read back: the newest `limit` event rows (the control
// loop's and the network's events, the service's starts and stops; no commands) with utc
// before `before_utc`, from every file, oldest first. `more`: older ones were left out.
// A file that cannot be read is skipped and named in `error`; the others still count.
struct EventRows {
  std::vector<BlackBoxRow> rows;
  bool more = false;
  std::string error;
};
EventRows readEventRows(const std::string& path, double before_utc, int limit);

double utcNow();

}  // namespace craneassist::server
