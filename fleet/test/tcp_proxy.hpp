// A TCP relay between a publisher and the broker that a test can break: cut() resets every
// connection at once (what a killed process or a lost link looks like to the broker);
// blackhole(true) keeps the connections open but lets nothing through either way (a
// cellular gap: only the keepalive notices); blackhole(false) lets new connections through
// again and resets the ones that lost bytes in the hole.
#pragma once

#include <atomic>
#include <mutex>
#include <thread>
#include <vector>

namespace craneassist::fleet::test {

class TcpProxy {
 public:
  explicit TcpProxy(int target_port);
  ~TcpProxy();
  TcpProxy(const TcpProxy&) = delete;
  TcpProxy& operator=(const TcpProxy&) = delete;

  int port() const { return port_; }
  void cut();
  void blackhole(bool on);
  int connectionsAccepted() const { return accepted_.load(); }

 private:
  struct Pair {
    int client = -1, server = -1;
    bool holed = false;  // bytes were thrown away: the stream is broken for good
  };
  void run();
  void closePair(Pair& p, bool reset);

  int target_port_;
  int listen_fd_ = -1;
  int port_ = 0;
  std::atomic<bool> running_{true};
  std::atomic<bool> hole_{false};
  std::atomic<bool> cut_{false};
  std::atomic<int> accepted_{0};
  std::vector<Pair> pairs_;  // the thread's
  std::thread thread_;
};

}  // namespace craneassist::fleet::test
