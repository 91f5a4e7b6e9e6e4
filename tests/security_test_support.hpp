// The security suite: each test reproduces one attack of a hostile-network probe
// (README.md, "Security model") against the service on the simulated crane, through real
// sockets on loopback, and asserts the fixed behaviour, in bounded time.
//
// Attackers are other machines: they connect from their own loopback addresses
// (127.0.x.y, all of which reach the service on 127.0.0.1), since the per-address limits
// are the service's answer to a flooding host. The operator's tablet is 127.0.0.1.
//
// Shared pieces of the security suite: raw sockets that send what an attacker sends, and
// the fixture. Included by security_connections_test.cpp and security_traffic_test.cpp only.
#pragma once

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


using nlohmann::json;
using server::ServerConfig;
using server::Service;



// ---- raw sockets: what an attacker sends is not what a well-behaved client would ----------

// A TCP connection from `source` (0 on failure), blocking connect, then non-blocking.
inline int connectFrom(const std::string& source, int port) {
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

inline bool sendAll(int fd, const std::string& bytes) {
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::send(fd, bytes.data() + done, bytes.size() - done, MSG_NOSIGNAL);
    if (n <= 0) return false;
    done += static_cast<std::size_t>(n);
  }
  return true;
}

// Reads until the peer closes or `timeout_s` passes.
inline std::string readUntilClosed(int fd, double timeout_s, bool* closed = nullptr) {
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
inline std::string readUntil(int fd, const std::string& marker, double timeout_s) {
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

inline HttpAnswer httpRequest(int port, const std::string& request_line, const std::string& headers = "",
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

inline const char* kUpgrade =
    "GET /ws HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
    "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n";

// One client-to-server WebSocket frame (masked, as RFC 6455 requires of clients).
inline std::string wsFrame(const std::string& payload, unsigned opcode = 0x1) {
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

inline void raiseOwnDescriptorLimit() {
  rlimit rl{};
  ::getrlimit(RLIMIT_NOFILE, &rl);
  rl.rlim_cur = rl.rlim_max;
  ::setrlimit(RLIMIT_NOFILE, &rl);
}

// The service's CPU time (user + system) so far, s.
inline double processCpuSeconds(pid_t pid) {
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
inline std::string idOf(const char* prefix, int i) {
  std::string id = prefix;
  id += std::to_string(i);
  return id;
}

inline std::string sourceAddress(int group, int index) {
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
    c->send(msg::hello(role, role == "operator" ? server::firstPlainToken(config_.operator_tokens) : server::firstPlainToken(config_.viewer_tokens)));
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

}  // namespace craneassist::tests
