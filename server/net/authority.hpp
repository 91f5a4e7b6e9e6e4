// Command authority: which operator session may command the crane, and its lease. One
// session holds it at a time. The holder renews the lease with heartbeats and by answering
// the pings it is sent every `ping_s`; without a heartbeat, or without a pong, for
// `lease_s` it loses authority (a holder that stopped reading also gets the crane stopped,
// which is the hub's to do). A value on the network thread: no locks, no sockets, no clock
// of its own (the hub passes the service time), so every rule is tested on its own.
#pragma once

#include <cstdint>
#include <string>

namespace craneassist::server::net {

class Authority {
 public:
  Authority(double lease_s, double ping_s) : lease_s_(lease_s), ping_s_(ping_s) {}

  bool held() const { return holder_ != 0; }
  bool heldBy(std::uint64_t session) const { return holder_ != 0 && holder_ == session; }
  std::uint64_t holder() const { return holder_; }
  const std::string& label() const { return label_; }  // "operator-2 'cab' (127.0.0.1)"; empty when free
  double lastHeartbeat() const { return heartbeat_; }

  // `session` (not 0) takes authority at `now`; its lease starts then.
  void take(std::uint64_t session, std::string label, double now) {
    holder_ = session;
    label_ = std::move(label);
    heartbeat_ = now;
    last_ping_ = -1e9;
  }
  // Frees authority; returns who held it (empty: nobody did).
  std::string release() {
    std::string who = std::move(label_);
    holder_ = 0;
    label_.clear();
    return who;
  }
  void heartbeat(double now) { heartbeat_ = now; }

  // The lease at `now`, given the holder's last pong: kept (and whether to ping now), or
  // lost for want of heartbeats or of pongs.
  enum class Lease { kKept, kPingDue, kNoHeartbeat, kNotReading };
  Lease judge(double now, double last_pong) {
    if (now - heartbeat_ > lease_s_) return Lease::kNoHeartbeat;
    if (now - last_pong > lease_s_) return Lease::kNotReading;
    if (now - last_ping_ >= ping_s_) {
      last_ping_ = now;
      return Lease::kPingDue;
    }
    return Lease::kKept;
  }

 private:
  double lease_s_, ping_s_;
  std::uint64_t holder_ = 0;  // 0: nobody
  std::string label_;
  double heartbeat_ = 0;      // service time of the holder's last heartbeat (or of taking it)
  double last_ping_ = -1e9;
};

}  // namespace craneassist::server::net
