#include "server/blackbox.hpp"

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <stdexcept>

#include <sqlite3.h>

#include "server/log.hpp"
#include "server/realtime.hpp"

namespace craneassist::server {

namespace fs = std::filesystem;

namespace {

constexpr std::size_t kQueueBound = 20000;  // records waiting for the writer (about 10 MiB at worst)

const char* kSchema =
    "CREATE TABLE IF NOT EXISTS records ("
    " id INTEGER PRIMARY KEY,"
    " utc REAL NOT NULL,"
    " service_time REAL NOT NULL,"
    " kind TEXT NOT NULL,"
    " session TEXT NOT NULL,"
    " role TEXT NOT NULL,"
    " command_id TEXT NOT NULL,"
    " code TEXT NOT NULL,"
    " text TEXT NOT NULL,"
    " detail TEXT NOT NULL);"
    "CREATE INDEX IF NOT EXISTS records_utc ON records(utc);";

std::string rotated(const std::string& path, int i) { return i == 0 ? path : path + "." + std::to_string(i); }

void removeDatabase(const std::string& file) {
  std::error_code ec;
  for (const char* suffix : {"", "-wal", "-shm"}) fs::remove(file + suffix, ec);
}

struct Statement {
  sqlite3_stmt* s = nullptr;
  ~Statement() { sqlite3_finalize(s); }
};

}  // namespace

double utcNow() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

struct BlackBox::Impl {
  struct Pending {
    BlackBoxRecord record;
    std::function<void()> committed;
  };

  BlackBoxConfig c;
  sqlite3* db = nullptr;
  sqlite3_stmt* insert = nullptr;
  mutable std::mutex m;
  std::condition_variable wake, done;
  std::deque<Pending> queue;
  bool stopping = false;
  std::uint64_t queued = 0, committed = 0;  // serials
  std::uint64_t dropped_unreported = 0;
  BlackBoxStats stats;
  std::thread thread;
  std::thread checkpointer;
  std::condition_variable checkpoint_wake;

  explicit Impl(BlackBoxConfig config) : c(std::move(config)) { open(); }

  // Every second: the WAL's frames into the database (PASSIVE: never waits for the writer,
  // which carries on meanwhile), on a connection of its own. cp_m guards that connection:
  // a rotation closes it before it renames the files.
  std::mutex cp_m;
  sqlite3* cp_db = nullptr;
  std::mutex cp_wait_m;
  bool cp_stopping = false;  // under cp_wait_m
  void checkpoints() {
    // Its own mutex for the wait: the checkpointer never holds the queue's, which the
    // network thread takes for every record.
    std::unique_lock lock(cp_wait_m);
    while (!cp_stopping) {
      checkpoint_wake.wait_for(lock, std::chrono::seconds(1));
      if (cp_stopping) break;
      std::lock_guard cp(cp_m);
      if (cp_db == nullptr &&
          sqlite3_open_v2(c.path.c_str(), &cp_db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_NOMUTEX, nullptr) != SQLITE_OK) {
        sqlite3_close(cp_db);
        cp_db = nullptr;
      }
      if (cp_db) {
        sqlite3_busy_timeout(cp_db, 100);
        sqlite3_wal_checkpoint_v2(cp_db, nullptr, SQLITE_CHECKPOINT_PASSIVE, nullptr, nullptr);
      }
    }
    std::lock_guard cp(cp_m);
    sqlite3_close(cp_db);
    cp_db = nullptr;
  }

  void fail(const std::string& what) {
    const std::string message = "black box '" + c.path + "': " + what + (db ? std::string(": ") + sqlite3_errmsg(db) : "");
    throw std::runtime_error(message);
  }
  void exec(const char* sql) {
    char* error = nullptr;
    if (sqlite3_exec(db, sql, nullptr, nullptr, &error) != SQLITE_OK) {
      const std::string e = error ? error : "?";
      sqlite3_free(error);
      fail(std::string(sql).substr(0, 40) + ": " + e);
    }
  }

