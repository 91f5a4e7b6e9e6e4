#include "server/net/foxglove_hub.hpp"

#include <algorithm>
#include <chrono>
#include <ctime>
#include <cmath>

#include <boost/asio/post.hpp>
#include <nlohmann/json.hpp>

#include "control/crane/parameters.hpp"
#include "server/clock.hpp"
#include "server/foxglove_messages.hpp"
#include "server/log.hpp"
#include "server/perception_worker.hpp"

namespace craneassist::server::net {

namespace {

// This thread's CPU time, s: the cost of its own work, whatever else runs on the cores.
double threadCpuS() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}


using json = nlohmann::json;

constexpr std::size_t kMaxSubscriptions = 64;  // per connection
constexpr foxglove::Rgba kHorizonColour{0.95, 0.25, 0.85, 1.0};
constexpr foxglove::Rgba kReferenceColour{0.20, 0.85, 0.95, 0.9};

std::uint64_t toNs(double utc) { return static_cast<std::uint64_t>(std::llround(std::max(utc, 0.0) * 1e9)); }

std::string protocolSchema(const char* type) { return std::string(protocol::schemaText(type)); }

}  // namespace

const std::vector<FoxgloveHub::ChannelInfo>& FoxgloveHub::channels() {
  static const std::vector<ChannelInfo> c = {
      {"", "", "", false},  // ids start at 1
      {"/joint_states", "foxglove.JointStates", foxglove::jointStatesSchema(), false},
      {"/tf", "foxglove.FrameTransforms", foxglove::frameTransformsSchema(), false},
      {"/status", "craneassist.status", protocolSchema("status"), false},
      {"/events", "craneassist.event", protocolSchema("event"), true},
      {"/log", "foxglove.Log", foxglove::logSchema(), true},
      {"/crane", "foxglove.SceneUpdate", foxglove::sceneUpdateSchema(), false},
      {"/horizon", "foxglove.SceneUpdate", foxglove::sceneUpdateSchema(), false},
      {"/reference", "foxglove.SceneUpdate", foxglove::sceneUpdateSchema(), false},
      {"/lidar/points", "foxglove.PointCloud", foxglove::pointCloudSchema(), false},
      {"/edf_slice", "foxglove.Grid", foxglove::gridSchema(), false},
  };
  return c;
}

FoxgloveHub::FoxgloveHub(const NetworkContext& ctx, boost::asio::io_context& ioc, NetworkStats& stats, Admission& admission)
    : ctx_(ctx), ioc_(ioc), stats_(stats), admission_(admission), poster_(std::make_shared<Poster>()) {
  for (const protocol::JointDescription& j : ctx_.welcome.crane.joints) joint_names_.push_back(j.name);
  poster_->ioc = &ioc_;
  poster_->hub = this;
  if (ctx_.foxglove) {
    ctx_.foxglove->setSink([poster = poster_](FoxgloveLive::Kind kind, double utc, std::string payload) {
      std::lock_guard lock(poster->m);
      if (!poster->ioc) return;
      boost::asio::post(*poster->ioc, [poster, kind, utc, payload = std::move(payload)]() mutable {
        FoxgloveHub* hub = nullptr;
        {
          std::lock_guard inner(poster->m);
          hub = poster->hub;
        }
        if (hub) hub->live(kind, utc, std::move(payload));  // the network thread, where the hub lives
      });
    });
  }
}

FoxgloveHub::~FoxgloveHub() {
  if (ctx_.foxglove) {
    ctx_.foxglove->setSink({});
    ctx_.foxglove->want(false, false);
  }
  std::lock_guard lock(poster_->m);
  poster_->ioc = nullptr;
  poster_->hub = nullptr;
}

void FoxgloveHub::opened(const std::shared_ptr<FoxgloveSession>& s) {
  sessions_[s->id] = s;
  log::write(log::kInfo, "network", "%s (%s): Foxglove connected", s->name.c_str(), s->peer.c_str());
  json info = {{"op", "serverInfo"},
               {"name", ctx_.welcome.server + " (" + ctx_.welcome.crane.name + ", " + ctx_.welcome.backend + ")"},
               {"capabilities", json::array()},
               {"metadata", {{"crane", ctx_.welcome.crane.name}, {"backend", ctx_.welcome.backend}, {"read_only", "true"}}},
               {"sessionId", std::to_string(toNs(utcNow()))}};
  s->sendText(makeText(info.dump()));
  json list = json::array();
  const auto& all = channels();
  for (std::uint32_t id = kJointStates; id < kChannelEnd; ++id) {
    if (id == kPoints && ctx_.config.foxglove.cloud_hz <= 0) continue;
    if (id == kEdfSlice && ctx_.config.foxglove.edf_hz <= 0) continue;
    list.push_back({{"id", id}, {"topic", all[id].topic}, {"encoding", "json"}, {"schemaName", all[id].schema_name},
                    {"schema", all[id].schema}, {"schemaEncoding", "jsonschema"}});
  }
  s->sendText(makeText(json{{"op", "advertise"}, {"channels", std::move(list)}}.dump()));
}

