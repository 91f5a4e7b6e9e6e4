#include "fleet/local/subscriber.hpp"

#include <random>
#include <stdexcept>

#include <mosquitto.h>

namespace craneassist::fleet::local {

double steadyNow() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

Subscriber::Subscriber(SubscriberOptions options) : options_(std::move(options)) {
  mosquitto_lib_init();
  if (options_.client_id.empty()) options_.client_id = "test-sub-" + std::to_string(std::random_device{}());
  m_ = mosquitto_new(options_.client_id.c_str(), options_.clean_session, this);
  if (!m_) throw std::runtime_error("mosquitto_new failed");
  if (!options_.username.empty()) {
    mosquitto_username_pw_set(m_, options_.username.c_str(), options_.password.empty() ? nullptr : options_.password.c_str());
  }
  if (!options_.ca_file.empty()) mosquitto_tls_set(m_, options_.ca_file.c_str(), nullptr, nullptr, nullptr, nullptr);
  mosquitto_reconnect_delay_set(m_, 1, 1, false);
  mosquitto_connect_callback_set(m_, [](mosquitto* m, void* obj, int rc) {
    auto* self = static_cast<Subscriber*>(obj);
    if (rc == 0) {
      for (const std::string& t : self->options_.topics) mosquitto_subscribe(m, nullptr, t.c_str(), self->options_.qos);
    }
    std::lock_guard<std::mutex> lock(self->mutex_);
    self->connected_ = rc == 0;
    self->connack_ = rc;
    self->changed_.notify_all();
  });
  mosquitto_disconnect_callback_set(m_, [](mosquitto*, void* obj, int) {
    auto* self = static_cast<Subscriber*>(obj);
    std::lock_guard<std::mutex> lock(self->mutex_);
    self->connected_ = false;
  });
  mosquitto_message_callback_set(m_, [](mosquitto*, void* obj, const mosquitto_message* msg) {
    auto* self = static_cast<Subscriber*>(obj);
    Received r;
    r.topic = msg->topic;
    r.payload = nlohmann::json::parse(static_cast<const char*>(msg->payload),
                                      static_cast<const char*>(msg->payload) + msg->payloadlen, nullptr, false);
    r.retained = msg->retain;
    r.at_s = steadyNow();
    std::lock_guard<std::mutex> lock(self->mutex_);
    self->received_.push_back(std::move(r));
    self->changed_.notify_all();
  });
  mosquitto_connect_async(m_, "127.0.0.1", options_.port, 5);
  mosquitto_loop_start(m_);
}

Subscriber::~Subscriber() {
  // A disconnect ends the library's loop thread by itself; forcing it (pthread_cancel)
  // could leave one of the handle's mutexes locked for mosquitto_destroy (TSan saw it).
  mosquitto_disconnect(m_);
  mosquitto_loop_stop(m_, false);
  mosquitto_destroy(m_);
}

std::vector<Received> Subscriber::messages() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return received_;
}

std::vector<Received> Subscriber::on(const std::string& topic) const {
  std::vector<Received> out;
  for (Received& r : messages()) {
    if (r.topic == topic) out.push_back(std::move(r));
  }
  return out;
}

bool Subscriber::waitUntil(const std::function<bool(const std::vector<Received>&)>& done, double timeout_s) const {
  std::unique_lock<std::mutex> lock(mutex_);
  return changed_.wait_for(lock, std::chrono::duration<double>(timeout_s), [&] { return done(received_); });
}

bool Subscriber::waitConnected(double timeout_s) const {
  std::unique_lock<std::mutex> lock(mutex_);
  return changed_.wait_for(lock, std::chrono::duration<double>(timeout_s), [&] { return connected_; });
}

int Subscriber::lastConnack() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return connack_;
}

}  // namespace craneassist::fleet::local
