#include "fleet/mqtt_publisher.hpp"

#include <algorithm>
#include <chrono>
#include <ctime>
#include <random>

#include <mosquitto.h>
#include <nlohmann/json.hpp>

namespace craneassist::fleet {

namespace {

constexpr int kLoopTimeoutMs = 25;  // one turn of the thread when nothing arrives

double utcNow() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}
double monotonicNow() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

void initLibraryOnce() {
  static std::once_flag once;
  std::call_once(once, [] { mosquitto_lib_init(); });
}

}  // namespace

struct MqttPublisher::Session {
  MqttPublisher* publisher = nullptr;
  mosquitto* m = nullptr;
  bool connack = false;   // CONNACK with success
  bool refused = false;   // CONNACK with a refusal
  bool lost = false;      // on_disconnect
  bool online_due = false;  // CONNACK received, the online message not yet published
  int offline_mid = -1;
  bool offline_acked = false;
  ~Session() {
    if (m) mosquitto_destroy(m);
  }
};

MqttPublisher::MqttPublisher(const FleetConfig& config, Identity identity)
    : config_(config), identity_(std::move(identity)) {
  if (!config_.password_file.empty()) password_ = readPasswordFile(config_.password_file, "fleet.password_file");
  topic_online_ = config_.topic("online");
  topic_status_ = config_.topic("status");
  topic_health_ = config_.topic("health");
  topic_events_ = config_.topic("events");
  initLibraryOnce();
}

MqttPublisher::~MqttPublisher() { stop(); }

void MqttPublisher::start() {
  if (started_) return;
  started_ = true;
  thread_ = std::thread([this] { run(); });
}

void MqttPublisher::stop(double offline_wait_s) {
  if (!started_ || stopped_) return;
  stopped_ = true;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
    offline_wait_s_ = offline_wait_s;
  }
  wake_.notify_all();
  thread_.join();
}

void MqttPublisher::status(std::string json) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (status_) ++stats_.telemetry_dropped;
  status_ = std::move(json);
}

void MqttPublisher::health(std::string json) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (health_) ++stats_.telemetry_dropped;
  health_ = std::move(json);
}

void MqttPublisher::event(std::string json) {
  std::lock_guard<std::mutex> lock(mutex_);
  hold_.push_back(HeldEvent{next_key_++, std::move(json)});
  if (hold_.size() > config_.event_hold) {
    hold_.pop_front();
    ++stats_.events_lost;
  }
}

PublisherStats MqttPublisher::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  PublisherStats s = stats_;
  s.events_held = hold_.size();
  s.publisher_cpu_s = cpu_s_.load();
  return s;
}

void MqttPublisher::updateCpu() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  cpu_s_.store(static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec));
}

void MqttPublisher::run() {
  std::mt19937 random(std::random_device{}());
  std::uniform_real_distribution<double> jitter(0.8, 1.0);
  double backoff = config_.reconnect_min_s;
  for (;;) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (stopping_) break;
    }
    if (serve()) backoff = config_.reconnect_min_s;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (stopping_) break;
    }
    waitFor(std::max(config_.reconnect_min_s, backoff * jitter(random)));
    backoff = std::min(2 * backoff, config_.reconnect_max_s);
  }
  updateCpu();
}

void MqttPublisher::waitFor(double seconds) {
  const double until = monotonicNow() + seconds;
  for (;;) {
    if (produce_) produce_();
    updateCpu();
    const double left = until - monotonicNow();
    std::unique_lock<std::mutex> lock(mutex_);
    if (stopping_ || left <= 0) return;
    wake_.wait_for(lock, std::chrono::duration<double>(std::min(left, kLoopTimeoutMs * 1e-3)));
  }
}

