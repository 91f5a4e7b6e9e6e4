// Who may hold a connection: the network's resource limits in one place, free of sockets
// and clocks (times are passed in), so that every rule is unit-tested.
//
// A connection moves through kinds: HTTP (a TCP connection that has not upgraded, idle
// keep-alive included) → pending (a WebSocket that has not said hello) → viewer or
// operator (authenticated). Limits:
// - per address: at most `max_connections_per_address` connections of any kind, at most
//   `max_http_per_address` HTTP ones and `max_pending_per_address` pending ones; past
//   them the new connection is refused (the address only hurts itself);
// - across addresses: at most `max_http_connections` HTTP and `max_pending_hello` pending
//   connections; at the cap the oldest of that kind is evicted (its callback closes it),
//   so a newcomer (the operator's tablet) always gets in and a flood only churns itself;
// - authenticated: at most `max_sessions`, of which `operator_reserved` are never given to
//   viewers, so viewers can never lock the operator out.
// Failed hellos (wrong token) from an address are answered after a delay that doubles with
// each failure (hello_backoff_s up to hello_backoff_max_s, forgotten after
// hello_failures_forget_s without one); a pending connection waits out its delay in its
// pending slot, so one address makes at most max_pending_per_address guesses per delay.
// Their log lines are coalesced: the first of an episode, then one summary per 10 s.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>

namespace craneassist::server::net {

struct AdmissionLimits {
  std::size_t max_http_connections = 128;
  std::size_t max_http_per_address = 16;
  std::size_t max_connections_per_address = 128;
  std::size_t max_pending_hello = 128;
  std::size_t max_pending_per_address = 8;
  std::size_t max_sessions = 256;
  std::size_t operator_reserved = 2;
  double hello_backoff_s = 0.25;
  double hello_backoff_max_s = 8.0;
  double hello_failures_forget_s = 60.0;
};

enum class ConnectionKind { kHttp, kPending, kViewer, kOperator };

enum class Refusal {
  kNone,
  kAddressBusy,   // this address holds its share already
  kFull,          // no slot for the role (viewers: all but the operators' reserve taken)
};

struct AdmissionCounts {
  std::size_t http = 0, pending = 0, viewers = 0, operators = 0;
  std::uint64_t refused = 0, evicted = 0, hello_failures = 0;
};

struct HelloFailure {
  double delay_s = 0;              // answer the failure after this long
  bool log = false;                // write a log line now
  std::uint64_t suppressed = 0;    // failures from this address not logged since the last line
};

class Admission {
 public:
  using Ticket = std::uint64_t;    // 0: none
  using Evict = std::function<void()>;

  explicit Admission(const AdmissionLimits& limits) : limits_(limits) {}
  const AdmissionLimits& limits() const { return limits_; }

  // A new TCP connection from `address`. 0: refused (close it at once). At the HTTP cap
  // the oldest HTTP connection is evicted first (its entry is gone before `evict` runs).
  Ticket admitHttp(const std::string& address, Evict evict);
  // HTTP → pending (the WebSocket handshake). On success *ticket is the new one.
  Refusal upgrade(Ticket& ticket, Evict evict);
  // pending → viewer/operator (a hello with a valid token).
  Refusal authenticate(Ticket ticket, bool operator_role);
  // The connection has ended (any kind); unknown or evicted tickets are ignored.
  void leave(Ticket ticket);

  // A hello whose token opened nothing.
  HelloFailure helloFailed(const std::string& address, double now);
  // The delay a failure from `address` would get now (0 without recent failures).
  double helloDelay(const std::string& address, double now) const;

  AdmissionCounts counts() const { return counts_; }
  std::size_t addressCount(const std::string& address) const;

 private:
  struct Entry {
    std::string address;
    ConnectionKind kind;
    Evict evict;
  };
  struct PerAddress {
    std::size_t all = 0, http = 0, pending = 0;
  };
  struct Failures {
    int count = 0;
    double last = 0, last_log = -1e9;
    std::uint64_t suppressed = 0;
  };

  Ticket insert(const std::string& address, ConnectionKind kind, Evict evict);
  void erase(std::map<Ticket, Entry>::iterator it);
  void evictOldest(ConnectionKind kind);
  std::size_t& countOf(ConnectionKind kind);

  AdmissionLimits limits_;
  std::map<Ticket, Entry> entries_;  // ordered by ticket: the oldest of each kind first
  std::map<std::string, PerAddress> addresses_;
  std::map<std::string, Failures> failures_;
  Ticket next_ = 1;
  AdmissionCounts counts_;
};

}  // namespace craneassist::server::net
