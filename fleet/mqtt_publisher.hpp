// One crane's MQTT publisher (libmosquitto): a thread of its own owns the mosquitto handle;
// callers only push payloads into bounded queues under a short mutex, so publishing never
// blocks the control loop or the network thread.
//
//  - telemetry (status, health): one latest-only slot each. A payload that replaces one
//    not yet sent (broker away, or the socket still busy with the last) is counted in
//    telemetry_dropped. Published retained, QoS 0.
//  - events: an ordered hold of at most event_hold payloads, each kept until the broker's
//    PUBACK (QoS 1). After a reconnect the hold is sent again, oldest first; past the bound
//    the oldest is dropped and counted in events_lost.
//  - online: retained, QoS 1, on every connect; the last will (set before each connect)
//    says offline with "connection_lost"; stop() publishes offline with "shutdown" and
//    waits (at most offline_wait_s) for its PUBACK and for the held events.
//
// A lost connection, a refused one, or one with no CONNACK within 1.5 keepalives is given
// up and tried again after a wait doubling from reconnect_min_s to reconnect_max_s (with
// jitter; back to the minimum after a CONNACK). Each attempt is a fresh mosquitto handle:
// what was in flight is resent from the hold, never from the library's own queues.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "fleet/fleet_config.hpp"

namespace craneassist::fleet {

struct PublisherStats {
  std::uint64_t telemetry_dropped = 0;  // status or health payloads replaced before they were sent
  std::uint64_t events_held = 0;        // now: events waiting for their PUBACK
  std::uint64_t events_lost = 0;        // events dropped from a full hold
  std::uint64_t events_acked = 0;       // events the broker has acknowledged
  std::uint64_t telemetry_sent = 0;     // status and health payloads handed to the socket
  std::uint64_t connects = 0;           // CONNACKs received
  std::uint64_t reconnects = 0;         // CONNACKs after the first
  bool connected = false;
  double publisher_cpu_s = 0;           // the publisher thread's CPU time so far
  double last_connect_utc = 0;          // when the latest CONNACK arrived (0: never)
};

class MqttPublisher {
 public:
  // The online message's fields besides crane_id, online and utc.
  struct Identity {
    std::string version;
    std::string dashboard;
  };
  // Throws ConfigError when the password file cannot be read.
  MqttPublisher(const FleetConfig& config, Identity identity);
  ~MqttPublisher();  // stop()
  MqttPublisher(const MqttPublisher&) = delete;
  MqttPublisher& operator=(const MqttPublisher&) = delete;

  // Called on the publisher's thread before each turn (about every 25 ms, connected or
  // not): a producer encodes there what its callers handed over cheaply. Before start().
  void setProducer(std::function<void()> produce) { produce_ = std::move(produce); }
  // Where the connection's changes are told (connected, lost, refused: once per outage).
  // Called on the publisher's thread. Before start(); default: none.
  void setLogger(std::function<void(bool warning, const std::string& text)> log) { log_ = std::move(log); }
  void start();
  // Publishes offline ("shutdown"), waits for its PUBACK and the held events at most
  // offline_wait_s, disconnects and joins the thread. Idempotent.
  void stop(double offline_wait_s = 1.0);

  // Any thread, never blocking beyond a short mutex.
  void status(std::string json);
  void health(std::string json);
  void event(std::string json);

  PublisherStats stats() const;

 private:
  struct Session;  // one connection attempt's mosquitto handle
  struct HeldEvent {
    std::uint64_t key = 0;  // increasing along the hold
    std::string payload;
    bool sent = false;      // handed to the current connection
    int mid = -1;           // its message id there
  };

  void run();
  // One connection attempt, served until it is lost or stop() is asked. True when it got a CONNACK.
  bool serve();
  void flush(Session& s);
  void shutdownOn(Session& s, double deadline_s);
  void waitFor(double seconds);
  void publishOnline(Session& s);
  void onConnect(Session& s, int rc);
  void onPublish(Session& s, int mid);
  void updateCpu();

  FleetConfig config_;
  Identity identity_;
  std::string password_;
  std::string topic_online_, topic_status_, topic_health_, topic_events_;
  std::function<void()> produce_;
  std::function<void(bool, const std::string&)> log_;
  std::atomic<double> cpu_s_{0};

  mutable std::mutex mutex_;  // guards what follows up to the thread (held only to push, swap or mark)
  std::condition_variable wake_;
  std::optional<std::string> status_, health_;
  std::deque<HeldEvent> hold_;
  std::uint64_t next_key_ = 1;
  PublisherStats stats_;
  bool stopping_ = false;
  double offline_wait_s_ = 1.0;

  bool outage_told_ = false;  // the thread's: a failed attempt is logged once per outage
  std::thread thread_;
  bool started_ = false, stopped_ = false;
};

}  // namespace craneassist::fleet
