#include "server/net/hub.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

#include <boost/asio/post.hpp>
#include <nlohmann/json.hpp>

#include "control/crane/inverse_kinematics.hpp"
#include "server/clock.hpp"
#include "server/log.hpp"
#include "server/perception_worker.hpp"
#include "server/recording.hpp"
#include "server/sim_backend.hpp"

namespace craneassist::server::net {

namespace {

using CloseCode = WsSession::CloseCode;

// Compares every byte of the longer string whatever the contents, so the time taken does
// not tell how much of a token was right.
Text errorText(const std::string& code, const std::string& message) {
  return makeText(protocol::errorJson({code, message}));
}

constexpr double kTick_s = 0.1;          // lease checks, pings, coalesced events

}  // namespace

Hub::Hub(const NetworkContext& ctx, boost::asio::io_context& ioc)
    : ctx_(ctx),
      gate_(ctx.model, ctx.ground_z, ctx.map_stale_s),
      authority_(ctx.config.authority_lease_s, ctx.config.holder_ping_s),
      ioc_(ioc),
      config_(ctx.config),
      welcome_(ctx.welcome),
      admission_(AdmissionLimits{
          .max_http_connections = ctx.config.max_http_connections,
          .max_http_per_address = ctx.config.max_http_per_address,
          .max_connections_per_address = ctx.config.max_connections_per_address,
          .max_pending_hello = ctx.config.max_pending_hello,
          .max_pending_per_address = ctx.config.max_pending_per_address,
          .max_sessions = ctx.config.max_sessions,
          .operator_reserved = ctx.config.operator_reserved_sessions,
          .hello_backoff_s = ctx.config.hello_backoff_s,
          .hello_backoff_max_s = ctx.config.hello_backoff_max_s,
          .hello_failures_forget_s = ctx.config.hello_failures_forget_s,
      }),
      tick_timer_(ioc),
      client_events_(ctx.config.client_events_per_s, ctx.config.client_event_burst),
      poster_(std::make_shared<Poster>()) {
  poster_->ioc = &ioc_;
  if (ctx.blackbox) history_ = std::make_unique<HistoryReader>(*ctx.blackbox, utcNow());
  if (ctx.foxglove && ctx.config.foxglove.enabled) foxglove_ = std::make_unique<FoxgloveHub>(ctx_, ioc_, stats_, admission_);
}

Hub::~Hub() {
  std::lock_guard lock(poster_->m);
  poster_->ioc = nullptr;
}

void Hub::PendingAnswer::send() {
  if (sent) return;
  sent = true;
  if (auto s = session.lock()) s->sendQueued(text, exempt);
}

void Hub::answer(WsSession& s, const std::string& id, const Text& text, bool exempt, const std::string& code,
                 const std::string& message, bool changes_nothing) {
  const double utc = utcNow(), now = serviceTime();
  const std::string role = s.is_authenticated ? protocol::toString(s.role) : "";
  // Refusals (and the acks of reads) are recorded one by one up to refusal_records_'s
  // rate, in the black box and in a recording alike: a flood of them neither fills them
  // nor crowds out the crane's own channels.
  const bool refusal = !code.empty() || changes_nothing;
  const bool record_it = !refusal || refusal_records_.take(now);
  if (!record_it) ++refusals_unrecorded_;
  if (ctx_.recording && record_it) ctx_.recording->command(utc, s.name, role, id, current_frame_, code, message);
  if (!ctx_.blackbox) {
    s.sendQueued(text, exempt);
    return;
  }
  // A refusal changes nothing on the crane: it goes out at once and is recorded behind it,
  // so that no client's refused traffic (a flood) puts the writer between the operator and
  // the acks of commands that do act.
  BlackBoxRecord r;
  r.utc = utc;
  r.service_time = now;
  r.kind = "command";
  r.session = s.name;
  r.role = role;
  r.command_id = id;
  r.code = code;
  r.text = message;
  r.detail = current_frame_;
  if (refusal) {
    s.sendQueued(text, exempt);
    if (!record_it) return;
    if (r.detail.size() > 512) r.detail.resize(512);
    ctx_.blackbox->append(std::move(r));
    return;
  }
  auto pending = std::make_shared<PendingAnswer>();
  pending->session = s.weak_from_this();
  pending->text = text;
  pending->exempt = exempt;
  pending->deadline = r.service_time + ctx_.blackbox->config().ack_wait_s;
  pending_answers_.push_back(pending);
  ctx_.blackbox->append(std::move(r), [poster = poster_, pending] {
    std::lock_guard lock(poster->m);
    if (poster->ioc) boost::asio::post(*poster->ioc, [pending] { pending->send(); });
  });
}

void Hub::sendLateAnswers() {
  const double now = serviceTime();
  if (refusals_unrecorded_ > 0 && now - last_refusal_summary_ >= 1.0) {
    record("refusal_summary", now,
           std::to_string(refusals_unrecorded_) + " more refusals since the last summary, past 20 a second, not recorded one by one",
           "", "");
    refusals_unrecorded_ = 0;
    last_refusal_summary_ = now;
  }
  while (!pending_answers_.empty() && (pending_answers_.front()->sent || pending_answers_.front()->deadline <= now)) {
    PendingAnswer& p = *pending_answers_.front();
    if (!p.sent) {
      p.send();
      ctx_.blackbox->countLateAck();
      log::write(log::kWarning, "network", "an answer went out before its black-box record was committed (%.0f ms)",
                 1e3 * ctx_.blackbox->config().ack_wait_s);
    }
    pending_answers_.pop_front();
  }
}

void Hub::record(const std::string& kind, double time, const std::string& text, const std::string& code,
                 const std::string& session) {
  if (!ctx_.blackbox) return;
  BlackBoxRecord r;
  r.utc = utcNow();
  r.service_time = time;
  r.kind = kind;
  r.session = session;
  r.code = code;
  r.text = text;
  ctx_.blackbox->append(std::move(r));
}

std::vector<std::shared_ptr<WsSession>> Hub::live() const {
  // Copied: sending may close a session, and closing erases it from sessions_.
  std::vector<std::shared_ptr<WsSession>> out;
  out.reserve(sessions_.size());
  for (const auto& [id, weak] : sessions_) {
    if (auto s = weak.lock()) out.push_back(std::move(s));
  }
  return out;
}

bool Hub::tokenValid(const std::string& token) const {
  const bool op = tokenOpens(config_.operator_tokens, token), viewer = tokenOpens(config_.viewer_tokens, token);
  return op || viewer;
}

// ---- sessions --------------------------------------------------------------------------

void Hub::closed(WsSession& s) {
  admission_.leave(s.ticket);
  sessions_.erase(s.id);
  if (authority_.heldBy(s.id)) releaseAuthority("the operator's connection closed");
  if (s.is_authenticated) {
    if (s.role == protocol::Role::kOperator) {
      clientEvent("connection", "operator " + s.name + " disconnected.", "", s.name);
    }
    updateMapWanted();
    log::write(log::kInfo, "network", "%s (%s) closed", s.name.c_str(), s.peer.c_str());
  }
}

void Hub::helloTimedOut(WsSession& s) {
  char text[96];
  std::snprintf(text, sizeof text, "No hello within %.1f s of connecting.", config_.hello_timeout_s);
  s.sendQueued(errorText("hello_timeout", text), true);
  ++stats_.refused;
  s.closeAfterFlush(CloseCode::policy_error, "hello_timeout", kPendingGrace_s);
}

std::string Hub::holderName() const { return authority_.label(); }

bool Hub::takeAuthority(WsSession& s) {
  if (s.stalled) return false;
  const double now = serviceTime();
  authority_.take(s.id, s.client.empty() ? s.name + " (" + s.peer + ")" : s.name + " '" + s.client + "' (" + s.peer + ")",
                  now);
  s.resetPongClock(now);
  ctx_.control.heartbeat(now);
  if (ctx_.events) ctx_.events->authorityHolder(authority_.label());
  clientEvent("authority", "Command authority: " + authority_.label() + ".", "", s.name);
  return true;
}

void Hub::releaseAuthority(const std::string& why) {
  if (!authority_.held()) return;
  const std::string who = authority_.release();
  if (ctx_.events) ctx_.events->authorityHolder("");
  clientEvent("authority", "Command authority released by " + who + ": " + why + ".", "", "");
}

void Hub::armTick() {
  tick_timer_.expires_after(std::chrono::milliseconds(static_cast<int>(kTick_s * 1000)));
  tick_timer_.async_wait([this](boost::system::error_code ec) {
    if (ec) return;
    tick();
    armTick();
  });
}

void Hub::tick() {
  const double now = serviceTime();
  sendLateAnswers();
  if (authority_.held()) {
    const auto it = sessions_.find(authority_.holder());
    const std::shared_ptr<WsSession> h = it == sessions_.end() ? nullptr : it->second.lock();
    if (!h) {
      releaseAuthority("its connection is gone");
    } else {
      switch (authority_.judge(now, h->lastPong())) {
        case Authority::Lease::kKept: break;
        case Authority::Lease::kPingDue: h->ping(); break;
        case Authority::Lease::kNoHeartbeat:
          log::write(log::kWarning, "network", "authority lease of %s expired (no heartbeat for %.1f s)",
                     authority_.label().c_str(), now - authority_.lastHeartbeat());
          releaseAuthority("no heartbeat");
          break;
        case Authority::Lease::kNotReading:
          // Heartbeats arrive, but what the service sends is not read: the cab shows an old
          // picture. The crane stops; the connection may hold authority again once it reads.
          log::write(log::kWarning, "network", "%s does not read (no pong for %.1f s): authority released, crane stopped",
                     authority_.label().c_str(), now - h->lastPong());
          h->stalled = true;
          ctx_.control.submit(StopCommand{assist::StopCode::kOperatorLinkLost, h->name});
          releaseAuthority("it does not read what the service sends (no answer to pings)");
          break;
      }
    }
  }
  for (const auto& s : live()) {
    // A client that does not read: its write waits for ever (status and previews are
    // latest-only, so its queue need not grow). The holder is judged by its pings instead.
    if (!authority_.heldBy(s->id) && s->writeStalledFor(now) > config_.write_stall_s) {
      log::write(log::kWarning, "network", "%s (%s): nothing read for %.1f s: the client is not reading, closed",
                 s->name.c_str(), s->peer.c_str(), s->writeStalledFor(now));
      ++stats_.closed_slow;
      s->abort();
      continue;
    }
    // Sessions that lost authority for not reading are pinged too, so they can recover.
    if (s->stalled && now - s->lastPong() >= config_.holder_ping_s) s->ping();
  }
  flushStopEvents();
  if (events_suppressed_ > 0 && now - last_summary_ >= 1.0) {
    last_summary_ = now;
    protocol::Event e;
    e.time = now;
    e.kind = "summary";
    e.text = std::to_string(events_suppressed_) + " further events caused by clients were not shown (too many at once).";
    stats_.client_events_coalesced += events_suppressed_;
    events_suppressed_ = 0;
    const Text frame = makeText(protocol::eventJson(e));
    broadcast(frame);
    if (foxglove_) foxglove_->event(e, frame);
  }
  if (foxglove_) foxglove_->tick(now);
}

bool Hub::message(WsSession& s, const std::string& text, bool binary) {
  ++stats_.frames_in;
  if (s.refusing) return false;
  if (binary) {
    s.sendQueued(errorText("bad_message", "Binary frames are not accepted from clients."));
    if (!s.is_authenticated) {
      ++stats_.refused;
      s.closeAfterFlush(CloseCode::policy_error, "hello_required");
    }
    return false;
  }
  protocol::ParseResult parsed = protocol::parseClientMessage(text);
  if (auto* err = std::get_if<protocol::ParseError>(&parsed)) {
    if (!s.is_authenticated) {
      s.sendQueued(errorText("hello_required", "The first message must be a valid hello (" + err->message + ")."), true);
      ++stats_.refused;
      s.closeAfterFlush(CloseCode::policy_error, "hello_required", kPendingGrace_s);
      return false;
    }
    if (err->id) {
      current_frame_ = text.substr(0, 4096);
      refuse(s, *err->id, err->code, err->message);
    } else {
      s.sendQueued(errorText(err->code, err->message));
    }
    return false;
  }
  const protocol::ClientMessage& m = std::get<protocol::ClientMessage>(parsed);
  if (const auto* h = std::get_if<protocol::Hello>(&m)) {
    hello(s, *h);
    return false;
  }
  if (!s.is_authenticated) {
    s.sendQueued(errorText("hello_required", "The first message must be a hello."), true);
    ++stats_.refused;
    s.closeAfterFlush(CloseCode::policy_error, "hello_required", kPendingGrace_s);
    return false;
  }
  if (std::holds_alternative<protocol::Heartbeat>(m)) {
    if (s.role == protocol::Role::kOperator && authority_.heldBy(s.id)) {
      const double now = serviceTime();
      authority_.heartbeat(now);
      ctx_.control.heartbeat(now);
    }
    return false;
  }
  if (const auto* js = std::get_if<protocol::Joystick>(&m)) {
    if (joystick(s, *js) && ctx_.recording) {
      ctx_.recording->command(utcNow(), s.name, protocol::toString(s.role), "", text, "", "joystick");
    }
    return false;
  }
  current_frame_ = text.substr(0, 4096);
  return command(s, m);
}

bool Hub::joystick(WsSession& s, const protocol::Joystick& js) {
  // A stream, not a command (no id, no ack): refusals are error frames, the connection stays.
  if (s.role == protocol::Role::kViewer) {
    s.sendQueued(errorText("forbidden", "A viewer may not send joystick input."));
    return false;
  }
  if (!authority_.heldBy(s.id)) {
    if (authority_.held()) {
      s.sendQueued(errorText("authority_held", "Command authority is held by " + authority_.label() + "."));
      return false;
    }
    if (!takeAuthority(s)) {
      s.sendQueued(errorText("not_reading", "This connection does not read what the service sends, so it may not drive."));
      return false;
    }
  }
  if (!ctx_.sim) {
    s.sendQueued(errorText("not_simulated",
                           "The real crane's joysticks are on CAN; joystick messages drive the simulated crane only."));
    return false;
  }
  crane::ActuatedVectorD axes;
  for (int j = 0; j < crane::kActuated; ++j) axes[j] = js.axes[j];
  ctx_.sim->setJoystick(axes, js.enable);
  return true;
}

void Hub::hello(WsSession& s, const protocol::Hello& h) {
  if (s.is_authenticated) {
    s.sendQueued(errorText("bad_message", "hello was already received on this connection."));
    return;
  }
  if (h.protocol && *h.protocol != protocol::kVersion) {
    s.sendQueued(errorText("unsupported_protocol", "This server speaks protocol " + std::to_string(protocol::kVersion) +
                                                       ", not " + std::to_string(*h.protocol) + "."),
                 true);
    ++stats_.refused;
    s.closeAfterFlush(CloseCode::policy_error, "unsupported_protocol", kPendingGrace_s);
    return;
  }
  const bool op = h.role == protocol::Role::kOperator;
  if (!tokenOpens(op ? config_.operator_tokens : config_.viewer_tokens, h.token)) {
    const HelloFailure f = admission_.helloFailed(s.address, serviceTime());
    if (f.log) {
      if (f.suppressed > 0) {
        log::write(log::kWarning, "network", "%s: wrong token for role %s: refused (%llu more since the last line)",
                   s.peer.c_str(), protocol::toString(h.role), static_cast<unsigned long long>(f.suppressed));
      } else {
        log::write(log::kWarning, "network", "%s: wrong token for role %s: refused", s.peer.c_str(),
                   protocol::toString(h.role));
      }
    }
    // The answer waits (doubling per failure from this address) in the connection's
    // pending slot, so guessing is slow; the right token is never delayed.
    s.refuseAfter(f.delay_s, errorText("bad_token", "The token does not open that role."), CloseCode::policy_error,
                  "bad_token");
    return;
  }
  if (shutting_down_) {
    s.sendQueued(errorText("shutting_down", "The service is shutting down."), true);
    s.closeAfterFlush(CloseCode::going_away, "shutting_down");
    return;
  }
  if (admission_.authenticate(s.ticket, op) != Refusal::kNone) {
    s.sendQueued(errorText("server_full", op ? "Every session slot is taken." :
                                               "Every viewer slot is taken (the rest are kept for operators)."),
                 true);
    s.closeAfterFlush(CloseCode::try_again_later, "server_full");
    return;
  }
  if (op) {
    s.authenticated(h.role, config_.message_bytes, config_.frames_per_s, config_.frame_burst);
  } else {
    s.authenticated(h.role, config_.viewer_message_bytes, config_.viewer_frames_per_s, config_.viewer_frame_burst);
  }
  s.client = h.client;
  s.streams["status"].rate_hz = config_.status_hz;
  log::write(log::kInfo, "network", "%s (%s): %s%s%s", s.name.c_str(), s.peer.c_str(), protocol::toString(h.role),
             h.client.empty() ? "" : " ", h.client.c_str());
  if (op && !authority_.held()) takeAuthority(s);
  protocol::Welcome w = welcome_;
  w.session = s.name;
  w.role = h.role;
  w.authority = authority_.heldBy(s.id);
  w.authority_holder = holderName();
  s.welcome_utc = utcNow();
  s.sendQueued(makeText(protocol::welcomeJson(w)), true);
  if (op) clientEvent("connection", "operator " + s.name + " connected from " + s.peer + ".", "", s.name);
}

void Hub::subscribe(WsSession& s, const protocol::Subscribe& sub) {
  for (const protocol::StreamRequest& r : sub.streams) {
    if (r.rate_hz > config_.max_stream_hz) {
      refuse(s, sub.id, "bad_message",
             "streams." + r.name + ".rate_hz: at most " + std::to_string(static_cast<int>(config_.max_stream_hz)) +
                 " Hz on this server");
      return;
    }
  }
  for (const protocol::StreamRequest& r : sub.streams) {
    StreamState& st = s.streams[r.name];
    st.rate_hz = r.rate_hz;
    if (r.z) st.z = *r.z;
    if (r.radius) st.radius = *r.radius;
    st.last_sent = -1e9;
    if (r.name == "reference") s.sent_plan = 0;  // the current plan is sent again
    if (r.name == "map") s.sent_map = 0;
  }
  updateMapWanted();
  ack(s, sub.id);
}

void Hub::updateMapWanted() {
  double radius = 0;
  for (const auto& s : live()) {
    const auto it = s->streams.find("map");
    if (s->is_authenticated && it != s->streams.end() && it->second.rate_hz > 0) radius = std::max(radius, it->second.radius);
  }
  ctx_.perception.wantMap(radius);
}

void Hub::ack(WsSession& s, const std::string& id, bool exempt) { answer(s, id, makeText(protocol::ackJson(id)), exempt, "", "ack"); }

void Hub::refuse(WsSession& s, const std::string& id, const std::string& code, const std::string& message) {
  // To its sender only: a refusal is nobody else's business, and broadcasting it would let
  // one client's traffic fill every other client's queue.
  answer(s, id, makeText(protocol::ackJson(id, protocol::ErrorInfo{code, message})), false, code, message);
}

bool Hub::command(WsSession& s, const protocol::ClientMessage& m) {
  const std::string id = protocol::commandId(m);
  const std::string type = protocol::typeName(m);
  const double now = serviceTime();
  // STOP from any operator, with or without authority, is exempt from every limit and
  // acted on even while the service shuts down: stopping is always safe.
  if (std::holds_alternative<protocol::Stop>(m) && s.role == protocol::Role::kOperator) {
    ctx_.control.submit(StopCommand{assist::StopCode::kOperatorStop, s.name});
    ack(s, id, true);
    ++stops_pending_[s.name];
    return true;
  }
  // The rate limit comes first, whatever the role: a refusal costs the sender its budget.
  if (!s.commands.take(now)) {
    refuse(s, id, "rate_limited",
           "Too many commands; at most " + std::to_string(static_cast<int>(config_.commands_per_s)) + " a second.");
    return false;
  }
  if (const auto* sub = std::get_if<protocol::Subscribe>(&m)) {
    subscribe(s, *sub);
    return false;
  }
  if (const auto* h = std::get_if<protocol::History>(&m)) {
    history(s, *h);
    return false;
  }
  if (s.role == protocol::Role::kViewer) {
    refuse(s, id, "forbidden", "A viewer may not send " + type + " commands; this connection is read-only.");
    return false;
  }
  if (shutting_down_) {
    refuse(s, id, "shutting_down", "The service is shutting down; the crane is being stopped.");
    return false;
  }
  if (std::holds_alternative<protocol::Release>(m)) {
    if (!authority_.heldBy(s.id)) {
      refuse(s, id, "no_authority", "This connection does not hold command authority.");
      return false;
    }
    releaseAuthority("released on request");
    ack(s, id);
    return false;
  }
  // Everything else needs command authority, taken here when nobody holds it.
  if (!authority_.heldBy(s.id)) {
    if (authority_.held()) {
      refuse(s, id, "authority_held", "Command authority is held by " + authority_.label() + ".");
      return false;
    }
    if (!takeAuthority(s)) {
      refuse(s, id, "not_reading",
             "This connection does not read what the service sends (no answer to pings), so it may not command.");
      return false;
    }
  }
  if (std::holds_alternative<protocol::Claim>(m)) {
    ack(s, id);
    return false;
  }
  // Goals, modes and resumes: the command gate's policy.
  std::optional<GateDecision> decision;
  if (const auto* g = std::get_if<protocol::Goal>(&m)) decision = gate_.goal(*g, s.name, latest_.get());
  if (const auto* mode = std::get_if<protocol::ModeRequest>(&m)) decision = gate_.mode(*mode, s.name);
  if (std::holds_alternative<protocol::Resume>(m)) decision = gate_.resume(s.name, latest_.get());
  if (decision) {
    if (!decision->accepted()) {
      refuse(s, id, decision->code, decision->message);
      return false;
    }
    ctx_.control.submit(std::move(*decision->command));
    ack(s, id);
    clientEvent("command", decision->event, "", s.name);
    return false;
  }
  if (std::holds_alternative<protocol::Disturb>(m) || std::holds_alternative<protocol::SceneEdit>(m)) {
    simulationCommand(s, m, id);
    return false;
  }
  refuse(s, id, "bad_message", "'" + type + "' is not a command this server handles.");
  return false;
}

void Hub::beginShutdown() {
  if (shutting_down_) return;
  shutting_down_ = true;
  protocol::Event e;
  e.time = serviceTime();
  e.kind = "state";
  e.text = "The assist service is shutting down; the crane is being brought to rest.";
  e.code = "service_shutdown";
  broadcast(makeText(protocol::eventJson(e)));
}

void Hub::closeAll() {
  for (const auto& s : live()) s->closeAfterFlush(CloseCode::going_away, "shutting_down");
  if (foxglove_) foxglove_->closeAll();
}

}  // namespace craneassist::server::net
