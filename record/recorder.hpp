// A recorder of timestamped messages into MCAP files, for any number of posting threads.
// One writer thread of its own owns the McapWriter; posters hand it messages through a
// bounded queue (a mutex around the queue only) and never wait on the disk. Past the
// queue's bounds a message is dropped and counted: a slow disk costs messages, never a
// poster's time.
//
// Files: in file mode `path` is the one .mcap file (no rotation). In folder mode `path` is
// a folder (created) of `<prefix>-<UTC YYYYmmddTHHMMSSZ>-<NNN>.mcap` files, names that sort
// oldest first; once the current file passes max_file_mib, the next message starts a new
// file, which carries every schema and channel again (each file is a complete, indexed MCAP
// on its own). With max_files > 0, the oldest files of that prefix beyond max_files are
// deleted whenever a file starts.
//
// Durability: the writer closes the open chunk once it is kChunkMaxAgeS old, so a crash
// loses at most about that much (plus the queue); the file is a valid indexed MCAP only
// once it is closed (rotation, destruction), but a stream reader reads a cut file up to its
// last chunk.
//
// Failures: a write that fails (disk full, a vanished folder) is counted in `failures`,
// logged to stderr once per Recorder, and never thrown into a poster. The failed file is
// left as written so far. In folder mode the writer starts a new file for the first message
// at least kRetryAfterS later; in file mode it starts none (that would truncate the
// recording). Messages meanwhile are dropped and counted.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "record/mcap_writer.hpp"

namespace craneassist::record {

struct RecorderConfig {
  std::string path;         // the .mcap file (file mode) or the folder (folder mode); its parents are created
  bool folder = false;
  std::string prefix = "craneassist";  // folder mode: the files' name prefix
  double max_file_mib = 256;           // folder mode: a new file starts past this size
  int max_files = 0;                   // folder mode: files of `prefix` kept (0: keep all)
  std::size_t queue_messages = 4096;   // messages waiting for the writer, at most
  double queue_mib = 64;               // their data, at most
  int nice = 0;                        // the writer thread's nice value (0: the process's; > 0: lower priority)
};

struct RecorderStats {
  std::uint64_t messages = 0;  // handed to the writer (in the file, or in its open chunk)
  std::uint64_t dropped = 0;   // refused by a full queue, or arrived while no file could be written
  std::uint64_t bytes = 0;     // written to the files, all of them together
  std::uint64_t files = 0;     // files started
  std::uint64_t failures = 0;  // failed file operations (create, write, close, delete)
  std::string current_file;    // the file being written (or the last one)
};

class Recorder {
 public:
  static constexpr double kChunkMaxAgeS = 1.0;  // an open chunk is written once this old
  static constexpr double kRetryAfterS = 1.0;   // folder mode: a new file at the earliest this long after a failure

  // Opens the first file with every channel (channel_index i is channels[i]) and starts the
  // writer; throws std::runtime_error naming the path when it cannot, and
  // std::invalid_argument naming the field of a config out of range.
  Recorder(RecorderConfig config, std::vector<ChannelSpec> channels);
  // Writes what is queued, closes the file (a complete indexed MCAP) and stops the writer.
  ~Recorder();
  Recorder(const Recorder&) = delete;
  Recorder& operator=(const Recorder&) = delete;

  // Queues one message (publish time = log time); false when it was dropped because the
  // queue is full. Never blocks on the disk. std::out_of_range for a channel_index that
  // is not one of the constructor's channels.
  bool post(std::size_t channel_index, std::uint64_t log_time_ns, std::string data);
  // Waits until every message posted before the call is in the file (its chunk written) or
  // was dropped.
  void flush();
  RecorderStats stats() const;
  const RecorderConfig& config() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace craneassist::record
