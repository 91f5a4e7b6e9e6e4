// The security suite: each test reproduces one attack of a hostile-network probe
// (README.md, "Security model") against the service on the simulated crane, through real
// sockets on loopback, and asserts the fixed behaviour, in bounded time.
//
// Attackers are other machines: they connect from their own loopback addresses
// (127.0.x.y, all of which reach the service on 127.0.0.1), since the per-address limits
// are the service's answer to a flooding host. The operator's tablet is 127.0.0.1.
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <signal.h>
#include <sys/ioctl.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <functional>
#include <memory>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "server/server_config.hpp"
#include "server/service.hpp"
#include "tests/service_test_support.hpp"
#include "tests/ws_test_client.hpp"

namespace craneassist::tests {
namespace {

using nlohmann::json;
using server::ServerConfig;
using server::Service;



// ---- raw sockets: what an attacker sends is not what a well-behaved client would ----------

// A TCP connection from `source` (0 on failure), blocking connect, then non-blocking.
int connectFrom(const std::string& source, int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return -1;
  sockaddr_in local{};
  local.sin_family = AF_INET;
  ::inet_pton(AF_INET, source.c_str(), &local.sin_addr);
  sockaddr_in remote{};
  remote.sin_family = AF_INET;
  remote.sin_port = htons(static_cast<std::uint16_t>(port));
  ::inet_pton(AF_INET, kHost.c_str(), &remote.sin_addr);
  const int one = 1;
  ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  if (::bind(fd, reinterpret_cast<sockaddr*>(&local), sizeof local) != 0 ||
      ::connect(fd, reinterpret_cast<sockaddr*>(&remote), sizeof remote) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

bool sendAll(int fd, const std::string& bytes) {
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::send(fd, bytes.data() + done, bytes.size() - done, MSG_NOSIGNAL);
    if (n <= 0) return false;
    done += static_cast<std::size_t>(n);
  }
  return true;
}

// Reads until the peer closes or `timeout_s` passes.
std::string readUntilClosed(int fd, double timeout_s, bool* closed = nullptr) {
  std::string out;
  const auto start = Clock::now();
  char buf[4096];
  if (closed) *closed = false;
  while (secondsSince(start) < timeout_s) {
    pollfd p{fd, POLLIN, 0};
    const int left_ms = std::max(1, static_cast<int>((timeout_s - secondsSince(start)) * 1000));
    if (::poll(&p, 1, left_ms) <= 0) break;
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    if (n <= 0) {
      if (closed) *closed = true;
      break;
    }
    out.append(buf, static_cast<std::size_t>(n));
  }
  return out;
}

// Reads until `marker` has arrived (or the peer closes, or the time is up).
std::string readUntil(int fd, const std::string& marker, double timeout_s) {
  std::string out;
  const auto start = Clock::now();
  char buf[4096];
  while (out.find(marker) == std::string::npos && secondsSince(start) < timeout_s) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 20) <= 0) continue;
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    if (n <= 0) break;
    out.append(buf, static_cast<std::size_t>(n));
  }
  return out;
}

struct HttpAnswer {
  int status = 0;
  std::string head, body;
};

HttpAnswer httpRequest(int port, const std::string& request_line, const std::string& headers = "",
                       const std::string& source = "127.0.0.1") {
  HttpAnswer a;
  const int fd = connectFrom(source, port);
  if (fd < 0) return a;
  sendAll(fd, request_line + "\r\nHost: 127.0.0.1\r\nConnection: close\r\n" + headers + "\r\n");
  const std::string text = readUntilClosed(fd, 5.0);
  ::close(fd);
  const auto end = text.find("\r\n\r\n");
  a.head = text.substr(0, end);
  a.body = end == std::string::npos ? "" : text.substr(end + 4);
  if (text.rfind("HTTP/1.1 ", 0) == 0) a.status = std::atoi(text.c_str() + 9);
  return a;
}

const char* kUpgrade =
    "GET /ws HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
    "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n";

