// What the publisher tests share: a crane's config on a port, event payloads with their
// seq, the seqs a subscriber saw, and waiting on the publisher's counters.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "fleet/fleet_config.hpp"
#include "fleet/mqtt_publisher.hpp"
#include "fleet/local/broker.hpp"
#include "fleet/local/subscriber.hpp"

namespace craneassist::fleet::test {

using local::Broker;
using local::freePort;
using local::kMosquitto;
using local::mosquittoInstalled;
using local::Received;
using local::shell;
using local::steadyNow;
using local::Subscriber;
using local::SubscriberOptions;
using local::TempDir;

inline FleetConfig craneConfig(int port, const std::string& id = "c1") {
  FleetConfig c;
  c.enabled = true;
  c.crane_id = id;
  c.port = port;
  c.reconnect_min_s = 0.1;
  c.reconnect_max_s = 1.0;
  return c;
}

inline MqttPublisher::Identity testIdentity() { return {"9.9.9", "http://127.0.0.1:8080/dashboard"}; }

// The shape of the service's event payload (the contract's fields), numbered by `seq`.
inline std::string eventPayload(const std::string& crane, std::uint64_t seq) {
  return nlohmann::json({{"crane_id", crane}, {"run", "1766600000000000000"}, {"seq", seq}, {"utc", 1766600000.0 + seq},
                         {"time", 1.0 * seq}, {"kind", "mode"}, {"text", "Mode auto (assist before)."}, {"code", ""},
                         {"session", "operator-1"}})
      .dump();
}

inline std::vector<std::uint64_t> seqsOn(const std::vector<Received>& all, const std::string& topic) {
  std::vector<std::uint64_t> out;
  for (const Received& r : all) {
    if (r.topic == topic && r.payload.contains("seq")) out.push_back(r.payload["seq"].get<std::uint64_t>());
  }
  return out;
}

inline std::vector<std::uint64_t> range(std::uint64_t first, std::uint64_t last) {
  std::vector<std::uint64_t> out;
  for (std::uint64_t s = first; s <= last; ++s) out.push_back(s);
  return out;
}

// Polls `done` every 5 ms for at most `timeout_s`.
inline bool eventually(const std::function<bool()>& done, double timeout_s) {
  const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  while (!done()) {
    if (std::chrono::steady_clock::now() > until) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return true;
}

inline bool onlineIs(const std::vector<Received>& all, const std::string& crane, bool online, const std::string& reason = "") {
  for (const Received& r : all) {
    if (r.topic != "craneassist/" + crane + "/online" || !r.payload.is_object()) continue;
    if (r.payload.value("online", !online) == online && (reason.empty() || r.payload.value("reason", "") == reason)) return true;
  }
  return false;
}

}  // namespace craneassist::fleet::test