void FoxgloveHub::closed(FoxgloveSession& s) {
  if (s.ticket != 0) admission_.leave(s.ticket);
  s.ticket = 0;
  if (sessions_.erase(s.id) > 0) {
    log::write(log::kInfo, "network", "%s (%s): Foxglove disconnected", s.name.c_str(), s.peer.c_str());
  }
  s.subscriptions.clear();
  recount();
}

void FoxgloveHub::status(FoxgloveSession& s, int level, const std::string& message) {
  s.sendText(makeText(json{{"op", "status"}, {"level", level}, {"message", message}}.dump()));
}

void FoxgloveHub::message(FoxgloveSession& s, const std::string& text, bool binary) {
  ++stats_.frames_in;
  if (binary) {
    status(s, 2, "This server is read-only: it takes no client messages, services or assets.");
    return;
  }
  const json j = json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.is_object() || !j.contains("op") || !j["op"].is_string()) {
    status(s, 2, "A text message must be a JSON object with a string field \"op\".");
    return;
  }
  const std::string op = j["op"].get<std::string>();
  if (op == "subscribe") {
    subscribe(s, j);
  } else if (op == "unsubscribe") {
    unsubscribe(s, j);
  } else {
    status(s, 1, "This server is read-only: \"" + op.substr(0, 40) + "\" is not supported.");
  }
}

void FoxgloveHub::subscribe(FoxgloveSession& s, const json& j) {
  if (!j.contains("subscriptions") || !j["subscriptions"].is_array()) {
    status(s, 2, "subscribe: \"subscriptions\" must be an array.");
    return;
  }
  std::vector<std::pair<std::uint32_t, std::uint32_t>> added;
  for (const json& sub : j["subscriptions"]) {
    if (!sub.is_object() || !sub.contains("id") || !sub.contains("channelId") || !sub["id"].is_number_unsigned() ||
        !sub["channelId"].is_number_unsigned()) {
      status(s, 2, "subscribe: each subscription needs unsigned \"id\" and \"channelId\".");
      continue;
    }
    const std::uint64_t id = sub["id"].get<std::uint64_t>(), channel = sub["channelId"].get<std::uint64_t>();
    if (id > 0xffffffffULL || channel < kJointStates || channel >= kChannelEnd) {
      status(s, 2, "subscribe: no channel " + std::to_string(channel) + ".");
      continue;
    }
    if (s.subscriptions.count(static_cast<std::uint32_t>(id)) > 0) {
      status(s, 2, "subscribe: subscription id " + std::to_string(id) + " is in use.");
      continue;
    }
    if (s.subscriptions.size() >= kMaxSubscriptions) {
      status(s, 2, "subscribe: at most " + std::to_string(kMaxSubscriptions) + " subscriptions per connection.");
      break;
    }
    s.subscriptions[static_cast<std::uint32_t>(id)] = static_cast<std::uint32_t>(channel);
    added.emplace_back(static_cast<std::uint32_t>(id), static_cast<std::uint32_t>(channel));
  }
  recount();
  // The plan is sent when it changes: a new subscriber gets the one being followed now.
  for (const auto& [id, channel] : added) {
    if (channel != kReference) continue;
    if (const Text t = referenceText()) s.sendLatest(id, reference_ns_, t);
  }
}

void FoxgloveHub::unsubscribe(FoxgloveSession& s, const json& j) {
  if (!j.contains("subscriptionIds") || !j["subscriptionIds"].is_array()) {
    status(s, 2, "unsubscribe: \"subscriptionIds\" must be an array.");
    return;
  }
  for (const json& id : j["subscriptionIds"]) {
    if (id.is_number_unsigned()) s.subscriptions.erase(static_cast<std::uint32_t>(id.get<std::uint64_t>()));
  }
  recount();
}

void FoxgloveHub::recount() {
  subscribers_.fill(0);
  for (const auto& [id, weak] : sessions_) {
    if (const auto s = weak.lock()) {
      for (const auto& [sub, channel] : s->subscriptions) ++subscribers_[channel];
    }
  }
  if (ctx_.foxglove) ctx_.foxglove->want(wanted(kPoints), wanted(kEdfSlice));
}

void FoxgloveHub::publish(Channel c, std::uint64_t ns, const Text& payload) {
  const bool queued = channels()[c].queued;
  for (const auto& [id, weak] : sessions_) {
    const auto s = weak.lock();
    if (!s || s->finished()) continue;
    for (const auto& [sub, channel] : s->subscriptions) {
      if (channel != c) continue;
      if (queued) {
        s->sendQueued(sub, ns, payload);
      } else {
        s->sendLatest(sub, ns, payload);
      }
    }
  }
}