// One client-to-server WebSocket frame (masked, as RFC 6455 requires of clients).
std::string wsFrame(const std::string& payload, unsigned opcode = 0x1) {
  std::string f;
  f.push_back(static_cast<char>(0x80 | opcode));
  const std::size_t n = payload.size();
  if (n < 126) {
    f.push_back(static_cast<char>(0x80 | n));
  } else if (n < 65536) {
    f.push_back(static_cast<char>(0x80 | 126));
    f.push_back(static_cast<char>(n >> 8));
    f.push_back(static_cast<char>(n & 0xff));
  } else {
    f.push_back(static_cast<char>(0x80 | 127));
    for (int i = 7; i >= 0; --i) f.push_back(static_cast<char>((static_cast<std::uint64_t>(n) >> (8 * i)) & 0xff));
  }
  const unsigned char mask[4] = {0x37, 0xfa, 0x21, 0x3d};
  for (unsigned char m : mask) f.push_back(static_cast<char>(m));
  for (std::size_t i = 0; i < n; ++i) f.push_back(static_cast<char>(payload[i] ^ mask[i % 4]));
  return f;
}

// A WebSocket opened by hand: upgrade, 101 read, then whatever the test writes. It never
// reads again unless told to (a client that does not read).
struct RawWs {
  int fd = -1;
  bool upgraded = false;
  int status = 0;
  RawWs(const std::string& source, int port) {
    fd = connectFrom(source, port);
    if (fd < 0) return;
    sendAll(fd, kUpgrade);
    const std::string head = readUntil(fd, "\r\n\r\n", 3.0);
    if (head.rfind("HTTP/1.1 ", 0) == 0) status = std::atoi(head.c_str() + 9);
    upgraded = status == 101;
  }
  ~RawWs() {
    if (fd >= 0) ::close(fd);
  }
  RawWs(const RawWs&) = delete;
  RawWs& operator=(const RawWs&) = delete;
  bool send(const std::string& text) { return sendAll(fd, wsFrame(text)); }
};

void raiseOwnDescriptorLimit() {
  rlimit rl{};
  ::getrlimit(RLIMIT_NOFILE, &rl);
  rl.rlim_cur = rl.rlim_max;
  ::setrlimit(RLIMIT_NOFILE, &rl);
}