  void open() {
    const fs::path parent = fs::path(c.path).parent_path();
    std::error_code ec;
    if (!parent.empty()) fs::create_directories(parent, ec);
    if (ec) fail("cannot create its folder: " + ec.message());
    if (sqlite3_open_v2(c.path.c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX, nullptr) !=
        SQLITE_OK) {
      fail("cannot open");
    }
    sqlite3_busy_timeout(db, 2000);
    exec("PRAGMA journal_mode=WAL");
    exec("PRAGMA synchronous=NORMAL");
    // Checkpoints (the only fsync of WAL + NORMAL) run on the checkpointer's own connection
    // and thread, never inside a commit that an ack waits for.
    exec("PRAGMA wal_autocheckpoint=0");
    exec(kSchema);
    if (sqlite3_prepare_v2(db,
                           "INSERT INTO records(utc, service_time, kind, session, role, command_id, code, text, detail)"
                           " VALUES(?,?,?,?,?,?,?,?,?)",
                           -1, &insert, nullptr) != SQLITE_OK) {
      fail("cannot prepare the insert");
    }
  }
  void close() {
    sqlite3_finalize(insert);
    insert = nullptr;
    if (db) {
      sqlite3_exec(db, "PRAGMA wal_checkpoint(TRUNCATE)", nullptr, nullptr, nullptr);
      sqlite3_close(db);
    }
    db = nullptr;
  }

  std::int64_t bytes() {
    Statement st;
    std::int64_t pages = 0, size = 0;
    if (sqlite3_prepare_v2(db, "PRAGMA page_count", -1, &st.s, nullptr) == SQLITE_OK && sqlite3_step(st.s) == SQLITE_ROW) {
      pages = sqlite3_column_int64(st.s, 0);
    }
    Statement sz;
    if (sqlite3_prepare_v2(db, "PRAGMA page_size", -1, &sz.s, nullptr) == SQLITE_OK && sqlite3_step(sz.s) == SQLITE_ROW) {
      size = sqlite3_column_int64(sz.s, 0);
    }
    return pages * size;
  }

  void rotate() {
    // The checkpointer lets go of the file before it is renamed (it opens the new one).
    std::lock_guard cp(cp_m);
    sqlite3_close(cp_db);
    cp_db = nullptr;
    close();
    removeDatabase(rotated(c.path, c.files - 1));
    for (int i = c.files - 2; i >= 0; --i) {
      std::error_code ec;
      if (fs::exists(rotated(c.path, i))) fs::rename(rotated(c.path, i), rotated(c.path, i + 1), ec);
      if (ec) log::write(log::kError, "blackbox", "rotating %s: %s", rotated(c.path, i).c_str(), ec.message().c_str());
    }
    open();
    ++stats.rotations;
  }

  bool write(const BlackBoxRecord& r) {
    sqlite3_reset(insert);
    sqlite3_bind_double(insert, 1, r.utc);
    sqlite3_bind_double(insert, 2, r.service_time);
    const std::string* texts[] = {&r.kind, &r.session, &r.role, &r.command_id, &r.code, &r.text, &r.detail};
    for (int i = 0; i < 7; ++i) sqlite3_bind_text(insert, 3 + i, texts[i]->c_str(), static_cast<int>(texts[i]->size()), SQLITE_STATIC);
    return sqlite3_step(insert) == SQLITE_DONE;
  }