bool MqttPublisher::serve() {
  Session s;
  s.publisher = this;
  s.m = mosquitto_new(config_.clientId().c_str(), true, &s);
  if (!s.m) {
    if (log_) log_(true, "mosquitto_new failed");
    return false;
  }
  mosquitto_int_option(s.m, MOSQ_OPT_PROTOCOL_VERSION, MQTT_PROTOCOL_V311);
  mosquitto_int_option(s.m, MOSQ_OPT_TCP_NODELAY, 1);
  mosquitto_connect_callback_set(s.m, [](mosquitto*, void* obj, int rc) {
    auto* session = static_cast<Session*>(obj);
    session->publisher->onConnect(*session, rc);
  });
  mosquitto_disconnect_callback_set(s.m, [](mosquitto*, void* obj, int) { static_cast<Session*>(obj)->lost = true; });
  mosquitto_publish_callback_set(s.m, [](mosquitto*, void* obj, int mid) {
    auto* session = static_cast<Session*>(obj);
    session->publisher->onPublish(*session, mid);
  });
  const std::string will = nlohmann::json({{"crane_id", config_.crane_id}, {"online", false}, {"reason", "connection_lost"}}).dump();
  int rc = mosquitto_will_set(s.m, topic_online_.c_str(), static_cast<int>(will.size()), will.data(), 1, true);
  if (rc == MOSQ_ERR_SUCCESS) {
    rc = mosquitto_username_pw_set(s.m, config_.user().c_str(), password_.empty() ? nullptr : password_.c_str());
  }
  if (rc == MOSQ_ERR_SUCCESS && config_.tls.enabled) {
    rc = mosquitto_tls_set(s.m, config_.tls.ca_file.c_str(), nullptr,
                           config_.tls.cert_file.empty() ? nullptr : config_.tls.cert_file.c_str(),
                           config_.tls.key_file.empty() ? nullptr : config_.tls.key_file.c_str(), nullptr);
  }
  if (rc != MOSQ_ERR_SUCCESS) {
    if (log_) log_(true, std::string("fleet: cannot set up the MQTT client: ") + mosquitto_strerror(rc));
    return false;
  }
  rc = mosquitto_connect_async(s.m, config_.host.c_str(), config_.port, config_.keepalive_s);
  const double give_up = monotonicNow() + std::max(2.0, 1.5 * config_.keepalive_s);
  while (rc == MOSQ_ERR_SUCCESS && !s.lost && !s.refused) {
    if (produce_) produce_();
    updateCpu();
    bool stopping;
    double deadline;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stopping = stopping_;
      deadline = offline_wait_s_;
    }
    if (stopping) {
      shutdownOn(s, monotonicNow() + deadline);
      break;
    }
    if (s.connack) {
      if (s.online_due) {
        s.online_due = false;
        publishOnline(s);
      }
      flush(s);
    } else if (monotonicNow() > give_up) {
      if (log_ && !outage_told_) log_(true, "fleet: no CONNACK from " + config_.host + ":" + std::to_string(config_.port) + " in time");
      outage_told_ = true;
      break;
    }
    rc = mosquitto_loop(s.m, kLoopTimeoutMs, 1);
  }
  if (rc != MOSQ_ERR_SUCCESS && log_ && !s.connack && !outage_told_) {
    outage_told_ = true;
    log_(true, "fleet: cannot reach " + config_.host + ":" + std::to_string(config_.port) + ": " + mosquitto_strerror(rc));
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (stats_.connected && log_ && !stopping_) log_(true, "fleet: connection to the broker lost");
    stats_.connected = false;
  }
  return s.connack;
}

void MqttPublisher::onConnect(Session& s, int rc) {
  if (rc != 0) {
    s.refused = true;
    if (log_) log_(true, std::string("fleet: the broker refused the connection: ") + mosquitto_connack_string(rc));
    return;
  }
  s.connack = true;
  outage_told_ = false;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    ++stats_.connects;
    if (stats_.connects > 1) ++stats_.reconnects;
    stats_.connected = true;
    stats_.last_connect_utc = utcNow();
    // A new connection: every held event is sent again, oldest first.
    for (HeldEvent& e : hold_) {
      e.sent = false;
      e.mid = -1;
    }
  }
  if (log_) log_(false, "fleet: connected to " + config_.host + ":" + std::to_string(config_.port) + " as " + config_.user());
  // Published by serve() once the callback has returned: publishing from inside a
  // libmosquitto callback takes the handle's mutexes in another order than anywhere else.
  s.online_due = true;
}

