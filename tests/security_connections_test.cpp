// The security suite, connections: static files, what held (connect/reset cycles, viewers
// that never read), resource limits, connections without hello and the operator's slot,
// wrong tokens (tests/security_test_support.hpp).
#include <gtest/gtest.h>

#include "server/bench/harness.hpp"
#include "tests/security_test_support.hpp"

namespace craneassist::tests {
namespace {

// ---- 1. static files ------------------------------------------------------------------------

TEST_F(Security, HttpServesOnlyFilesUnderTheWebRootAndNeverTheConfiguration) {
  // The hole: "GET //etc/passwd" answered 200 with the file, and so did the server's
  // configuration with its tokens. Every request outside the root is now 404.
  namespace fs = std::filesystem;
  const fs::path root = fs::temp_directory_path() / ("craneassist_sec_web_" + std::to_string(::getpid()));
  fs::remove_all(root);
  fs::create_directories(root / "assets");
  std::ofstream(root / "index.html") << "<html>cab</html>";
  std::ofstream(root / "dashboard.html") << "<html>dash</html>";
  std::ofstream(root / "assets" / "app.js") << "1";
  std::ofstream(root / ".env") << "SECRET=1";
  fs::create_symlink("/etc/passwd", root / "passwd.js");
  start([&](ServerConfig& c) { c.web_root = root.string(); });

  const std::string config_file = kRoot + "/deploy/config/server.json";
  const std::string token = server::firstPlainToken(config_.operator_tokens);
  const std::vector<std::string> attacks = {
      "//etc/passwd", "//" + config_file.substr(1), "/" + config_file, "/../deploy/config/server.json",
      "/%2e%2e/%2e%2e/deploy/config/server.json", "/%252e%252e/etc/passwd", "/..%5c..%5cetc%5cpasswd",
      "/assets/../../etc/passwd", "/.env", "/passwd.js", "/index.html%00", "/assets/", "/etc/passwd"};
  for (const std::string& target : attacks) {
    const HttpAnswer a = httpRequest(port(), "GET " + target + " HTTP/1.1");
    EXPECT_EQ(a.status, 404) << target;
    EXPECT_EQ(a.body.find("root:"), std::string::npos) << target;
    EXPECT_EQ(a.body.find(token), std::string::npos) << target << " leaked the operator token";
  }
  for (const char* page : {"/", "/dashboard", "/assets/app.js"}) {
    const HttpAnswer a = httpRequest(port(), std::string("GET ") + page + " HTTP/1.1");
    EXPECT_EQ(a.status, 200) << page;
    EXPECT_NE(a.head.find("X-Content-Type-Options: nosniff"), std::string::npos) << page;
  }
  fs::remove_all(root);
}

// ---- what held, and must keep holding --------------------------------------------------------

std::size_t openDescriptors() {
  std::size_t n = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator("/proc/self/fd")) ++n;
  return n;
}

double rssMiB() { return craneassist::bench::residentMiB(); }

void resetClose(int fd) {
  linger l{1, 0};  // close with RST, as a crashing or hostile client does
  ::setsockopt(fd, SOL_SOCKET, SO_LINGER, &l, sizeof l);
  ::close(fd);
}

TEST_F(Security, ThousandsOfConnectResetCyclesLeaveNoDescriptorOrMemoryBehind) {
  // Held before the fixes (12k cycles, no growth); must keep holding with admission's
  // bookkeeping: every kind of connection, reset at every stage.
  start();
  const auto settle = [&] {
    for (int i = 0; i < 40; ++i) {
      const server::NetworkStats n = service_->network();
      if (n.http_connections == 0 && n.pending_hello == 0 && n.viewers == 0) return;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  };
  // Warm-up: the service's own growth (the first scans' map, the simulation) and the
  // allocations that stay (buffers) happen before the baseline.
  std::this_thread::sleep_for(std::chrono::seconds(3));
  for (int i = 0; i < 500; ++i) {
    RawWs ws(sourceAddress(12, i % 50), port());
    resetClose(ws.fd);
    ws.fd = -1;
  }
  settle();
  const std::size_t fds0 = openDescriptors();
  const double rss0 = rssMiB();
  const std::string hello = json({{"type", "hello"}, {"role", "viewer"}, {"token", server::firstPlainToken(config_.viewer_tokens)}}).dump();
  for (int i = 0; i < 6000; ++i) {
    const std::string source = sourceAddress(13, i % 100);
    switch (i % 3) {
      case 0: {  // TCP only
        const int fd = connectFrom(source, port());
        if (fd >= 0) resetClose(fd);
        break;
      }
      case 1: {  // upgraded, no hello
        RawWs ws(source, port());
        resetClose(ws.fd);
        ws.fd = -1;
        break;
      }
      default: {  // a viewer, reset right after its hello
        RawWs ws(source, port());
        ws.send(hello);
        resetClose(ws.fd);
        ws.fd = -1;
        break;
      }
    }
  }
  settle();
  const server::NetworkStats n = service_->network();
  std::cout << "[ info ] 6000 connect/reset cycles: descriptors " << fds0 << " -> " << openDescriptors() << ", VmRSS "
            << rss0 << " -> " << rssMiB() << " MiB\n";
  EXPECT_EQ(n.http_connections + n.pending_hello + n.viewers + n.operators, 0u);
  EXPECT_LE(openDescriptors(), fds0 + 2);
  // The bound is the noise of the service's own 12.8 MB snapshots in flight (two to three
  // live at a time); a leak of 10 KB a connection would be 60 MB.
  EXPECT_LT(rssMiB() - rss0, 40.0);
  EXPECT_EQ(operatorLogins(1, 0.0), 1);
}

TEST_F(Security, AHundredViewersThatNeverReadAreClosedAndTheOperatorIsNot) {
  // Held before (closed at about 34 s); now a stalled write closes them (write_stall_s).
  start();
  auto op = join("operator");
  ASSERT_TRUE(op);
  const double hz = config_.max_stream_hz;
  const std::string subscribe =
      msg::subscribe("all", {{"status", {{"rate_hz", hz}}}, {"horizon", {{"rate_hz", hz}}},
                             {"map", {{"rate_hz", hz}, {"radius", 12}}}, {"edf_slice", {{"rate_hz", hz}, {"z", 1.0}}}})
          .dump();
  const std::string hello = json({{"type", "hello"}, {"role", "viewer"}, {"token", server::firstPlainToken(config_.viewer_tokens)}}).dump();
  std::vector<std::unique_ptr<RawWs>> silent;
  for (int i = 0; i < 100; ++i) {
    auto ws = std::make_unique<RawWs>(sourceAddress(14, i), port());
    int small = 4096;
    ::setsockopt(ws->fd, SOL_SOCKET, SO_RCVBUF, &small, sizeof small);
    ws->send(hello);
    ws->send(subscribe);
    silent.push_back(std::move(ws));
  }
  const auto t0 = Clock::now();
  double closed_after = -1;
  while (secondsSince(t0) < 40) {
    op->pump(0.5);
    if (service_->network().closed_slow >= 100) {
      closed_after = secondsSince(t0);
      break;
    }
  }
  std::cout << "[ info ] 100 viewers that never read: all closed after " << closed_after << " s\n";
  EXPECT_GE(closed_after, 0.0) << service_->network().closed_slow << " of 100 closed in 40 s";
  EXPECT_FALSE(op->closed().has_value());
  EXPECT_TRUE(op->next("status", 1.0).has_value());
}

// ---- 2. resource limits -------------------------------------------------------------------

TEST_F(Security, ElevenHundredIdleHttpConnectionsNeverLockTheOperatorOut) {
  // Before: 1100 idle connections exhausted the 1024 descriptors and 7 of 7 operator
  // logins failed. Now HTTP connections are capped per address (16) and in all (128,
  // the oldest closed for a newcomer): the operator gets in every time.
  start();
  std::vector<int> idle;
  for (int a = 0; a < 69 && idle.size() < 1100; ++a) {
    for (int k = 0; k < 16 && idle.size() < 1100; ++k) {
      const int fd = connectFrom(sourceAddress(2, a), port());
      if (fd >= 0) idle.push_back(fd);
    }
  }
  ASSERT_GE(idle.size(), 1100u) << "the test could not open its connections";
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // accepted from the backlog
  EXPECT_EQ(operatorLogins(7, 0.0), 7);
  const server::NetworkStats stats = service_->network();
  EXPECT_LE(stats.http_connections, config_.max_http_connections);
  EXPECT_GT(stats.evicted + stats.refused, 0u);
  // A 17th connection from one address is closed at once (address 67's 16 are among the
  // newest, which the evictions kept).
  const int extra = connectFrom(sourceAddress(2, 67), port());
  ASSERT_GE(extra, 0);
  bool closed = false;
  readUntilClosed(extra, 2.0, &closed);
  EXPECT_TRUE(closed) << "the address's 17th HTTP connection was kept";
  ::close(extra);
  for (const int fd : idle) ::close(fd);
}

TEST_F(Security, AnIdleHttpConnectionIsClosedAfterTheRequestTimeout) {
  // Before: one request every 29 s kept a connection for ever. Now a connection must
  // bring a request within http_request_timeout_s (lowered to 1 s here from 10).
  start([](ServerConfig& c) { c.http_request_timeout_s = 1.0; });
  const int fd = connectFrom("127.0.0.1", port());
  ASSERT_GE(fd, 0);
  const auto t0 = Clock::now();
  bool closed = false;
  readUntilClosed(fd, 4.0, &closed);
  EXPECT_TRUE(closed);
  EXPECT_LT(secondsSince(t0), 2.0);
  ::close(fd);
}

TEST(SecurityProcess, AcceptBacksOffWhenDescriptorsRunOutLogsOnceAndRecovers) {
  // Before: accept() failing with EMFILE was retried at once: 5.3 M log lines in 15 s and
  // 1.45 cores. The service now runs with only 96 descriptors (soft and hard), is flooded
  // past them, and must stay quiet and cheap, then accept again once they are free.
  raiseOwnDescriptorLimit();
  int err_pipe[2];
  ASSERT_EQ(::pipe2(err_pipe, O_CLOEXEC), 0);
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    ::dup2(err_pipe[1], 2);
    rlimit rl{96, 96};
    ::setrlimit(RLIMIT_NOFILE, &rl);
    const std::string config = kRoot + "/deploy/config/server.json";
    const std::string scene = kRoot + "/deploy/scenes/yard_open.json";
    ::execl(CRANEASSIST_BINARY, CRANEASSIST_BINARY, "serve", "--config", config.c_str(), "--sim", "--scene",
            scene.c_str(), "--port", "0", "--log-level", "info", static_cast<char*>(nullptr));
    ::_exit(127);
  }
  ::close(err_pipe[1]);
  std::string log;
  int port = 0;
  const auto t0 = Clock::now();
  char buf[4096];
  while (port == 0 && secondsSince(t0) < 20) {
    pollfd p{err_pipe[0], POLLIN, 0};
    if (::poll(&p, 1, 100) <= 0) continue;
    const ssize_t n = ::read(err_pipe[0], buf, sizeof buf);
    if (n <= 0) break;
    log.append(buf, static_cast<std::size_t>(n));
    if (const auto at = log.find("listening on 127.0.0.1:"); at != std::string::npos) {
      port = std::atoi(log.c_str() + at + std::strlen("listening on 127.0.0.1:"));
    }
  }
  ASSERT_GT(port, 0) << "the service did not start:\n" << log;
  const auto drain = [&](double seconds) {
    const auto start = Clock::now();
    while (secondsSince(start) < seconds) {
      pollfd p{err_pipe[0], POLLIN, 0};
      if (::poll(&p, 1, 50) <= 0) continue;
      const ssize_t n = ::read(err_pipe[0], buf, sizeof buf);
      if (n <= 0) break;
      log.append(buf, static_cast<std::size_t>(n));
    }
  };
  // The service's own work (control loop, simulated LiDAR, mapping) is the baseline.
  drain(1.0);
  const double base0 = processCpuSeconds(pid);
  drain(3.0);
  const double baseline = processCpuSeconds(pid) - base0;
  const std::size_t log_before = log.size();

  std::vector<int> idle;
  for (int a = 0; a < 12; ++a) {
    for (int k = 0; k < 15; ++k) {
      const int fd = connectFrom(sourceAddress(4, a), port);
      if (fd >= 0) idle.push_back(fd);
    }
  }
  const double cpu0 = processCpuSeconds(pid);
  drain(3.0);
  const double cpu = processCpuSeconds(pid) - cpu0;
  const std::string flood_log = log.substr(log_before);
  std::size_t accept_lines = 0;
  for (std::size_t at = flood_log.find("accept:"); at != std::string::npos; at = flood_log.find("accept:", at + 1)) {
    ++accept_lines;
  }
  std::cout << "[ info ] descriptors exhausted: " << accept_lines << " accept line(s), " << flood_log.size()
            << " bytes of log, CPU " << cpu << " s in 3 s (" << baseline << " s without the flood)\n";
  EXPECT_GE(accept_lines, 1u) << "the flood never ran the service out of descriptors:\n" << flood_log;
  EXPECT_LE(accept_lines, 2u) << flood_log.substr(0, 2000);
  EXPECT_LT(flood_log.size(), 4000u) << "the log grew by " << flood_log.size() << " bytes in 3 s";
  EXPECT_LT(cpu - baseline, 0.6) << "the service used " << cpu << " s of CPU in 3 s of the flood, " << baseline
                                  << " s without it";

  for (const int fd : idle) ::close(fd);
  // The descriptors come free as the service sees the connections end; then it accepts
  // again (within its backoff of at most 1 s).
  bool welcomed = false;
  const auto t1 = Clock::now();
  while (!welcomed && secondsSince(t1) < 5.0) {
    WsTestClient c;
    ConnectOptions o;
    o.timeout_s = 1.0;
    if (c.connect(kHost, port, o).ok) {
      c.send(msg::hello("operator", "cab-operator-token-change-me"));
      welcomed = c.next("welcome", 1.0).has_value();
    }
  }
  EXPECT_TRUE(welcomed) << "no operator login within 5 s after the flood ended";
  drain(0.5);
  EXPECT_NE(log.find("accepted again"), std::string::npos) << log.substr(log_before, 3000);
  ::kill(pid, SIGTERM);
  int status = 0;
  ::waitpid(pid, &status, 0);
  ::close(err_pipe[0]);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "exit status " << status;
}

// ---- 3. connections that have not said hello, and the operator's slot ---------------------

TEST_F(Security, TokenlessUpgradeFloodFromManyAddressesNeverRefusesTheOperator) {
  // Before: about 64 tokenless upgrades a second filled the 256 session slots and 36 of
  // 40 operator logins were refused. Now pending connections have their own cap (128, the
  // oldest closed for a newcomer) and a per-address share (8): 40 addresses holding up to
  // 8 each press against the cap the whole time.
  start();
  std::atomic<bool> stop{false};
  std::atomic<int> upgrades{0};
  std::thread flood([&] {
    std::vector<std::unique_ptr<RawWs>> held;
    int k = 0;
    while (!stop) {
      auto ws = std::make_unique<RawWs>(sourceAddress(3, k % 40), port());
      if (ws->fd >= 0) ++upgrades;
      held.push_back(std::move(ws));
      if (held.size() > 400) held.erase(held.begin());
      ++k;
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
  });
  const auto t0 = Clock::now();
  const int welcomed = operatorLogins(40, 0.1);
  const double elapsed = secondsSince(t0);
  stop = true;
  flood.join();
  EXPECT_EQ(welcomed, 40);
  EXPECT_GT(upgrades.load() / std::max(elapsed, 0.1), 64.0) << "the flood was too slow to prove anything";
  const server::NetworkStats stats = service_->network();
  EXPECT_LE(stats.pending_hello, config_.max_pending_hello);
  EXPECT_GT(stats.evicted, 0u) << "the flood never reached the pending cap";
}

TEST_F(Security, ViewersCanNeverTakeTheSlotsKeptForOperators) {
  // Before: 300 viewers took all 256 slots and the operator got 503 three times out of
  // three. max_sessions is lowered to 40 here (2 kept for operators) to keep the test short.
  start([](ServerConfig& c) {
    c.max_sessions = 40;
    c.operator_reserved_sessions = 2;
  });
  std::vector<std::unique_ptr<WsTestClient>> viewers;
  int refused_full = 0;
  for (int i = 0; i < 50; ++i) {
    auto v = std::make_unique<WsTestClient>();
    ConnectOptions o;
    o.source = sourceAddress(5, i % 10);
    if (!v->connect(kHost, port(), o).ok) continue;
    v->send(msg::hello("viewer", server::firstPlainToken(config_.viewer_tokens)));
    if (v->next("welcome", 2.0)) {
      viewers.push_back(std::move(v));
    } else if (v->nextRefusal("server_full", 0.5)) {
      ++refused_full;
    }
  }
  EXPECT_EQ(viewers.size(), 38u);
  EXPECT_EQ(refused_full, 12);
  EXPECT_EQ(operatorLogins(3, 0.0), 3);
}

TEST_F(Security, OneAddressHoldsAtMostItsShareOfConnectionsWithoutHello) {
  start();
  std::vector<std::unique_ptr<RawWs>> held;
  int upgraded = 0, refused = 0;
  for (int i = 0; i < 12; ++i) {
    held.push_back(std::make_unique<RawWs>(sourceAddress(6, 0), port()));
    if (held.back()->upgraded) ++upgraded;
    if (held.back()->status == 503) ++refused;
  }
  EXPECT_EQ(upgraded, static_cast<int>(config_.max_pending_per_address));
  EXPECT_EQ(refused, 12 - static_cast<int>(config_.max_pending_per_address));
  RawWs other(sourceAddress(6, 1), port());
  EXPECT_TRUE(other.upgraded) << "another address is not affected";
}

// ---- 4. wrong tokens ----------------------------------------------------------------------------

TEST_F(Security, WrongTokenGuessesAreSlowedPerAddressAndTheRightTokenIsNot) {
  // Before: 3600-4500 wrong-token hellos a second, 180 bytes of log each. Now a failure's
  // answer waits 0.25 s, doubling per failure from that address (up to 8 s), in the
  // connection's pending slot (8 per address): one address gets a handful of answers in 5 s.
  start();
  // The log goes to stderr: catch it in a file for the count of wrong-token lines.
  const std::string log_file = ::testing::TempDir() + "/craneassist_sec_log_" + std::to_string(::getpid());
  std::fflush(stderr);
  const int saved_stderr = ::dup(2);
  const int log_fd = ::open(log_file.c_str(), O_CREAT | O_TRUNC | O_WRONLY | O_CLOEXEC, 0600);
  ::dup2(log_fd, 2);

  std::atomic<bool> stop{false};
  std::vector<int> answered(2, 0), sent(2, 0);
  std::vector<std::thread> attackers;
  for (int a = 0; a < 2; ++a) {
    attackers.emplace_back([&, a] {
      std::vector<std::unique_ptr<RawWs>> inflight;
      const std::string wrong = json({{"type", "hello"}, {"role", "operator"}, {"token", "guess-guess-guess-0000"}}).dump();
      while (!stop) {
        while (inflight.size() < 12 && !stop) {
          auto ws = std::make_unique<RawWs>(sourceAddress(7, a), port());
          if (ws->upgraded && ws->send(wrong)) ++sent[a];
          inflight.push_back(std::move(ws));
        }
        for (auto it = inflight.begin(); it != inflight.end();) {
          bool closed = false;
          const std::string got = (*it)->fd >= 0 ? readUntilClosed((*it)->fd, 0.001, &closed) : "";
          if (got.find("bad_token") != std::string::npos) ++answered[a];
          if (closed || (*it)->fd < 0 || !(*it)->upgraded) {
            it = inflight.erase(it);
          } else {
            ++it;
          }
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(2));
      }
    });
  }
  std::this_thread::sleep_for(std::chrono::seconds(1));
  // The right token, from the operator's own address, is answered at once.
  const auto t0 = Clock::now();
  std::string why;
  auto op = join("operator", "127.0.0.1", &why);
  const double login_s = secondsSince(t0);
  std::this_thread::sleep_for(std::chrono::seconds(4));
  stop = true;
  for (auto& t : attackers) t.join();
  std::fflush(stderr);
  ::dup2(saved_stderr, 2);
  ::close(saved_stderr);
  ::close(log_fd);

  ASSERT_TRUE(op != nullptr) << why;
  EXPECT_LT(login_s, 0.5);
  std::cout << "[ info ] wrong-token flood, 5 s: answers " << answered[0] << " / " << answered[1] << " (sent "
            << sent[0] << " / " << sent[1] << "), operator login " << 1000 * login_s << " ms\n";
  for (int a = 0; a < 2; ++a) {
    // 8 pending slots, answers after 0.25, 0.5, 1, 2, 4 s, ... : at most about 8 + 5 in 5 s.
    EXPECT_LE(answered[a], 16) << "address " << a << " got " << answered[a] << " answers (" << sent[a] << " sent)";
    EXPECT_GE(answered[a], 3) << "the refusals must still come";
  }
  std::ifstream in(log_file);
  std::string line;
  int wrong_lines = 0;
  while (std::getline(in, line)) wrong_lines += line.find("wrong token") != std::string::npos ? 1 : 0;
  EXPECT_LE(wrong_lines, 2) << "one log line per address and 10 s";
  std::filesystem::remove(log_file);
}

}  // namespace
}  // namespace craneassist::tests
