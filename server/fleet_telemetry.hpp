// The service's fleet telemetry (issue 19; fleet/README.md has the topics): the control
// loop's snapshots become the status at fleet.status_hz, its events the event payloads
// with this run's id and a gapless seq, the service's state the health every
// health_period_s; fleet::MqttPublisher sends them.
//
// Threading: the control thread only hands over the snapshot's pointer (latest-only) and
// the cycle's events (an append under a short mutex); everything is encoded on the
// publisher's own thread (its producer), so neither the control loop nor the network
// thread does more than a queue push. The queue to the encoder is bounded by event_hold
// too: past it the oldest are dropped and counted in events_lost.
#pragma once

#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "fleet/fleet_config.hpp"
#include "fleet/mqtt_publisher.hpp"
#include "protocol/messages.hpp"

namespace craneassist::server {

struct ControlSnapshot;

class FleetTelemetry {
 public:
  // `dashboard_url`: the online message's link to this crane's dashboard. Throws
  // fleet::ConfigError when the password file cannot be read.
  FleetTelemetry(const fleet::FleetConfig& config, const std::string& version, const std::string& dashboard_url);
  ~FleetTelemetry();
  FleetTelemetry(const FleetTelemetry&) = delete;
  FleetTelemetry& operator=(const FleetTelemetry&) = delete;

  void start();
  // The last events and status, then offline ("shutdown"), waiting at most offline_wait_s.
  void stop(double offline_wait_s = 1.0);

  // The control thread, once per cycle: the pointer kept, the cycle's events queued.
  void snapshot(const std::shared_ptr<const ControlSnapshot>& snap);
  // Any thread: an event that is not in a snapshot (the hub's client events).
  void event(const protocol::Event& e);
  // Any thread: who holds authority now (the network's to tell; empty: nobody).
  void authorityHolder(const std::string& session);

  fleet::PublisherStats stats() const;
  const std::string& run() const { return run_; }

  // The payloads (fleet/README.md), for the publisher's thread and the tests.
  struct LastStop {
    std::string code, text;
    double utc = 0;
  };
  static std::string statusPayload(const std::string& crane_id, const ControlSnapshot& snap, std::uint64_t seq, double utc,
                                   const std::optional<LastStop>& last_stop, const std::string& authority_holder);
  static std::string eventPayload(const std::string& crane_id, const std::string& run, std::uint64_t seq, double utc,
                                  const protocol::Event& e);
  static std::string healthPayload(const std::string& crane_id, const ControlSnapshot* latest,
                                   const fleet::PublisherStats& stats, double utc);

 private:
  void produce();  // the publisher's thread

  fleet::FleetConfig config_;
  std::string run_;  // this process's run id: its start, UTC in ns
  std::unique_ptr<fleet::MqttPublisher> publisher_;

  mutable std::mutex mutex_;  // held only to swap or append
  std::shared_ptr<const ControlSnapshot> latest_;
  std::vector<protocol::Event> pending_;
  std::string holder_;
  std::uint64_t queue_lost_ = 0;

  // The publisher's thread only.
  std::vector<protocol::Event> taken_;
  std::uint64_t event_seq_ = 0, status_seq_ = 0;
  std::optional<LastStop> last_stop_;
  double next_status_ = 0, next_health_ = 0;  // service time
};

}  // namespace craneassist::server
