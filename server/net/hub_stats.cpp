// The hub's figures (hub.hpp): the network's statistics and /health. A part of the Hub
// class in a file of its own.
#include <nlohmann/json.hpp>

#include "server/net/hub.hpp"

namespace craneassist::server::net {

NetworkStats Hub::statsNow() const {
  NetworkStats s = stats_;
  const AdmissionCounts c = admission_.counts();
  s.sessions = sessions_.size();
  s.http_connections = c.http;
  s.pending_hello = c.pending;
  s.viewers = c.viewers;
  s.operators = c.operators;
  s.refused += c.refused;
  s.evicted = c.evicted;
  s.hello_failures = c.hello_failures;
  if (foxglove_) {
    s.foxglove_sessions = foxglove_->count();
    s.foxglove_cycle_us_mean = foxglove_->cycleUsMean();
    s.foxglove_cycle_us_max = foxglove_->cycleUsMax();
    s.foxglove_cycle_cpu_us_mean = foxglove_->cycleCpuUsMean();
    s.foxglove_cycle_cpu_us_max = foxglove_->cycleCpuUsMax();
  }
  return s;
}

std::string Hub::health(bool detailed) const {
  nlohmann::json j;
  j["ok"] = latest_ != nullptr;
  j["state"] = latest_ ? latest_->status.state : "starting";
  j["protocol"] = protocol::kVersion;
  if (detailed) {
    const AdmissionCounts c = admission_.counts();
    j["sessions"] = sessions_.size();
    j["viewers"] = c.viewers;
    j["operators"] = c.operators;
    j["authority_holder"] = holderName();
    const NetworkStats n = statsNow();
    j["events"] = {{"control", n.control_events}, {"client_coalesced", n.client_events_coalesced}};
    j["foxglove"] = {{"sessions", n.foxglove_sessions}, {"refused", n.foxglove_refused}, {"messages", n.foxglove_messages},
                     {"replaced", n.foxglove_replaced},
                     {"cycle_us_mean", n.foxglove_cycle_us_mean}, {"cycle_us_max", n.foxglove_cycle_us_max},
                     {"cycle_cpu_us_mean", n.foxglove_cycle_cpu_us_mean}, {"cycle_cpu_us_max", n.foxglove_cycle_cpu_us_max}};
    j["connections"] = {{"accepted", n.accepted},         {"refused", n.refused},
                        {"closed_slow", n.closed_slow},   {"closed_flooding", n.closed_flooding}, {"tls_failures", n.tls_failures},
                        {"evicted", n.evicted},           {"hello_failures", n.hello_failures}};
  }
  return j.dump();
}

}  // namespace craneassist::server::net
