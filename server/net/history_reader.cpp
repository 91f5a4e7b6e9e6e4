#include "server/net/history_reader.hpp"

#include <exception>

#include <sys/resource.h>
#include <unistd.h>

#include "server/blackbox.hpp"
#include "server/log.hpp"

namespace craneassist::server::net {

HistoryReader::HistoryReader(BlackBox& box, double run_start_utc)
    : box_(box), run_start_utc_(run_start_utc), thread_([this] { run(); }) {}

HistoryReader::~HistoryReader() {
  {
    std::lock_guard lock(m_);
    stopping_ = true;
    waiting_.clear();
  }
  wake_.notify_all();
  thread_.join();
}

bool HistoryReader::submit(std::string id, double before_utc, int limit, Done done) {
  {
    std::lock_guard lock(m_);
    if (stopping_ || waiting_.size() >= kMaxWaiting) return false;
    waiting_.push_back(Request{std::move(id), before_utc, limit, std::move(done)});
  }
  wake_.notify_one();
  return true;
}

void HistoryReader::run() {
  // Below the network thread (nice 10): a flood of history requests costs only the
  // history's own time, never the acks' or the status's.
  ::setpriority(PRIO_PROCESS, static_cast<id_t>(::gettid()), 10);
  for (;;) {
    Request r;
    {
      std::unique_lock lock(m_);
      wake_.wait(lock, [&] { return stopping_ || !waiting_.empty(); });
      if (stopping_) return;
      r = std::move(waiting_.front());
      waiting_.pop_front();
    }
    protocol::EventHistory h;
    h.id = r.id;
    try {
      box_.flush();
      EventRows rows = readEventRows(box_.config().path, r.before_utc, r.limit);
      h.more = rows.more;
      h.error = std::move(rows.error);
      h.events.reserve(rows.rows.size());
      for (BlackBoxRow& row : rows.rows) {
        BlackBoxRecord& rec = row.record;
        protocol::HistoryEvent e;
        e.utc = rec.utc;
        e.time = rec.service_time;
        e.this_run = rec.utc >= run_start_utc_;
        e.code = std::move(rec.code);
        e.session = std::move(rec.session);
        if (rec.kind == "start") {
          e.kind = "service";
          e.text = "Service started: " + rec.text + ".";
        } else if (rec.kind == "shutdown") {
          e.kind = "service";
          e.text = "Service " + rec.text + ".";
        } else {
          e.kind = std::move(rec.kind);
          e.text = std::move(rec.text);
        }
        h.events.push_back(std::move(e));
      }
    } catch (const std::exception& e) {
      h.error = e.what();
      log::write(log::kWarning, "network", "history %s: %s", r.id.c_str(), e.what());
    }
    r.done(std::move(h));
  }
}

}  // namespace craneassist::server::net
