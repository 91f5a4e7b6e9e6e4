// The black box's event history for the sessions that ask (protocol `history`), read on a
// thread of its own: no SQLite read ever runs on the network thread, and a slow disk delays
// only the history, never an ack or a status.
//
// A request first waits until every record queued before it is committed (so the events of
// the moments before the session's welcome are there), then reads the newest events from
// before that welcome (readEventRows). At most kMaxWaiting requests wait at once; the hub
// answers more with `busy`, and lets one session have only one in flight. The thread runs
// at nice 10, below the network thread.
#pragma once

#include <condition_variable>
#include <cstddef>
#include <deque>
#include <functional>
#include <mutex>
#include <string>
#include <thread>

#include "protocol/messages.hpp"

namespace craneassist::server {
class BlackBox;
}

namespace craneassist::server::net {

class HistoryReader {
 public:
  static constexpr std::size_t kMaxWaiting = 4;
  // Runs on the reader thread with the answer (`error` says what could not be read).
  using Done = std::function<void(protocol::EventHistory)>;

  // `run_start_utc`: when this run of the service began; older rows are `this_run` false.
  HistoryReader(BlackBox& box, double run_start_utc);
  ~HistoryReader();  // drops what waits, finishes the read in progress
  HistoryReader(const HistoryReader&) = delete;
  HistoryReader& operator=(const HistoryReader&) = delete;

  // false (nothing queued) when kMaxWaiting requests wait already.
  bool submit(std::string id, double before_utc, int limit, Done done);

 private:
  struct Request {
    std::string id;
    double before_utc = 0;
    int limit = 0;
    Done done;
  };
  void run();

  BlackBox& box_;
  const double run_start_utc_;
  std::mutex m_;
  std::condition_variable wake_;
  std::deque<Request> waiting_;
  bool stopping_ = false;
  std::thread thread_;
};

}  // namespace craneassist::server::net