void FoxgloveHub::snapshot(const ControlSnapshot& snap, const Text& status_text) {
  const std::uint64_t plan = snap.reference ? snap.reference->plan_id : 0;
  if (plan != reference_plan_) {  // built when someone wants it (referenceText)
    reference_plan_ = plan;
    reference_src_ = snap.reference;
    reference_.reset();
    reference_ns_ = toNs(utcNow());
    if (wanted(kReference)) {
      if (const Text t = referenceText()) publish(kReference, reference_ns_, t);
    }
  }
  if (sessions_.empty()) return;
  const auto started = std::chrono::steady_clock::now();
  const double cpu_started = threadCpuS();
  const double utc = utcNow();
  const std::uint64_t ns = toNs(utc);
  const protocol::Status& st = snap.status;
  try {
    if (wanted(kJointStates)) publish(kJointStates, ns, makeText(foxglove::jointStatesJson(utc, joint_names_, st.q, st.qd)));
    if (wanted(kTf)) publish(kTf, ns, makeText(foxglove::frameTransformsJson(utc, ctx_.model, st.q)));
    if (wanted(kStatus)) publish(kStatus, ns, status_text);
    if (wanted(kCrane)) publish(kCrane, ns, makeText(foxglove::craneSpheresJson(utc, ctx_.model, st.q)));
    if (wanted(kHorizon)) {
      publish(kHorizon, ns, makeText(foxglove::skeletonSceneJson(utc, "horizon", snap.horizon.frames, kHorizonColour, 5)));
    }
  } catch (const std::exception& e) {
    // A non-finite reading costs this cycle's Foxglove messages, never the network thread.
    log::write(log::kWarning, "network", "Foxglove cycle %llu not sent: %s", static_cast<unsigned long long>(st.seq), e.what());
  }
  if (ctx_.foxglove && ctx_.foxglove->sliceDue(utc)) ctx_.foxglove->slice(utc, ctx_.perception.field());
  const double us = 1e6 * std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  const double cpu_us = 1e6 * (threadCpuS() - cpu_started);
  ++cycles_;
  cycle_us_total_ += us;
  cycle_us_max_ = std::max(cycle_us_max_, us);
  cycle_cpu_us_total_ += cpu_us;
  cycle_cpu_us_max_ = std::max(cycle_cpu_us_max_, cpu_us);
}

Text FoxgloveHub::referenceText() {
  if (reference_ || reference_plan_ == 0) return reference_;
  const double utc = static_cast<double>(reference_ns_) * 1e-9;
  try {
    reference_ = makeText(reference_src_ ? foxglove::skeletonSceneJson(utc, "reference", reference_src_->frames, kReferenceColour, 10)
                                         : foxglove::deletionSceneJson(utc, "reference"));
  } catch (const std::exception& e) {
    log::write(log::kWarning, "network", "Foxglove reference of plan %llu not sent: %s",
               static_cast<unsigned long long>(reference_plan_), e.what());
  }
  return reference_;
}

void FoxgloveHub::event(const protocol::Event& e, const Text& frame) {
  if (sessions_.empty()) return;
  const double utc = utcNow();
  const std::uint64_t ns = toNs(utc);
  if (wanted(kEvents)) publish(kEvents, ns, frame);
  if (wanted(kLog)) {
    try {
      publish(kLog, ns, makeText(foxglove::logJson(utc, e)));
    } catch (const std::exception&) {
      // logJson throws only for a non-finite time; the event itself went out on /events.
    }
  }
}

void FoxgloveHub::live(FoxgloveLive::Kind kind, double utc, std::string payload) {
  const Channel c = kind == FoxgloveLive::Kind::kCloud ? kPoints : kEdfSlice;
  if (wanted(c)) publish(c, toNs(utc), makeText(std::move(payload)));
}

void FoxgloveHub::tick(double now) {
  for (const auto& [id, weak] : std::map<std::uint64_t, std::weak_ptr<FoxgloveSession>>(sessions_)) {
    const auto s = weak.lock();
    if (!s || s->finished()) continue;
    if (s->writeStalledFor(now) > ctx_.config.write_stall_s) {
      log::write(log::kWarning, "network", "%s (%s): nothing read for %.1f s: the Foxglove client is not reading, closed",
                 s->name.c_str(), s->peer.c_str(), s->writeStalledFor(now));
      ++stats_.closed_slow;
      s->abort();
    }
  }
}

void FoxgloveHub::closeAll() {
  for (const auto& [id, weak] : std::map<std::uint64_t, std::weak_ptr<FoxgloveSession>>(sessions_)) {
    if (const auto s = weak.lock()) s->abort();
  }
}

}  // namespace craneassist::server::net
