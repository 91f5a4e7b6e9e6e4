// The hub's fan-out (hub.hpp): events to everyone, client events through their bucket,
// and each cycle's snapshot to the authority holder first, then to the others in chunks of
// 16 sessions, each chunk its own turn of the network loop; the edf slices cached per map
// version. A part of the Hub class in a file of its own.
#include "server/net/hub.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <boost/asio/post.hpp>
#include <nlohmann/json.hpp>

#include "server/clock.hpp"
#include "server/field_slice.hpp"
#include "server/log.hpp"
#include "server/perception_worker.hpp"
#include "server/recording.hpp"

namespace craneassist::server::net {

namespace {

bool due(const StreamState& st, double now, double tolerance) {
  return st.rate_hz > 0 && now - st.last_sent >= 1.0 / st.rate_hz - tolerance;
}

}  // namespace

void Hub::broadcast(const Text& text) {
  for (const auto& s : live()) {
    if (s->is_authenticated) s->sendQueued(text);
  }
}

void Hub::clientEvent(const std::string& kind, const std::string& text, const std::string& code,
                      const std::string& session) {
  const double now = serviceTime();
  // Who holds authority is always recorded; connections and commands' echoes only as far
  // as they are broadcast (the commands themselves are recorded with their answers).
  if (kind == "authority") record(kind, now, text, code, session);
  if (!client_events_.take(now)) {
    ++events_suppressed_;
    return;
  }
  if (kind != "authority") record(kind, now, text, code, session);
  protocol::Event e;
  e.time = now;
  e.kind = kind;
  e.text = text;
  e.code = code;
  e.session = session;
  const Text frame = makeText(protocol::eventJson(e));
  if (ctx_.recording) ctx_.recording->message(Recording::kEvents, utcNow(), *frame);
  broadcast(frame);
  if (foxglove_) foxglove_->event(e, frame);
  if (ctx_.events) ctx_.events->event(e);
}

void Hub::flushStopEvents() {
  // Every stop is acted on at once; its event is one per session and tick, however many came.
  for (const auto& [session, n] : stops_pending_) {
    clientEvent("command", n == 1 ? "Stop from " + session + "." : "Stop from " + session + " (" + std::to_string(n) + " times).",
                "operator_stop", session);
  }
  stops_pending_.clear();
}

void Hub::snapshot(const std::shared_ptr<const ControlSnapshot>& snap) {
  try {
    deliver(snap);
  } catch (const std::exception& e) {
    log::write(log::kError, "network", "snapshot %llu not delivered: %s", static_cast<unsigned long long>(snap->status.seq),
               e.what());
  }
}

Text Hub::edfSlice(const perception::DistanceFieldSnapshot& field, double z) {
  if (field.version() != edf_version_) {
    edf_cache_.clear();
    edf_version_ = field.version();
  }
  const perception::GridSpec& g = field.grid();
  const int iz = sliceCell(g, z);
  if (auto it = edf_cache_.find(iz); it != edf_cache_.end()) return it->second;
  Text t = makeText(protocol::encodeEdfSlice(edfSliceOf(field, z)));
  edf_cache_[iz] = t;
  return t;
}

// One snapshot's messages, built once and shared by its chunks.
struct Hub::Fanout {
  std::shared_ptr<const ControlSnapshot> snap;
  double now = 0, tolerance = 0;
  Text status_text, horizon_text, reference_text;
  std::shared_ptr<const MapMessage> map;
  std::vector<Text> events;
  std::vector<std::weak_ptr<WsSession>> targets;
  std::size_t next = 0;
};

namespace {
constexpr std::size_t kFanoutChunk = 16;  // sessions served per turn of the loop
}  // namespace

void Hub::deliver(const std::shared_ptr<const ControlSnapshot>& snap) {
  latest_ = snap;
  auto f = std::make_shared<Fanout>();
  f->snap = snap;
  f->now = snap->status.time;
  f->tolerance = 0.5 / config_.control_hz;
  protocol::Status status = snap->status;
  status.authority_holder = holderName();
  f->status_text = makeText(protocol::statusJson(status));
  Recording* const rec = ctx_.recording;
  const double utc = rec ? utcNow() : 0;
  for (const protocol::Event& e : snap->events) {
    f->events.push_back(makeText(protocol::eventJson(e)));
    record(e.kind, e.time, e.text, e.code, e.session);
    if (rec) rec->message(Recording::kEvents, utc, *f->events.back());
    if (foxglove_) foxglove_->event(e, f->events.back());
  }
  stats_.control_events += snap->events.size();
  if (const std::uint64_t id = snap->reference ? snap->reference->plan_id : 0; id != reference_plan_id_) {
    reference_plan_id_ = id;
    reference_text_ = snap->reference ? makeText(protocol::referenceJson(*snap->reference)) : nullptr;
    if (rec && reference_text_) rec->message(Recording::kReference, utc, *reference_text_);
  }
  if (rec) {
    rec->status(utc, status, *f->status_text);
    f->horizon_text = makeText(protocol::horizonJson(snap->horizon));
    rec->message(Recording::kHorizon, utc, *f->horizon_text);
    if (rec->sliceDue(utc)) {
      if (const auto field = ctx_.perception.field()) rec->slice(utc, field);
    }
  }
  f->reference_text = reference_text_;
  if (foxglove_) foxglove_->snapshot(*snap, f->status_text);
  f->map = ctx_.perception.mapMessage();
  // The holder first: the operator's picture is never behind the viewers'.
  if (const auto h = sessions_.find(authority_.holder()); h != sessions_.end()) f->targets.push_back(h->second);
  for (const auto& [id, weak] : sessions_) {
    if (id != authority_.holder()) f->targets.push_back(weak);
  }
  deliverChunk(f);
}

void Hub::deliverChunk(const std::shared_ptr<Fanout>& f) {
  try {
    const std::size_t end = std::min(f->targets.size(), f->next + kFanoutChunk);
    for (; f->next < end; ++f->next) {
      if (const auto s = f->targets[f->next].lock(); s && s->is_authenticated && !s->finished()) deliverTo(*s, *f);
    }
  } catch (const std::exception& e) {
    log::write(log::kError, "network", "snapshot %llu not delivered: %s",
               static_cast<unsigned long long>(f->snap->status.seq), e.what());
    return;
  }
  if (f->next < f->targets.size()) boost::asio::post(ioc_, [this, f] { deliverChunk(f); });
}

void Hub::deliverTo(WsSession& s, Fanout& f) {
  const ControlSnapshot& snap = *f.snap;
  for (const Text& e : f.events) s.sendQueued(e);
  auto& streams = s.streams;
  if (auto st = streams.find("status"); st != streams.end() && due(st->second, f.now, f.tolerance)) {
    st->second.last_sent = f.now;
    s.sendSlot(kSlotStatus, f.status_text, false);
  }
  if (auto st = streams.find("horizon"); st != streams.end() && due(st->second, f.now, f.tolerance) &&
                                         !snap.horizon.frames.empty()) {
    st->second.last_sent = f.now;
    if (!f.horizon_text) f.horizon_text = makeText(protocol::horizonJson(snap.horizon));
    s.sendSlot(kSlotHorizon, f.horizon_text, false);
  }
  if (auto st = streams.find("reference"); st != streams.end() && st->second.rate_hz > 0 && snap.reference &&
                                           s.sent_plan != snap.reference->plan_id) {
    s.sent_plan = snap.reference->plan_id;
    s.sendSlot(kSlotReference, f.reference_text, false);
  }
  if (auto st = streams.find("map"); st != streams.end() && f.map && s.sent_map != f.map->seq &&
                                     due(st->second, f.now, f.tolerance)) {
    st->second.last_sent = f.now;
    s.sent_map = f.map->seq;
    s.sendSlot(kSlotMap, f.map->text, false);
  }
  // The latest map, fetched here and let go at once: a snapshot of the fields is tens of
  // MB, and fanouts and queued control snapshots must not keep old ones alive.
  if (auto st = streams.find("edf_slice"); st != streams.end() && due(st->second, f.now, f.tolerance)) {
    if (const auto field = ctx_.perception.field()) {
      st->second.last_sent = f.now;
      s.sendSlot(kSlotEdf, edfSlice(*field, st->second.z), true);
    }
  }
}

}  // namespace craneassist::server::net