  void run() {
    std::unique_lock lock(m);
    for (;;) {
      wake.wait(lock, [&] { return stopping || !queue.empty(); });
      if (queue.empty() && stopping) return;
      std::deque<Pending> batch;
      batch.swap(queue);
      const std::uint64_t up_to = queued;
      const std::uint64_t dropped = dropped_unreported;
      dropped_unreported = 0;
      lock.unlock();
      const auto t0 = std::chrono::steady_clock::now();
      std::uint64_t ok = 0, failed = 0;
      if (db && sqlite3_exec(db, "BEGIN", nullptr, nullptr, nullptr) == SQLITE_OK) {
        if (dropped > 0) {
          BlackBoxRecord note;
          note.utc = utcNow();
          note.kind = "dropped";
          note.text = std::to_string(dropped) + " records were dropped: the writer fell behind by more than " +
                      std::to_string(kQueueBound);
          write(note);
        }
        for (const Pending& p : batch) (write(p.record) ? ok : failed)++;
        if (sqlite3_exec(db, "COMMIT", nullptr, nullptr, nullptr) != SQLITE_OK) {
          failed += ok;
          ok = 0;
          sqlite3_exec(db, "ROLLBACK", nullptr, nullptr, nullptr);
        }
      } else {
        failed = batch.size();
      }
      const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      if (failed > 0) log::write(log::kError, "blackbox", "%llu records not written: %s", static_cast<unsigned long long>(failed),
                                 db ? sqlite3_errmsg(db) : "no database");
      for (const Pending& p : batch) {
        if (p.committed) p.committed();
      }
      if (db && c.max_mib > 0 && bytes() > static_cast<std::int64_t>(c.max_mib * 1024 * 1024 / c.files)) {
        try {
          rotate();
        } catch (const std::exception& e) {
          log::write(log::kError, "blackbox", "rotation failed: %s", e.what());
          db = nullptr;
        }
      }
      lock.lock();
      stats.written += ok;
      stats.failures += failed;
      stats.commit_ms_max = std::max(stats.commit_ms_max, ms);
      committed = up_to;
      done.notify_all();
    }
  }
};

BlackBox::BlackBox(BlackBoxConfig config) : config_(std::move(config)) {
  if (config_.files < 1) config_.files = 1;
  impl_ = std::make_unique<Impl>(config_);
  impl_->thread = std::thread([this] { impl_->run(); });
  if (config_.realtime_priority > 0) setRealtimePriority(impl_->thread, config_.realtime_priority, "blackbox");
  impl_->checkpointer = std::thread([this] { impl_->checkpoints(); });
}

BlackBox::~BlackBox() {
  {
    std::lock_guard lock(impl_->m);
    impl_->stopping = true;
  }
  impl_->wake.notify_all();
  {
    std::lock_guard lock(impl_->cp_wait_m);
    impl_->cp_stopping = true;
  }
  impl_->checkpoint_wake.notify_all();
  if (impl_->thread.joinable()) impl_->thread.join();
  if (impl_->checkpointer.joinable()) impl_->checkpointer.join();
  impl_->close();
}

void BlackBox::append(BlackBoxRecord record, std::function<void()> committed) {
  const auto t0 = std::chrono::steady_clock::now();
  std::lock_guard lock(impl_->m);
  if (impl_->queue.size() >= kQueueBound) {
    ++impl_->dropped_unreported;
    ++impl_->stats.dropped;
    return;  // `committed` never runs: the caller's fallback (the ack's deadline) decides
  }
  impl_->queue.push_back({std::move(record), std::move(committed)});
  ++impl_->queued;
  impl_->wake.notify_one();
  const double us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
  BlackBoxStats& s = impl_->stats;
  ++s.appends;
  s.append_us_total += us;
  s.append_us_max = std::max(s.append_us_max, us);
}

void BlackBox::flush() {
  std::unique_lock lock(impl_->m);
  const std::uint64_t target = impl_->queued;
  impl_->done.wait(lock, [&] { return impl_->committed >= target; });
}

BlackBoxStats BlackBox::stats() const {
  std::lock_guard lock(impl_->m);
  return impl_->stats;
}

void BlackBox::countLateAck() {
  std::lock_guard lock(impl_->m);
  ++impl_->stats.late_acks;
}

namespace {

// Every file of the black box at `path`, the oldest (highest suffix) first.
std::vector<std::string> blackBoxFiles(const std::string& path) {
  std::vector<std::string> files;
  int last = 0;
  for (int i = 1; i < 1000 && fs::exists(rotated(path, i)); ++i) last = i;
  for (int i = last; i >= 1; --i) files.push_back(rotated(path, i));
  if (fs::exists(path)) files.push_back(path);
  return files;
}

// Runs `sql` (its columns: kRowColumns) on one file, opened read-only beside the writer
// (WAL), and appends its rows. `bind` binds the statement's parameters. Throws naming the file.
constexpr const char* kRowColumns = "id, utc, service_time, kind, session, role, command_id, code, text, detail";
void queryFile(const std::string& file, const std::string& sql, const std::function<void(sqlite3_stmt*)>& bind,
               std::vector<BlackBoxRow>& rows) {
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(file.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
    const std::string e = db ? sqlite3_errmsg(db) : "?";
    sqlite3_close(db);
    throw std::runtime_error("'" + file + "': cannot open: " + e);
  }
  sqlite3_busy_timeout(db, 2000);
  Statement st;
  if (sqlite3_prepare_v2(db, sql.c_str(), -1, &st.s, nullptr) != SQLITE_OK) {
    const std::string e = sqlite3_errmsg(db);
    sqlite3_close(db);
    throw std::runtime_error("'" + file + "': not a black box: " + e);
  }
  bind(st.s);
  const auto text = [&](int col) {
    const unsigned char* t = sqlite3_column_text(st.s, col);
    return t ? std::string(reinterpret_cast<const char*>(t), static_cast<std::size_t>(sqlite3_column_bytes(st.s, col)))
             : std::string();
  };
  int rc;
  while ((rc = sqlite3_step(st.s)) == SQLITE_ROW) {
    BlackBoxRow row;
    row.id = sqlite3_column_int64(st.s, 0);
    row.record.utc = sqlite3_column_double(st.s, 1);
    row.record.service_time = sqlite3_column_double(st.s, 2);
    row.record.kind = text(3);
    row.record.session = text(4);
    row.record.role = text(5);
    row.record.command_id = text(6);
    row.record.code = text(7);
    row.record.text = text(8);
    row.record.detail = text(9);
    rows.push_back(std::move(row));
  }
  const std::string e = rc == SQLITE_DONE ? "" : sqlite3_errmsg(db);
  sqlite3_finalize(st.s);
  st.s = nullptr;
  sqlite3_close(db);
  if (!e.empty()) throw std::runtime_error("'" + file + "': " + e);
}

}  // namespace

std::vector<BlackBoxRow> readBlackBox(const std::string& path, double since, double until, const std::string& kind) {
  const std::vector<std::string> files = blackBoxFiles(path);
  if (files.empty()) throw std::runtime_error("no black box at '" + path + "'");
  const std::string sql = std::string("SELECT ").append(kRowColumns).append(" FROM records WHERE utc >= ? AND utc <= ?")
                              .append(kind.empty() ? "" : " AND kind = ?")
                              .append(" ORDER BY id");
  std::vector<BlackBoxRow> rows;
  for (const std::string& file : files) {
    queryFile(file, sql, [&](sqlite3_stmt* st) {
      sqlite3_bind_double(st, 1, since);
      sqlite3_bind_double(st, 2, until);
      if (!kind.empty()) sqlite3_bind_text(st, 3, kind.c_str(), static_cast<int>(kind.size()), SQLITE_TRANSIENT);
    }, rows);
  }
  return rows;
}

EventRows readEventRows(const std::string& path, double before_utc, int limit) {
  EventRows out;
  std::vector<std::string> files = blackBoxFiles(path);
  std::reverse(files.begin(), files.end());  // the newest file first
  // Events as the clients' lists show them: the control loop's and the network's, with the
  // service's starts and stops; not the commands (rows with a command id) nor the
  // black box's own bookkeeping (refusal summaries).
  const std::string sql = std::string("SELECT ").append(kRowColumns).append(
      " FROM records WHERE utc < ? AND command_id = '' AND kind IN"
      " ('state','stop','mode','command','refusal','authority','connection','plan','summary','start','shutdown')"
      " ORDER BY id DESC LIMIT ?");
  std::vector<BlackBoxRow> newest_first;
  for (const std::string& file : files) {
    const int wanted = limit + 1 - static_cast<int>(newest_first.size());  // one more: are there older ones?
    if (wanted <= 0) break;
    try {
      queryFile(file, sql, [&](sqlite3_stmt* st) {
        sqlite3_bind_double(st, 1, before_utc);
        sqlite3_bind_int(st, 2, wanted);
      }, newest_first);
    } catch (const std::exception& e) {
      // A file rotated away while it was read, or damaged: what the others hold still counts.
      if (out.error.empty()) out.error = e.what();
    }
  }
  if (static_cast<int>(newest_first.size()) > limit) {
    out.more = true;
    newest_first.resize(static_cast<std::size_t>(limit));
  }
  out.rows.assign(std::make_move_iterator(newest_first.rbegin()), std::make_move_iterator(newest_first.rend()));
  return out;
}

}  // namespace craneassist::server