void MqttPublisher::publishOnline(Session& s) {
  const std::string online = nlohmann::json({{"crane_id", config_.crane_id},
                                             {"online", true},
                                             {"utc", utcNow()},
                                             {"version", identity_.version},
                                             {"dashboard", identity_.dashboard}})
                                 .dump();
  mosquitto_publish(s.m, nullptr, topic_online_.c_str(), static_cast<int>(online.size()), online.data(), 1, true);
}

void MqttPublisher::flush(Session& s) {
  // A socket still busy with earlier packets takes no new telemetry: the slots keep only
  // the latest, so what the broker cannot take is dropped here, oldest first.
  const bool busy = mosquitto_want_write(s.m);
  std::optional<std::string> status, health;
  std::vector<std::pair<std::uint64_t, std::string>> events;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!busy) {
      status.swap(status_);
      health.swap(health_);
    }
    for (HeldEvent& e : hold_) {
      if (e.sent) continue;
      e.sent = true;
      events.emplace_back(e.key, e.payload);
    }
  }
  std::uint64_t telemetry = 0;
  for (const auto* t : {&status, &health}) {
    if (!*t) continue;
    const std::string& topic = t == &status ? topic_status_ : topic_health_;
    if (mosquitto_publish(s.m, nullptr, topic.c_str(), static_cast<int>((*t)->size()), (*t)->data(), 0, true) ==
        MOSQ_ERR_SUCCESS) {
      ++telemetry;
    }
  }
  std::vector<std::pair<std::uint64_t, int>> mids;
  for (const auto& [key, payload] : events) {
    int mid = -1;
    mosquitto_publish(s.m, &mid, topic_events_.c_str(), static_cast<int>(payload.size()), payload.data(), 1, false);
    mids.emplace_back(key, mid);
  }
  if (telemetry == 0 && mids.empty()) return;
  std::lock_guard<std::mutex> lock(mutex_);
  stats_.telemetry_sent += telemetry;
  // Keys increase along the hold; an entry dropped meanwhile (a full hold) is simply absent.
  auto it = hold_.begin();
  for (const auto& [key, mid] : mids) {
    it = std::lower_bound(it, hold_.end(), key, [](const HeldEvent& e, std::uint64_t k) { return e.key < k; });
    if (it != hold_.end() && it->key == key) it->mid = mid;
  }
}

void MqttPublisher::onPublish(Session& s, int mid) {
  if (mid == s.offline_mid) {
    s.offline_acked = true;
    return;
  }
  std::lock_guard<std::mutex> lock(mutex_);
  for (auto it = hold_.begin(); it != hold_.end(); ++it) {
    if (it->sent && it->mid == mid) {
      hold_.erase(it);
      ++stats_.events_acked;
      return;
    }
  }
}

void MqttPublisher::shutdownOn(Session& s, double deadline_s) {
  if (!s.connack) return;
  flush(s);
  const std::string offline =
      nlohmann::json({{"crane_id", config_.crane_id}, {"online", false}, {"reason", "shutdown"}, {"utc", utcNow()}}).dump();
  mosquitto_publish(s.m, &s.offline_mid, topic_online_.c_str(), static_cast<int>(offline.size()), offline.data(), 1, true);
  for (;;) {
    bool held;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      held = !hold_.empty();
    }
    if ((s.offline_acked && !held) || s.lost || monotonicNow() > deadline_s) break;
    if (mosquitto_loop(s.m, kLoopTimeoutMs, 1) != MOSQ_ERR_SUCCESS) break;
  }
  if (!s.offline_acked && log_) log_(true, "fleet: the offline message was not acknowledged in time");
  mosquitto_disconnect(s.m);
  mosquitto_loop(s.m, kLoopTimeoutMs, 1);
}

}  // namespace craneassist::fleet
