// A subscriber for the tests and `bench fleet` (libmosquitto's own thread, its automatic reconnect): every
// message it receives, in order, with the topic and the retain flag.
#pragma once

#include <chrono>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

struct mosquitto;

namespace craneassist::fleet::local {

struct Received {
  std::string topic;
  nlohmann::json payload;
  bool retained = false;
  double at_s = 0;  // steady clock, s
};

struct SubscriberOptions {
  int port = 0;
  std::string client_id;      // empty: a random one
  bool clean_session = true;  // false: a persistent session (QoS 1 queued by the broker while away)
  std::string username, password;
  std::string ca_file;        // TLS when set
  std::vector<std::string> topics = {"craneassist/#"};
  int qos = 1;
};

double steadyNow();

class Subscriber {
 public:
  explicit Subscriber(SubscriberOptions options);
  ~Subscriber();
  Subscriber(const Subscriber&) = delete;
  Subscriber& operator=(const Subscriber&) = delete;

  std::vector<Received> messages() const;
  std::vector<Received> on(const std::string& topic) const;
  // Waits until `done` holds over the messages so far, at most `timeout_s`; its last answer.
  bool waitUntil(const std::function<bool(const std::vector<Received>&)>& done, double timeout_s) const;
  bool waitConnected(double timeout_s) const;
  int lastConnack() const;

 private:
  SubscriberOptions options_;
  mosquitto* m_ = nullptr;
  mutable std::mutex mutex_;
  mutable std::condition_variable changed_;
  std::vector<Received> received_;
  bool connected_ = false;
  int connack_ = -1;
};

}  // namespace craneassist::fleet::local