// The service's CPU time (user + system) so far, s.
double processCpuSeconds(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string stat((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const auto close_paren = stat.rfind(')');
  if (close_paren == std::string::npos) return 0;
  std::istringstream fields(stat.substr(close_paren + 2));
  std::string f;
  double utime = 0, stime = 0;
  for (int i = 3; fields >> f; ++i) {
    if (i == 14) utime = std::stod(f);
    if (i == 15) {
      stime = std::stod(f);
      break;
    }
  }
  return (utime + stime) / static_cast<double>(::sysconf(_SC_CLK_TCK));
}

// A command id (built by append: GCC 12 gives a false -Wrestrict for "s" + std::to_string(i)).
std::string idOf(const char* prefix, int i) {
  std::string id = prefix;
  id += std::to_string(i);
  return id;
}

std::string sourceAddress(int group, int index) {
  return "127.0." + std::to_string(group) + "." + std::to_string(index + 1);
}

// ---- the fixture ----------------------------------------------------------------------------

class Security : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { raiseOwnDescriptorLimit(); }

  void start(const std::function<void(ServerConfig&)>& adjust = nullptr) {
    config_ = shippedTestConfig();
    if (adjust) adjust(config_);
    service_ = std::make_unique<Service>(config_);
    service_->start();
    ASSERT_GT(service_->port(), 0);
  }
  void TearDown() override {
    if (service_) service_->shutdown();
    service_.reset();
  }
  int port() const { return service_->port(); }

  // Connect, hello, welcome: the client, or null (with *why) when any step failed.
  std::unique_ptr<WsTestClient> join(const std::string& role, const std::string& source = "127.0.0.1",
                                     std::string* why = nullptr, double timeout_s = 3.0) {
    auto c = std::make_unique<WsTestClient>();
    ConnectOptions o;
    o.source = source;
    o.timeout_s = timeout_s;
    const ConnectResult r = c->connect(kHost, port(), o);
    if (!r.ok) {
      if (why) *why = "connect: " + r.error;
      return nullptr;
    }
    c->send(msg::hello(role, role == "operator" ? config_.operator_tokens.front() : config_.viewer_tokens.front()));
    if (!c->next("welcome", timeout_s)) {
      if (why) {
        const auto err = c->next("error", 0.1);
        *why = err ? err->dump() : "no welcome";
      }
      return nullptr;
    }
    if (role == "operator") c->setHeartbeat(true);
    return c;
  }

  // n logins of the operator from its own address (connect, hello, welcome, close), `pause_s`
  // apart; the number welcomed, each failure reported.
  int operatorLogins(int n, double pause_s) {
    int welcomed = 0;
    for (int i = 0; i < n; ++i) {
      std::string why;
      auto op = join("operator", "127.0.0.1", &why);
      if (op) {
        ++welcomed;
        op->close();
      } else {
        ADD_FAILURE() << "operator login " << i << ": " << why;
      }
      std::this_thread::sleep_for(std::chrono::duration<double>(pause_s));
    }
    return welcomed;
  }

  static void waitForMap(WsTestClient& c) {
    const auto s = c.waitFor(
        [](const json& m) {
          return m.at("type") == "status" && m.at("map_version").get<std::uint64_t>() >= 1 &&
                 m.at("map_age").get<double>() < 0.5;
        },
        10.0);
    ASSERT_TRUE(s.has_value()) << "no distance field 10 s after the start";
  }

  ServerConfig config_;
  std::unique_ptr<Service> service_;
};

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
  const std::string token = config_.operator_tokens.front();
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

double rssMiB() {
  std::ifstream in("/proc/self/status");
  std::string key;
  while (in >> key) {
    if (key == "VmRSS:") {
      double kb = 0;
      in >> kb;
      return kb / 1024.0;
    }
    std::getline(in, key);
  }
  return 0;
}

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
  const std::string hello = json({{"type", "hello"}, {"role", "viewer"}, {"token", config_.viewer_tokens.front()}}).dump();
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
  const std::string hello = json({{"type", "hello"}, {"role", "viewer"}, {"token", config_.viewer_tokens.front()}}).dump();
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
    v->send(msg::hello("viewer", config_.viewer_tokens.front()));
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

// ---- 5. fan-out ---------------------------------------------------------------------------

TEST_F(Security, ViewersFloodingStopsNeitherDisconnectTheOperatorNorStopTheCrane) {
  // Before: 60 viewers flooding stop had each refusal broadcast as an event with the
  // attacker's id, the operator was closed as "slow" within a second and the crane
  // stopped with operator_link_lost. Now a viewer's frames are read at its own rate, its
  // refusals go to it alone, and client events are coalesced.
  start();
  auto op = join("operator");
  ASSERT_TRUE(op);
  ASSERT_NO_FATAL_FAILURE(waitForMap(*op));
  ASSERT_TRUE(op->send(msg::goal("g1", 4.0, 2.5, 1.5, 0.0)));
  ASSERT_TRUE(op->ack("g1", 3.0));

  std::atomic<bool> stop{false};
  std::atomic<int> refusals{0};
  std::thread flood([&] {
    std::vector<std::unique_ptr<WsTestClient>> viewers;
    for (int i = 0; i < 60; ++i) {
      auto v = std::make_unique<WsTestClient>();
      ConnectOptions o;
      o.source = sourceAddress(8, i);
      if (!v->connect(kHost, port(), o).ok) continue;
      v->send(msg::hello("viewer", config_.viewer_tokens.front()));
      if (v->next("welcome", 2.0)) viewers.push_back(std::move(v));
    }
    int n = 0;
    while (!stop) {
      for (auto& v : viewers) {
        for (int k = 0; k < 20; ++k) v->queue(msg::stop(idOf("attack-", n++)).dump());
        v->pump(0.002);
      }
    }
    for (auto& v : viewers) refusals += static_cast<int>(v->countOf("ack"));
  });
  const std::size_t events_before = op->countOf("event");
  op->pump(8.0);
  stop = true;
  flood.join();

  EXPECT_FALSE(op->closed().has_value()) << "the operator was closed: " << op->closed()->reason;
  EXPECT_GT(refusals.load(), 60) << "the flood did not reach the service";
  const std::vector<json> statuses = op->allOf("status");
  ASSERT_GT(statuses.size(), 60u);
  for (const json& s : statuses) {
    ASSERT_TRUE(s.at("stop_reason").is_null()) << "the crane stopped: " << s.at("stop_reason").dump();
  }
  EXPECT_NE(statuses.back().at("authority_holder").get<std::string>(), "") << "the operator lost authority";
  std::size_t attacker_events = 0;
  for (const json& e : op->allOf("event")) {
    if (e.dump().find("attack-") != std::string::npos) ++attacker_events;
  }
  EXPECT_EQ(attacker_events, 0u) << "a viewer's refusal reached the operator";
  EXPECT_LT(op->countOf("event") - events_before, 40u);
}

// A client that logs in as operator, sends a goal and heartbeats, and never reads.
class NonReadingOperator {
 public:
  NonReadingOperator(int port, const std::string& token, std::optional<json> goal) {
    thread_ = std::thread([this, port, token, goal] {
      RawWs ws("127.0.0.1", port);
      int small = 4096;
      ::setsockopt(ws.fd, SOL_SOCKET, SO_RCVBUF, &small, sizeof small);
      if (!ws.upgraded) return;
      ws.send(json({{"type", "hello"}, {"role", "operator"}, {"token", token}}).dump());
      hello_at_ = Clock::now();
      started_ = true;
      if (goal) ws.send(goal->dump());
      while (!stop_) {
        if (!ws.send(R"({"type":"heartbeat"})")) break;
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
      }
    });
  }
  ~NonReadingOperator() {
    stop_ = true;
    thread_.join();
  }
  bool started() const { return started_; }
  Clock::time_point helloAt() const { return hello_at_; }

 private:
  std::thread thread_;
  std::atomic<bool> stop_{false}, started_{false};
  Clock::time_point hello_at_{};
};

TEST_F(Security, AnOperatorThatStopsReadingLosesAuthorityWithinTheLeaseAndTheCraneStops) {
  // Before: an operator that kept sending heartbeats but never read kept authority for
  // minutes. Now the holder answers pings (every 0.5 s) or loses authority after
  // authority_lease_s (2 s), and the crane stops with operator_link_lost.
  start();
  auto viewer = join("viewer");
  ASSERT_TRUE(viewer);
  ASSERT_NO_FATAL_FAILURE(waitForMap(*viewer));
  NonReadingOperator silent(port(), config_.operator_tokens.front(), msg::goal("g1", 4.0, 2.5, 1.5, 0.0));
  const auto holding = viewer->waitFor(
      [](const json& m) { return m.at("type") == "status" && !m.at("authority_holder").get<std::string>().empty(); },
      3.0);
  ASSERT_TRUE(holding) << "the silent operator never held authority";
  const auto moving = viewer->waitFor([](const json& m) { return m.at("type") == "status" && m.at("state") == "moving"; }, 10.0);
  ASSERT_TRUE(moving) << "the goal of the silent operator never moved the crane";
  const auto released = viewer->waitFor(
      [](const json& m) { return m.at("type") == "status" && m.at("authority_holder").get<std::string>().empty(); },
      6.0);
  ASSERT_TRUE(released) << "authority was never released";
  const double after_hello = secondsSince(silent.helloAt()) - 0.0;
  EXPECT_LT(after_hello, config_.authority_lease_s + 1.5) << "released " << after_hello << " s after the hello";
  const auto stopped = viewer->waitFor(
      [](const json& m) {
        return m.at("type") == "status" && m.at("stop_reason").is_object() &&
               m.at("stop_reason").at("code") == "operator_link_lost";
      },
      3.0);
  EXPECT_TRUE(stopped) << "the crane did not stop with operator_link_lost";
  // A reading operator may take authority at once.
  auto op = join("operator");
  ASSERT_TRUE(op);
  op->send(msg::claim("c1"));
  const auto a = op->ack("c1", 2.0);
  ASSERT_TRUE(a);
  EXPECT_TRUE(a->at("ok").get<bool>()) << a->dump();
}

// ---- 6. STOP ----------------------------------------------------------------------------------

TEST_F(Security, AHundredStopsAtOnceAreEveryOneActedOnAndAcked) {
  // Before: of 100 STOPs sent at once, 85 were refused or dropped by the rate limits.
  start();
  auto op = join("operator");
  auto other = join("operator");  // a second cab without authority: STOP is taken from any operator
  ASSERT_TRUE(op && other);
  ASSERT_NO_FATAL_FAILURE(waitForMap(*op));
  ASSERT_TRUE(op->send(msg::goal("g1", 4.0, 2.5, 1.5, 0.0)));
  ASSERT_TRUE(op->ack("g1", 3.0));
  ASSERT_TRUE(op->waitFor([](const json& m) { return m.at("type") == "status" && m.at("state") == "moving"; }, 10.0));
  for (int i = 0; i < 100; ++i) op->queue(msg::stop(idOf("s", i)).dump());
  for (int i = 0; i < 100; ++i) other->queue(msg::stop(idOf("o", i)).dump());
  for (const auto& [c, prefix] : {std::pair{op.get(), 's'}, std::pair{other.get(), 'o'}}) {
    const auto stopAcks = [c = c, prefix = prefix] {
      std::vector<json> out;
      for (const json& a : c->allOf("ack")) {
        if (a.at("id").get<std::string>()[0] == prefix) out.push_back(a);
      }
      return out;
    };
    c->waitFor([&](const json&) { return stopAcks().size() >= 100; }, 5.0);
    c->pump(0.3);
    int ok = 0;
    for (const json& a : stopAcks()) ok += a.at("ok").get<bool>() ? 1 : 0;
    EXPECT_EQ(stopAcks().size(), 100u) << prefix;
    EXPECT_EQ(ok, 100) << prefix;
    EXPECT_FALSE(c->closed().has_value());
  }
  const auto stopped = op->waitFor(
      [](const json& m) {
        return m.at("type") == "status" && m.at("stop_reason").is_object() &&
               m.at("stop_reason").at("code") == "operator_stop";
      },
      2.0);
  EXPECT_TRUE(stopped);
}

// ---- 7. cheap refusal ----------------------------------------------------------------------------

TEST_F(Security, APingFloodIsClosedAndNeverAnsweredBeyondTheFrameLimit) {
  // Before: pings bypassed the frame limit (2.4-2.9 M pongs in 10 s, 1.3 cores). Now each
  // ping takes a token of the frame bucket, and a ping beyond it closes the connection.
  start();
  RawWs ws(sourceAddress(9, 0), port());
  ASSERT_TRUE(ws.upgraded);
  ws.send(json({{"type", "hello"}, {"role", "viewer"}, {"token", config_.viewer_tokens.front()}}).dump());
  readUntil(ws.fd, "welcome", 2.0);
  std::string pings;
  for (int i = 0; i < 5000; ++i) pings += wsFrame("p", 0x9);
  sendAll(ws.fd, pings);
  bool closed = false;
  const std::string answer = readUntilClosed(ws.fd, 3.0, &closed);
  EXPECT_TRUE(closed) << "the ping flood was served";
  std::size_t pongs = 0;  // a pong from the server: 0x8A, length 1, 'p'
  for (std::size_t at = answer.find("\x8a\x01p"); at != std::string::npos; at = answer.find("\x8a\x01p", at + 1)) ++pongs;
  std::cout << "[ info ] ping flood of 5000: " << pongs << " pongs before the close\n";
  EXPECT_LE(pongs, static_cast<std::size_t>(config_.viewer_frame_burst) + 5);
}

TEST_F(Security, ThirtyViewersFloodingTheWorstFramesDoNotDelayTheOperatorsAcks) {
  // Before: 64 KiB nested frames from 30 viewers took goal acks from 1-3 ms to 305-453 ms.
  // Now a viewer's frames are at most 4 KiB, read at its frame rate, and nesting is cut
  // off as it is read. (bench server measures the figure; this test guards the order.)
  start();
  auto op = join("operator");
  ASSERT_TRUE(op);
  std::atomic<bool> stop{false};
  std::thread flood([&] {
    std::vector<std::unique_ptr<RawWs>> viewers;
    for (int i = 0; i < 30; ++i) {
      auto v = std::make_unique<RawWs>(sourceAddress(10, i), port());
      if (!v->upgraded) continue;
      v->send(json({{"type", "hello"}, {"role", "viewer"}, {"token", config_.viewer_tokens.front()}}).dump());
      int nonblocking = 1;
      ::ioctl(v->fd, FIONBIO, &nonblocking);
      viewers.push_back(std::move(v));
    }
    const std::size_t depth = (config_.viewer_message_bytes - 64) / 2;
    const std::string nested = R"({"type":"stop","id":"x","a":)" + std::string(depth, '[') + std::string(depth, ']') + "}";
    const std::string frame = wsFrame(nested.substr(0, config_.viewer_message_bytes - 8));
    std::string drain(65536, '\0');
    while (!stop) {
      for (auto& v : viewers) {
        ::send(v->fd, frame.data(), frame.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
        while (::recv(v->fd, drain.data(), drain.size(), MSG_DONTWAIT) > 0) {
        }
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  });
  op->pump(1.0);
  std::vector<double> ack_ms;
  for (int i = 0; i < 40; ++i) {
    const std::string id = idOf("c", i);
    const auto t = Clock::now();
    op->send(msg::claim(id));
    const auto a = op->ack(id, 2.0);
    ASSERT_TRUE(a) << "no ack for " << id;
    ack_ms.push_back(1000 * secondsSince(t));
    op->pump(0.1);
  }
  stop = true;
  flood.join();
  std::sort(ack_ms.begin(), ack_ms.end());
  const double p99 = ack_ms[static_cast<std::size_t>(0.99 * (ack_ms.size() - 1))];
  std::cout << "[ info ] command ack under the flood: median " << ack_ms[ack_ms.size() / 2] << " ms, p99 " << p99
            << " ms, max " << ack_ms.back() << " ms\n";
  EXPECT_LT(p99, 20.0) << "command ack p99 " << p99 << " ms under the flood";
}

// ---- 8. small fixes --------------------------------------------------------------------------------

TEST_F(Security, HealthTellsNamesAndAddressesOnlyToAValidToken) {
  start();
  auto op = join("operator");
  ASSERT_TRUE(op);
  op->pump(0.3);
  const HttpAnswer anonymous = httpRequest(port(), "GET /health HTTP/1.1");
  ASSERT_EQ(anonymous.status, 200);
  const json a = json::parse(anonymous.body);
  EXPECT_TRUE(a.contains("state"));
  EXPECT_FALSE(a.contains("authority_holder")) << anonymous.body;
  EXPECT_FALSE(a.contains("sessions")) << anonymous.body;
  EXPECT_EQ(anonymous.body.find("127.0.0.1"), std::string::npos) << anonymous.body;

  const HttpAnswer known =
      httpRequest(port(), "GET /health HTTP/1.1", "Authorization: Bearer " + config_.viewer_tokens.front() + "\r\n");
  ASSERT_EQ(known.status, 200);
  const json k = json::parse(known.body);
  EXPECT_NE(k.at("authority_holder").get<std::string>().find("127.0.0.1"), std::string::npos) << known.body;
  EXPECT_GE(k.at("sessions").get<int>(), 1);

  const HttpAnswer wrong = httpRequest(port(), "GET /health HTTP/1.1", "Authorization: Bearer not-a-token-at-all\r\n",
                                       sourceAddress(11, 0));
  EXPECT_EQ(wrong.status, 401);
}

TEST_F(Security, TheServicesOwnOriginFollowsThePortItRunsOn) {
  // Before: --port left allowed_origins at 8080, so the service's own page was refused on
  // any other port.
  start();
  ASSERT_NE(port(), 8080);
  WsTestClient own;
  EXPECT_TRUE(own.connect(kHost, port(), "/ws", "http://127.0.0.1:" + std::to_string(port())).ok);
  WsTestClient old;
  const ConnectResult r = old.connect(kHost, port(), "/ws", std::string("http://127.0.0.1:8080"));
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.http_status, 403);
}

}  // namespace
}  // namespace craneassist::tests
