#include "server/fleet_telemetry.hpp"

#include <chrono>
#include <cmath>

#include <nlohmann/json.hpp>

#include "server/blackbox.hpp"
#include "server/clock.hpp"
#include "server/control_loop.hpp"
#include "server/log.hpp"

namespace craneassist::server {

namespace {

using ojson = nlohmann::ordered_json;

ojson finiteOrNull(double x) { return std::isfinite(x) ? ojson(x) : ojson(nullptr); }

}  // namespace

FleetTelemetry::FleetTelemetry(const fleet::FleetConfig& config, const std::string& version, const std::string& dashboard_url)
    : config_(config) {
  run_ = std::to_string(std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch()).count());
  publisher_ = std::make_unique<fleet::MqttPublisher>(config_, fleet::MqttPublisher::Identity{version, dashboard_url});
  publisher_->setProducer([this] { produce(); });
  publisher_->setLogger([](bool warning, const std::string& text) {
    log::write(warning ? log::kWarning : log::kInfo, "fleet", "%s", text.c_str());
  });
}

FleetTelemetry::~FleetTelemetry() { stop(); }

void FleetTelemetry::start() {
  log::write(log::kInfo, "fleet", "publishing as %s to %s:%d%s (run %s)", config_.crane_id.c_str(), config_.host.c_str(),
             config_.port, config_.tls.enabled ? " over TLS" : "", run_.c_str());
  next_status_ = next_health_ = serviceTime();
  publisher_->start();
}

void FleetTelemetry::stop(double offline_wait_s) { publisher_->stop(offline_wait_s); }

void FleetTelemetry::snapshot(const std::shared_ptr<const ControlSnapshot>& snap) {
  std::lock_guard<std::mutex> lock(mutex_);
  latest_ = snap;
  for (const protocol::Event& e : snap->events) pending_.push_back(e);
  if (pending_.size() > config_.event_hold) {
    const std::size_t extra = pending_.size() - config_.event_hold;
    pending_.erase(pending_.begin(), pending_.begin() + static_cast<std::ptrdiff_t>(extra));
    queue_lost_ += extra;
  }
}

void FleetTelemetry::event(const protocol::Event& e) {
  std::lock_guard<std::mutex> lock(mutex_);
  pending_.push_back(e);
  if (pending_.size() > config_.event_hold) {
    pending_.erase(pending_.begin());
    ++queue_lost_;
  }
}

void FleetTelemetry::authorityHolder(const std::string& session) {
  std::lock_guard<std::mutex> lock(mutex_);
  holder_ = session;
}

fleet::PublisherStats FleetTelemetry::stats() const {
  fleet::PublisherStats s = publisher_->stats();
  std::lock_guard<std::mutex> lock(mutex_);
  s.events_lost += queue_lost_;
  return s;
}

void FleetTelemetry::produce() {
  std::shared_ptr<const ControlSnapshot> latest;
  std::string holder;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    latest = latest_;
    holder = holder_;
    taken_.swap(pending_);
  }
  const double now = serviceTime(), utc = utcNow();
  for (const protocol::Event& e : taken_) {
    const double event_utc = utc - (now - e.time);
    if (e.kind == "stop") last_stop_ = LastStop{e.code, e.text, event_utc};
    publisher_->event(eventPayload(config_.crane_id, run_, ++event_seq_, event_utc, e));
  }
  taken_.clear();
  if (latest && now >= next_status_) {
    // On a grid of 1 / status_hz; a late turn does not shift the ones after it.
    const double period = 1.0 / config_.status_hz;
    next_status_ = std::max(next_status_ + period, now - period / 2);
    try {
      publisher_->status(statusPayload(config_.crane_id, *latest, ++status_seq_, utc, last_stop_, holder));
    } catch (const std::exception& e) {
      log::write(log::kError, "fleet", "status not published: %s", e.what());
    }
  }
  if (now >= next_health_) {
    next_health_ = std::max(next_health_ + config_.health_period_s, now - config_.health_period_s / 2);
    publisher_->health(healthPayload(config_.crane_id, latest.get(), stats(), utc));
  }
}

std::string FleetTelemetry::statusPayload(const std::string& crane_id, const ControlSnapshot& snap, std::uint64_t seq, double utc,
                                          const std::optional<LastStop>& last_stop, const std::string& authority_holder) {
  const protocol::Status& s = snap.status;
  ojson j;
  j["crane_id"] = crane_id;
  j["utc"] = utc;
  j["seq"] = seq;
  j["state"] = s.state;
  j["mode"] = s.mode;
  j["stop_reason"] = s.stop_reason ? ojson(s.stop_reason->code) : ojson(nullptr);
  j["stop_text"] = s.stop_reason ? s.stop_reason->text : "";
  j["last_stop"] = last_stop ? ojson({{"code", last_stop->code}, {"text", last_stop->text}, {"utc", last_stop->utc}}) : ojson(nullptr);
  j["authority_holder"] = authority_holder.empty() ? ojson(nullptr) : ojson(authority_holder);
  j["clearance_m"] = ojson::array();
  for (const double c : s.clearance) j["clearance_m"].push_back(finiteOrNull(c));
  j["gripper"] = ojson::array({finiteOrNull(s.gripper.x), finiteOrNull(s.gripper.y), finiteOrNull(s.gripper.z),
                               finiteOrNull(s.gripper.yaw)});
  j["map_age_s"] = finiteOrNull(s.map_age);
  j["loop_overruns"] = s.loop_overruns;
  return j.dump();
}

std::string FleetTelemetry::eventPayload(const std::string& crane_id, const std::string& run, std::uint64_t seq, double utc,
                                         const protocol::Event& e) {
  ojson j;
  j["crane_id"] = crane_id;
  j["run"] = run;
  j["seq"] = seq;
  j["utc"] = utc;
  j["time"] = e.time;
  j["kind"] = e.kind;
  j["text"] = e.text;
  j["code"] = e.code;
  j["session"] = e.session;
  return j.dump();
}

std::string FleetTelemetry::healthPayload(const std::string& crane_id, const ControlSnapshot* latest,
                                          const fleet::PublisherStats& stats, double utc) {
  // The service's /health without details (net::Hub::health(false)), and the publisher's counters.
  ojson j;
  j["crane_id"] = crane_id;
  j["utc"] = utc;
  j["ok"] = latest != nullptr;
  j["state"] = latest ? latest->status.state : "starting";
  j["protocol"] = protocol::kVersion;
  j["fleet"] = {{"telemetry_dropped", stats.telemetry_dropped},
                {"events_held", stats.events_held},
                {"events_lost", stats.events_lost},
                {"reconnects", stats.reconnects},
                {"publisher_cpu_s", stats.publisher_cpu_s}};
  return j.dump();
}

}  // namespace craneassist::server
