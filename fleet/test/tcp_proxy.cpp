#include "fleet/test/tcp_proxy.hpp"

#include <stdexcept>

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

namespace craneassist::fleet::test {

namespace {

sockaddr_in loopback(int port) {
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  return a;
}

}  // namespace

TcpProxy::TcpProxy(int target_port) : target_port_(target_port) {
  listen_fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
  const int one = 1;
  ::setsockopt(listen_fd_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  sockaddr_in a = loopback(0);
  socklen_t len = sizeof a;
  if (::bind(listen_fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 || ::listen(listen_fd_, 16) != 0 ||
      ::getsockname(listen_fd_, reinterpret_cast<sockaddr*>(&a), &len) != 0) {
    ::close(listen_fd_);
    throw std::runtime_error("TcpProxy: cannot listen");
  }
  port_ = ntohs(a.sin_port);
  thread_ = std::thread([this] { run(); });
}

TcpProxy::~TcpProxy() {
  running_ = false;
  thread_.join();
  for (Pair& p : pairs_) closePair(p, false);
  ::close(listen_fd_);
}

void TcpProxy::cut() { cut_ = true; }
void TcpProxy::blackhole(bool on) { hole_ = on; }

void TcpProxy::closePair(Pair& p, bool reset) {
  for (int* fd : {&p.client, &p.server}) {
    if (*fd < 0) continue;
    if (reset) {
      const linger l{1, 0};  // RST, not FIN
      ::setsockopt(*fd, SOL_SOCKET, SO_LINGER, &l, sizeof l);
    }
    ::close(*fd);
    *fd = -1;
  }
}

void TcpProxy::run() {
  char buffer[16384];
  while (running_) {
    if (cut_.exchange(false)) {
      for (Pair& p : pairs_) closePair(p, true);
      pairs_.clear();
    }
    const bool hole = hole_.load();
    if (!hole) {  // out of the hole: the broken streams are reset, as a real link would
      for (Pair& p : pairs_) {
        if (p.holed) closePair(p, true);
      }
      std::erase_if(pairs_, [](const Pair& p) { return p.client < 0; });
    }
    std::vector<pollfd> fds{{listen_fd_, POLLIN, 0}};
    for (const Pair& p : pairs_) {
      fds.push_back({p.client, POLLIN, 0});
      fds.push_back({p.server, POLLIN, 0});
    }
    if (::poll(fds.data(), fds.size(), 20) <= 0) continue;
    if (fds[0].revents & POLLIN) {
      const int client = ::accept(listen_fd_, nullptr, nullptr);
      if (client >= 0) {
        ++accepted_;
        const int server = ::socket(AF_INET, SOCK_STREAM, 0);
        const sockaddr_in a = loopback(target_port_);
        if (::connect(server, reinterpret_cast<const sockaddr*>(&a), sizeof a) == 0) {
          pairs_.push_back({client, server, hole});
        } else {
          ::close(server);
          const linger l{1, 0};
          ::setsockopt(client, SOL_SOCKET, SO_LINGER, &l, sizeof l);
          ::close(client);
        }
      }
    }
    // Only the pairs that were polled: one accepted just now has no entry in fds yet.
    const std::size_t polled = (fds.size() - 1) / 2;
    for (std::size_t i = 0; i < polled; ++i) {
      Pair& p = pairs_[i];
      for (int side = 0; side < 2; ++side) {
        const pollfd& f = fds[1 + 2 * i + side];
        if (!(f.revents & (POLLIN | POLLHUP | POLLERR)) || p.client < 0) continue;
        const ssize_t n = ::recv(f.fd, buffer, sizeof buffer, 0);
        if (n <= 0) {
          closePair(p, false);
          break;
        }
        if (hole) {
          p.holed = true;  // read and thrown away: nothing reaches the other side
          continue;
        }
        const int to = side == 0 ? p.server : p.client;
        for (ssize_t sent = 0; sent < n;) {
          const ssize_t k = ::send(to, buffer + sent, static_cast<std::size_t>(n - sent), MSG_NOSIGNAL);
          if (k <= 0) break;
          sent += k;
        }
      }
    }
    std::erase_if(pairs_, [](const Pair& p) { return p.client < 0; });
  }
}

}  // namespace craneassist::fleet::test
