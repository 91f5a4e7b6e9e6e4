#include "server/ws_server.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <deque>
#include <filesystem>
#include <future>
#include <map>
#include <thread>
#include <vector>

#include <boost/asio/dispatch.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <nlohmann/json.hpp>

#include "control/crane/inverse_kinematics.hpp"
#include "server/log.hpp"
#include "server/realtime.hpp"
#include "server/perception_worker.hpp"
#include "server/sim_backend.hpp"

namespace craneassist::server {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;
namespace fs = std::filesystem;

namespace {

constexpr const char* kServerName = "craneassist";

// Compares every byte of the longer string whatever the contents, so the time taken does
// not tell how much of a token was right.
bool constantTimeEqual(std::string_view a, std::string_view b) {
  const std::size_t n = std::max(a.size(), b.size());
  unsigned char diff = a.size() == b.size() ? 0 : 1;
  for (std::size_t i = 0; i < n; ++i) {
    const unsigned char x = i < a.size() ? static_cast<unsigned char>(a[i]) : 0;
    const unsigned char y = i < b.size() ? static_cast<unsigned char>(b[i]) : 0;
    diff |= static_cast<unsigned char>(x ^ y);
  }
  return diff == 0;
}

bool tokenMatches(const std::vector<std::string>& tokens, const std::string& token) {
  bool any = false;
  for (const std::string& t : tokens) any = constantTimeEqual(t, token) || any;  // no early exit
  return any;
}

struct TokenBucket {
  double rate = 1, burst = 1, tokens = 1, last = -1;
  TokenBucket() = default;
  TokenBucket(double r, double b) : rate(r), burst(b), tokens(b) {}
  bool take(double now) {
    if (last >= 0) tokens = std::min(burst, tokens + (now - last) * rate);
    last = now;
    if (tokens < 1) return false;
    tokens -= 1;
    return true;
  }
};

std::string mimeType(const fs::path& p) {
  const std::string e = p.extension().string();
  if (e == ".html") return "text/html; charset=utf-8";
  if (e == ".js" || e == ".mjs") return "text/javascript; charset=utf-8";
  if (e == ".css") return "text/css; charset=utf-8";
  if (e == ".json") return "application/json";
  if (e == ".svg") return "image/svg+xml";
  if (e == ".png") return "image/png";
  if (e == ".jpg" || e == ".jpeg") return "image/jpeg";
  if (e == ".ico") return "image/x-icon";
  if (e == ".woff2") return "font/woff2";
  if (e == ".wasm") return "application/wasm";
  if (e == ".map") return "application/json";
  return "application/octet-stream";
}

using Text = std::shared_ptr<const std::string>;
Text makeText(std::string s) { return std::make_shared<const std::string>(std::move(s)); }

enum Slot { kSlotReference = 0, kSlotHorizon, kSlotMap, kSlotEdf, kSlotCount };

struct StreamState {
  double rate_hz = 0;  // 0: not subscribed
  double last_sent = -1e9;
  double z = 1.0;      // edf_slice height
  double radius = 12;  // map radius
};

class Hub;

// One WebSocket connection: its stream, its read loop, its write queue and slots.
class WsSession : public std::enable_shared_from_this<WsSession> {
 public:
  WsSession(tcp::socket&& socket, Hub& hub, std::uint64_t id, std::string peer);
  void run(http::request<http::string_body> request);

  // Safety traffic (status, events, acks, errors): queued in order; past the limit the
  // session is closed.
  void sendQueued(const Text& text);
  // Previews: latest only.
  void sendSlot(Slot slot, const Text& payload, bool binary);
  // Flushes what is queued, then closes with the code and reason.
  void closeAfterFlush(websocket::close_code code, const std::string& reason);
  // Closes the socket now (a client that does not read cannot receive a close frame).
  void abort();

  // Hub-owned session state (network thread only).
  const std::uint64_t id;
  const std::string name;   // "s<id>"
  const std::string peer;   // address:port
  bool authenticated = false;
  protocol::Role role = protocol::Role::kViewer;
  std::string client;       // the hello's client text
  std::map<std::string, StreamState> streams;
  std::uint64_t sent_plan = 0;
  const std::string* sent_map = nullptr;
  TokenBucket frames, commands;

 private:
  void onAccept(beast::error_code ec);
  void doRead();
  void onRead(beast::error_code ec, std::size_t bytes);
  void doWrite();
  void onWrite(beast::error_code ec, std::size_t bytes);
  void onHelloTimeout(beast::error_code ec);
  void finish();

  websocket::stream<beast::tcp_stream> ws_;
  beast::flat_buffer buffer_;
  Hub& hub_;
  net::steady_timer hello_timer_;
  std::deque<Text> queue_;
  std::array<Text, kSlotCount> slots_{};
  std::array<bool, kSlotCount> slot_binary_{};
  Text writing_;
  bool open_ = false, closing_ = false, finished_ = false;
  websocket::close_reason close_reason_;
};

class Hub {
 public:
  Hub(const NetworkContext& ctx, net::io_context& ioc)
      : ctx_(ctx), config_(ctx.config), welcome_(ctx.welcome), lease_timer_(ioc) {}

  void startTimers() { armLeaseTimer(); }
  void stopTimers() { lease_timer_.cancel(); }

  std::uint64_t nextId() { return next_id_++; }
  std::size_t count() const { return sessions_.size(); }
  const ServerConfig& config() const { return config_; }
  NetworkStats& stats() { return stats_; }

  void opened(const std::shared_ptr<WsSession>& s) { sessions_[s->id] = s; }
  void closed(WsSession& s);
  void message(WsSession& s, const std::string& text, bool binary);
  void helloTimedOut(WsSession& s);
  // Delivers one cycle's snapshot; a builder that refuses a value (non-finite) costs
  // that cycle's delivery and a log line, never the network thread.
  void snapshot(const std::shared_ptr<const ControlSnapshot>& snap) {
    try {
      deliver(snap);
    } catch (const std::exception& e) {
      log::write(log::kError, "network", "snapshot %llu not delivered: %s",
                 static_cast<unsigned long long>(snap->status.seq), e.what());
    }
  }
  void beginShutdown();
  void closeAll();
  std::string health() const;

 private:
  void deliver(const std::shared_ptr<const ControlSnapshot>& snap);
  // The open sessions, copied: sending may close a session, and closing erases it from
  // sessions_, so no loop may walk the map itself while it sends.
  std::vector<std::shared_ptr<WsSession>> live() const {
    std::vector<std::shared_ptr<WsSession>> out;
    out.reserve(sessions_.size());
    for (const auto& [id, weak] : sessions_) {
      if (auto s = weak.lock()) out.push_back(std::move(s));
    }
    return out;
  }
  void hello(WsSession& s, const protocol::Hello& h);
  void command(WsSession& s, const protocol::ClientMessage& m);
  void subscribe(WsSession& s, const protocol::Subscribe& sub);
  void ack(WsSession& s, const std::string& id, const std::string& code = "", const std::string& message = "");
  void refuse(WsSession& s, const std::string& id, const std::string& code, const std::string& message);
  void joystick(WsSession& s, const protocol::Joystick& js);
  void broadcastEvent(const protocol::Event& e);
  void event(const std::string& kind, const std::string& text, const std::string& code, const std::string& session);
  void takeAuthority(WsSession& s);
  void releaseAuthority(const std::string& why);
  std::string holderName() const;
  void armLeaseTimer();
  void updateMapWanted();
  Text edfSlice(const perception::DistanceFieldSnapshot& field, double z);
  static bool due(const StreamState& st, double now, double tolerance) {
    return st.rate_hz > 0 && now - st.last_sent >= 1.0 / st.rate_hz - tolerance;
  }

  NetworkContext ctx_;
  const ServerConfig& config_;
  protocol::Welcome welcome_;
  std::map<std::uint64_t, std::weak_ptr<WsSession>> sessions_;
  std::uint64_t next_id_ = 1;
  std::uint64_t holder_ = 0;       // session holding command authority, 0: nobody
  std::string holder_label_;
  double holder_heartbeat_ = 0;    // service time of the holder's last heartbeat
  net::steady_timer lease_timer_;
  std::shared_ptr<const ControlSnapshot> latest_;
  const protocol::Reference* last_reference_ = nullptr;
  Text reference_text_;
  std::uint64_t edf_version_ = 0;
  std::map<int, Text> edf_cache_;  // by z cell, for edf_version_
  bool shutting_down_ = false;
  NetworkStats stats_;
};

// ---- WsSession ------------------------------------------------------------------------

WsSession::WsSession(tcp::socket&& socket, Hub& hub, std::uint64_t session_id, std::string peer_name)
    : id(session_id),
      name("s" + std::to_string(session_id)),
      peer(std::move(peer_name)),
      frames(hub.config().frames_per_s, hub.config().frame_burst),
      commands(hub.config().commands_per_s, hub.config().command_burst),
      ws_(std::move(socket)),
      hub_(hub),
      hello_timer_(ws_.get_executor()) {}

void WsSession::run(http::request<http::string_body> request) {
  beast::get_lowest_layer(ws_).expires_never();
  ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
  ws_.set_option(websocket::stream_base::decorator(
      [](websocket::response_type& res) { res.set(http::field::server, kServerName); }));
  ws_.read_message_max(hub_.config().message_bytes);
  ws_.async_accept(request, beast::bind_front_handler(&WsSession::onAccept, shared_from_this()));
}

void WsSession::onAccept(beast::error_code ec) {
  if (ec) {
    log::write(log::kInfo, "network", "%s: WebSocket handshake failed: %s", peer.c_str(), ec.message().c_str());
    return;
  }
  open_ = true;
  hub_.opened(shared_from_this());
  ++hub_.stats().accepted;
  hello_timer_.expires_after(std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(hub_.config().hello_timeout_s)));
  hello_timer_.async_wait(beast::bind_front_handler(&WsSession::onHelloTimeout, shared_from_this()));
  doRead();
}

void WsSession::onHelloTimeout(beast::error_code ec) {
  if (ec || authenticated || !open_) return;
  hub_.helloTimedOut(*this);
}

void WsSession::doRead() {
  ws_.async_read(buffer_, beast::bind_front_handler(&WsSession::onRead, shared_from_this()));
}

void WsSession::onRead(beast::error_code ec, std::size_t) {
  if (ec) {
    if (ec == websocket::error::message_too_big) {
      log::write(log::kWarning, "network", "%s (%s): frame over %zu bytes: closed", name.c_str(), peer.c_str(),
                 hub_.config().message_bytes);
    }
    finish();
    return;
  }
  const bool binary = !ws_.got_text();
  std::string text = beast::buffers_to_string(buffer_.data());
  buffer_.consume(buffer_.size());
  hub_.message(*this, text, binary);
  if (!closing_) doRead();
}

void WsSession::sendQueued(const Text& text) {
  if (!open_ || closing_) return;
  if (queue_.size() >= hub_.config().queue_messages) {
    log::write(log::kWarning, "network", "%s (%s): %zu messages waiting: the client is not reading, closed",
               name.c_str(), peer.c_str(), queue_.size());
    ++hub_.stats().closed_slow;
    abort();
    return;
  }
  queue_.push_back(text);
  doWrite();
}

void WsSession::sendSlot(Slot slot, const Text& payload, bool binary) {
  if (!open_ || closing_) return;
  slots_[slot] = payload;
  slot_binary_[slot] = binary;
  doWrite();
}

void WsSession::closeAfterFlush(websocket::close_code code, const std::string& reason) {
  if (!open_ || closing_) return;
  closing_ = true;
  close_reason_ = websocket::close_reason(code, reason);
  for (Text& s : slots_) s.reset();
  // A peer that never answers the close (or never reads) does not keep its session: 2 s
  // for the flush and the close handshake, then the socket is closed.
  hello_timer_.expires_after(std::chrono::seconds(2));
  hello_timer_.async_wait([self = shared_from_this()](beast::error_code ec) {
    if (!ec && !self->finished_) self->abort();
  });
  doWrite();
}

void WsSession::abort() {
  if (finished_) return;
  closing_ = true;
  queue_.clear();
  for (Text& s : slots_) s.reset();
  beast::error_code ignored;
  beast::get_lowest_layer(ws_).socket().shutdown(tcp::socket::shutdown_both, ignored);
  beast::get_lowest_layer(ws_).close();
  finish();
}

void WsSession::doWrite() {
  if (writing_ || !open_) return;
  bool binary = false;
  if (!queue_.empty()) {
    writing_ = queue_.front();
    queue_.pop_front();
  } else {
    for (int k = 0; k < kSlotCount; ++k) {
      if (slots_[k]) {
        writing_ = std::move(slots_[k]);
        slots_[k].reset();
        binary = slot_binary_[k];
        break;
      }
    }
  }
  if (!writing_) {
    if (closing_ && !finished_) {
      open_ = false;
      ws_.async_close(close_reason_, [self = shared_from_this()](beast::error_code) { self->finish(); });
    }
    return;
  }
  ws_.binary(binary);
  ws_.async_write(net::buffer(*writing_), beast::bind_front_handler(&WsSession::onWrite, shared_from_this()));
}

void WsSession::onWrite(beast::error_code ec, std::size_t bytes) {
  writing_.reset();
  if (ec) {
    finish();
    return;
  }
  ++hub_.stats().frames_out;
  hub_.stats().bytes_out += bytes;
  doWrite();
}

void WsSession::finish() {
  if (finished_) return;
  finished_ = true;
  open_ = false;
  hello_timer_.cancel();
  hub_.closed(*this);
}

// ---- Hub -------------------------------------------------------------------------------

void Hub::closed(WsSession& s) {
  sessions_.erase(s.id);
  if (holder_ == s.id) releaseAuthority("the operator's connection closed");
  if (s.authenticated) {
    event("connection", std::string(protocol::toString(s.role)) + " " + s.name + " disconnected.", "", s.name);
    updateMapWanted();
  }
  log::write(log::kInfo, "network", "%s (%s) closed", s.name.c_str(), s.peer.c_str());
}

void Hub::helloTimedOut(WsSession& s) {
  s.sendQueued(makeText(protocol::errorJson({"hello_timeout", "No hello within " +
                                                                  std::to_string(config_.hello_timeout_s).substr(0, 3) +
                                                                  " s of connecting."})));
  ++stats_.refused;
  s.closeAfterFlush(websocket::close_code::policy_error, "hello_timeout");
}

std::string Hub::holderName() const {
  return holder_ == 0 ? std::string() : holder_label_;
}

void Hub::takeAuthority(WsSession& s) {
  holder_ = s.id;
  holder_label_ = s.client.empty() ? s.name + " (" + s.peer + ")" : s.name + " '" + s.client + "' (" + s.peer + ")";
  holder_heartbeat_ = serviceTime();
  ctx_.control.heartbeat(holder_heartbeat_);
  event("authority", "Command authority: " + holder_label_ + ".", "", s.name);
}

void Hub::releaseAuthority(const std::string& why) {
  if (holder_ == 0) return;
  const std::string who = holder_label_;
  holder_ = 0;
  holder_label_.clear();
  event("authority", "Command authority released by " + who + ": " + why + ".", "", "");
}

void Hub::armLeaseTimer() {
  lease_timer_.expires_after(std::chrono::milliseconds(100));
  lease_timer_.async_wait([this](beast::error_code ec) {
    if (ec) return;
    if (holder_ != 0 && serviceTime() - holder_heartbeat_ > config_.authority_lease_s) {
      log::write(log::kWarning, "network", "authority lease of %s expired (no heartbeat for %.1f s)",
                 holder_label_.c_str(), serviceTime() - holder_heartbeat_);
      releaseAuthority("no heartbeat");
    }
    armLeaseTimer();
  });
}

void Hub::message(WsSession& s, const std::string& text, bool binary) {
  ++stats_.frames_in;
  const double now = serviceTime();
  if (!s.frames.take(now)) {
    s.sendQueued(makeText(protocol::errorJson({"rate_limited", "Too many frames; this one was dropped."})));
    return;
  }
  if (binary) {
    s.sendQueued(makeText(protocol::errorJson({"bad_message", "Binary frames are not accepted from clients."})));
    if (!s.authenticated) {
      ++stats_.refused;
      s.closeAfterFlush(websocket::close_code::policy_error, "hello_required");
    }
    return;
  }
  protocol::ParseResult parsed = protocol::parseClientMessage(text);
  if (auto* err = std::get_if<protocol::ParseError>(&parsed)) {
    if (!s.authenticated) {
      s.sendQueued(makeText(protocol::errorJson({"hello_required", "The first message must be a valid hello (" +
                                                                       err->message + ").",})));
      ++stats_.refused;
      s.closeAfterFlush(websocket::close_code::policy_error, "hello_required");
      return;
    }
    if (err->id) {
      s.sendQueued(makeText(protocol::ackJson(*err->id, protocol::ErrorInfo{err->code, err->message})));
    } else {
      s.sendQueued(makeText(protocol::errorJson({err->code, err->message})));
    }
    return;
  }
  const protocol::ClientMessage& m = std::get<protocol::ClientMessage>(parsed);
  if (const auto* h = std::get_if<protocol::Hello>(&m)) {
    hello(s, *h);
    return;
  }
  if (!s.authenticated) {
    s.sendQueued(makeText(protocol::errorJson({"hello_required", "The first message must be a hello."})));
    ++stats_.refused;
    s.closeAfterFlush(websocket::close_code::policy_error, "hello_required");
    return;
  }
  if (std::holds_alternative<protocol::Heartbeat>(m)) {
    if (s.role == protocol::Role::kOperator && holder_ == s.id) {
      holder_heartbeat_ = now;
      ctx_.control.heartbeat(now);
    }
    return;
  }
  if (const auto* sub = std::get_if<protocol::Subscribe>(&m)) {
    subscribe(s, *sub);
    return;
  }
  if (const auto* js = std::get_if<protocol::Joystick>(&m)) {
    joystick(s, *js);
    return;
  }
  command(s, m);
}

void Hub::joystick(WsSession& s, const protocol::Joystick& js) {
  // A stream, not a command (no id, no ack): refusals are error frames, the connection stays.
  if (s.role == protocol::Role::kViewer) {
    s.sendQueued(makeText(protocol::errorJson({"forbidden", "A viewer may not send joystick input."})));
    return;
  }
  if (holder_ != s.id) {
    if (holder_ != 0) {
      s.sendQueued(makeText(protocol::errorJson({"authority_held", "Command authority is held by " + holder_label_ + "."})));
      return;
    }
    takeAuthority(s);
  }
  if (!ctx_.sim) {
    s.sendQueued(makeText(protocol::errorJson(
        {"not_simulated", "The real crane's joysticks are on CAN; joystick messages drive the simulated crane only."})));
    return;
  }
  crane::ActuatedVectorD axes;
  for (int j = 0; j < crane::kActuated; ++j) axes[j] = js.axes[j];
  ctx_.sim->setJoystick(axes, js.enable);
}

void Hub::hello(WsSession& s, const protocol::Hello& h) {
  if (s.authenticated) {
    s.sendQueued(makeText(protocol::errorJson({"bad_message", "hello was already received on this connection."})));
    return;
  }
  if (h.protocol && *h.protocol != protocol::kVersion) {
    s.sendQueued(makeText(protocol::errorJson(
        {"unsupported_protocol", "This server speaks protocol " + std::to_string(protocol::kVersion) + ", not " +
                                     std::to_string(*h.protocol) + "."})));
    ++stats_.refused;
    s.closeAfterFlush(websocket::close_code::policy_error, "unsupported_protocol");
    return;
  }
  const bool ok = tokenMatches(h.role == protocol::Role::kOperator ? config_.operator_tokens : config_.viewer_tokens,
                               h.token);
  if (!ok) {
    log::write(log::kWarning, "network", "%s (%s): wrong token for role %s: refused", s.name.c_str(), s.peer.c_str(),
               protocol::toString(h.role));
    s.sendQueued(makeText(protocol::errorJson({"bad_token", "The token does not open that role."})));
    ++stats_.refused;
    s.closeAfterFlush(websocket::close_code::policy_error, "bad_token");
    return;
  }
  if (shutting_down_) {
    s.sendQueued(makeText(protocol::errorJson({"shutting_down", "The service is shutting down."})));
    s.closeAfterFlush(websocket::close_code::going_away, "shutting_down");
    return;
  }
  s.authenticated = true;
  s.role = h.role;
  s.client = h.client;
  s.streams["status"].rate_hz = config_.status_hz;
  log::write(log::kInfo, "network", "%s (%s): %s%s%s", s.name.c_str(), s.peer.c_str(), protocol::toString(h.role),
             h.client.empty() ? "" : " ", h.client.c_str());
  if (h.role == protocol::Role::kOperator && holder_ == 0) takeAuthority(s);
  protocol::Welcome w = welcome_;
  w.session = s.name;
  w.role = h.role;
  w.authority = holder_ == s.id;
  w.authority_holder = holderName();
  s.sendQueued(makeText(protocol::welcomeJson(w)));
  event("connection", std::string(protocol::toString(h.role)) + " " + s.name + " connected from " + s.peer + ".", "",
        s.name);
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
    if (r.name == "map") s.sent_map = nullptr;
  }
  updateMapWanted();
  ack(s, sub.id);
}

void Hub::updateMapWanted() {
  double radius = 0;
  for (const auto& s : live()) {
    const auto it = s->streams.find("map");
    if (s->authenticated && it != s->streams.end() && it->second.rate_hz > 0) radius = std::max(radius, it->second.radius);
  }
  ctx_.perception.wantMap(radius);
}

void Hub::ack(WsSession& s, const std::string& id, const std::string& code, const std::string& message) {
  if (code.empty()) {
    s.sendQueued(makeText(protocol::ackJson(id)));
  } else {
    s.sendQueued(makeText(protocol::ackJson(id, protocol::ErrorInfo{code, message})));
  }
}

void Hub::refuse(WsSession& s, const std::string& id, const std::string& code, const std::string& message) {
  ack(s, id, code, message);
  if (code != "rate_limited") {
    event("refusal", "Refused " + s.name + "'s command " + id + ": " + message, code, s.name);
  }
}

void Hub::command(WsSession& s, const protocol::ClientMessage& m) {
  const std::string id = protocol::commandId(m);
  const std::string type = protocol::typeName(m);
  const double now = serviceTime();
  if (s.role == protocol::Role::kViewer) {
    refuse(s, id, "forbidden", "A viewer may not send " + type + " commands; this connection is read-only.");
    return;
  }
  if (!s.commands.take(now)) {
    refuse(s, id, "rate_limited", "Too many commands; at most " + std::to_string(static_cast<int>(config_.commands_per_s)) +
                                      " a second.");
    return;
  }
  if (shutting_down_) {
    refuse(s, id, "shutting_down", "The service is shutting down; the crane is being stopped.");
    return;
  }
  // STOP is taken from any operator, with or without authority: stopping is always safe.
  if (std::holds_alternative<protocol::Stop>(m)) {
    ctx_.control.submit(StopCommand{"operator_stop", s.name});
    ack(s, id);
    event("command", "Stop from " + s.name + ".", "operator_stop", s.name);
    return;
  }
  if (std::holds_alternative<protocol::Release>(m)) {
    if (holder_ != s.id) {
      refuse(s, id, "no_authority", "This connection does not hold command authority.");
      return;
    }
    releaseAuthority("released on request");
    ack(s, id);
    return;
  }
  // Everything else needs command authority, taken here when nobody holds it.
  if (holder_ != s.id) {
    if (holder_ != 0) {
      refuse(s, id, "authority_held", "Command authority is held by " + holder_label_ + ".");
      return;
    }
    takeAuthority(s);
  }
  if (std::holds_alternative<protocol::Claim>(m)) {
    ack(s, id);
    return;
  }
  if (const auto* g = std::get_if<protocol::Goal>(&m)) {
    const crane::GripperPose pose{g->pose.x, g->pose.y, g->pose.z, g->pose.yaw};
    crane::JointVectorD seed = crane::JointVectorD::Zero();
    if (latest_) {
      for (int i = 0; i < crane::kJoints; ++i) seed[i] = latest_->status.q[i];
    }
    crane::IkOptions ik;
    ik.ground_z = ctx_.ground_z;
    const crane::IkResult r = crane::solveInverseKinematics(ctx_.model, pose, seed, ik);
    if (!r.ok) {
      refuse(s, id, "goal_unreachable",
             std::string("No crane configuration reaches that gripper pose (") + crane::toString(r.failure) + "): " +
                 r.message);
      return;
    }
    if (latest_ && latest_->status.mode != "auto") {
      refuse(s, id, "wrong_mode",
             "Goals are driven in auto mode; the crane is in " + latest_->status.mode + " mode (switch to auto first).");
      return;
    }
    if (latest_ && !latest_->feedback_fresh) {
      refuse(s, id, "joint_feedback_stale", "No current joint readings from the crane, so it cannot be moved.");
      return;
    }
    if (!latest_ || latest_->status.map_version == 0 || latest_->status.map_age > ctx_.map_stale_s) {
      refuse(s, id, "map_stale",
             "The obstacle map is not ready (no recent scan), so no path can be planned yet; try again shortly.");
      return;
    }
    ctx_.control.submit(GoalCommand{pose, s.name});
    ack(s, id);
    char text[160];
    std::snprintf(text, sizeof text, "Goal x %.2f, y %.2f, z %.2f m, yaw %.2f rad from %s.", pose.x, pose.y, pose.z,
                  pose.yaw, s.name.c_str());
    event("command", text, "", s.name);
    return;
  }
  if (const auto* mode = std::get_if<protocol::ModeRequest>(&m)) {
    const std::optional<assist::Mode> wanted = assist::parseMode(mode->mode);
    if (!wanted) {  // the schema's enum makes this unreachable; kept for a future mode
      refuse(s, id, "mode_unavailable", "Mode '" + mode->mode + "' is not offered.");
      return;
    }
    ctx_.control.submit(ModeCommand{*wanted, s.name});
    ack(s, id);
    event("command", "Mode " + mode->mode + " requested by " + s.name + ".", "", s.name);
    return;
  }
  if (std::holds_alternative<protocol::Resume>(m)) {
    const bool stopped = latest_ && (latest_->status.state == "stopped" || latest_->status.state == "stopping");
    const bool joystick_mode = latest_ && latest_->status.mode != "auto";
    if (!stopped || (!latest_->status.goal && !joystick_mode)) {
      refuse(s, id, "nothing_to_resume", "There is no stopped goal to resume.");
      return;
    }
    ctx_.control.submit(ResumeCommand{s.name});
    ack(s, id);
    event("command", "Resume from " + s.name + ".", "", s.name);
    return;
  }
  if (const auto* d = std::get_if<protocol::Disturb>(&m)) {
    if (!ctx_.sim) {
      refuse(s, id, "not_simulated", "Pulling the gripper exists only on the simulated crane.");
      return;
    }
    ctx_.sim->disturb(Eigen::Vector3d(d->force[0], d->force[1], d->force[2]), d->duration);
    ack(s, id);
    char text[160];
    std::snprintf(text, sizeof text, "Pull on the gripper (%.0f, %.0f, %.0f) N for %.2f s from %s.", d->force[0],
                  d->force[1], d->force[2], d->duration, s.name.c_str());
    event("command", text, "", s.name);
    return;
  }
  if (const auto* e = std::get_if<protocol::SceneEdit>(&m)) {
    if (!ctx_.sim) {
      refuse(s, id, "not_simulated", "Scene edits exist only on the simulated crane.");
      return;
    }
    std::string text;
    switch (e->op) {
      case protocol::SceneEdit::Op::kAdd: {
        std::string added;
        if (const auto* b = std::get_if<protocol::SceneBox>(&e->object)) {
          perception::Box box;
          box.center = Eigen::Vector3d(b->center[0], b->center[1], b->center[2]);
          box.size = Eigen::Vector3d(b->size[0], b->size[1], b->size[2]);
          box.yaw = b->yaw;
          added = ctx_.sim->add(e->object_id.empty() ? id : e->object_id, box);
          text = "Box '" + added + "' added";
        } else if (const auto* c = std::get_if<protocol::SceneCylinder>(&e->object)) {
          perception::Cylinder cyl;
          cyl.base = Eigen::Vector3d(c->base[0], c->base[1], c->base[2]);
          cyl.radius = c->radius;
          cyl.height = c->height;
          added = ctx_.sim->add(e->object_id.empty() ? id : e->object_id, cyl);
          text = "Cylinder '" + added + "' added";
        }
        if (added.empty()) {
          refuse(s, id, "object_exists", "An object named '" + id + "' exists already.");
          return;
        }
        break;
      }
      case protocol::SceneEdit::Op::kRemove:
        if (!ctx_.sim->remove(e->object_id)) {
          refuse(s, id, "unknown_object", "No object with id '" + e->object_id + "'.");
          return;
        }
        text = "Object '" + e->object_id + "' removed";
        break;
      case protocol::SceneEdit::Op::kClear:
        ctx_.sim->clear();
        text = "All obstacles removed";
        break;
    }
    ack(s, id);
    event("command", text + " by " + s.name + ".", "", s.name);
    return;
  }
  refuse(s, id, "bad_message", "'" + type + "' is not a command this server handles.");
}

void Hub::event(const std::string& kind, const std::string& text, const std::string& code, const std::string& session) {
  protocol::Event e;
  e.time = serviceTime();
  e.kind = kind;
  e.text = text;
  e.code = code;
  e.session = session;
  broadcastEvent(e);
}

void Hub::broadcastEvent(const protocol::Event& e) {
  const Text text = makeText(protocol::eventJson(e));
  for (const auto& s : live()) {
    if (s->authenticated) s->sendQueued(text);
  }
}

Text Hub::edfSlice(const perception::DistanceFieldSnapshot& field, double z) {
  const perception::GridSpec& g = field.grid();
  const int iz = std::clamp(static_cast<int>(std::floor((z - g.min_corner.z()) / g.resolution)), 0, g.size.z() - 1);
  if (field.version() != edf_version_) {
    edf_cache_.clear();
    edf_version_ = field.version();
  }
  if (auto it = edf_cache_.find(iz); it != edf_cache_.end()) return it->second;
  protocol::EdfSlice s;
  s.version = field.version();
  s.stamp = field.stamp();
  s.z = static_cast<float>(g.min_corner.z() + (iz + 0.5) * g.resolution);
  s.x0 = static_cast<float>(g.min_corner.x() + 0.5 * g.resolution);
  s.y0 = static_cast<float>(g.min_corner.y() + 0.5 * g.resolution);
  s.resolution = static_cast<float>(g.resolution);
  s.max_distance = static_cast<float>(field.maxDistance());
  s.nx = static_cast<std::uint32_t>(g.size.x());
  s.ny = static_cast<std::uint32_t>(g.size.y());
  s.cells.resize(static_cast<std::size_t>(s.nx) * s.ny);
  const double scale = 255.0 / field.maxDistance();
  for (int y = 0; y < g.size.y(); ++y) {
    for (int x = 0; x < g.size.x(); ++x) {
      const double d = field.cellDistance(g.index(x, y, iz));
      s.cells[static_cast<std::size_t>(y) * s.nx + x] =
          static_cast<std::uint8_t>(std::clamp(std::lround(d * scale), 0L, 255L));
    }
  }
  Text t = makeText(protocol::encodeEdfSlice(s));
  edf_cache_[iz] = t;
  return t;
}

void Hub::deliver(const std::shared_ptr<const ControlSnapshot>& snap) {
  latest_ = snap;
  const double now = snap->status.time;
  const double tolerance = 0.5 / config_.control_hz;
  protocol::Status status = snap->status;
  status.authority_holder = holderName();
  const Text status_text = makeText(protocol::statusJson(status));
  std::vector<Text> events;
  for (const protocol::Event& e : snap->events) events.push_back(makeText(protocol::eventJson(e)));
  Text horizon_text;
  if (snap->reference.get() != last_reference_) {
    last_reference_ = snap->reference.get();
    reference_text_ = snap->reference ? makeText(protocol::referenceJson(*snap->reference)) : nullptr;
  }
  const Text map_text = ctx_.perception.mapMessage();

  for (const auto& s : live()) {
    if (!s->authenticated) continue;
    for (const Text& e : events) s->sendQueued(e);
    auto& streams = s->streams;
    if (auto st = streams.find("status"); st != streams.end() && due(st->second, now, tolerance)) {
      st->second.last_sent = now;
      s->sendQueued(status_text);
    }
    if (auto st = streams.find("horizon"); st != streams.end() && due(st->second, now, tolerance) &&
                                           !snap->horizon.frames.empty()) {
      st->second.last_sent = now;
      if (!horizon_text) horizon_text = makeText(protocol::horizonJson(snap->horizon));
      s->sendSlot(kSlotHorizon, horizon_text, false);
    }
    if (auto st = streams.find("reference"); st != streams.end() && st->second.rate_hz > 0 && snap->reference &&
                                             s->sent_plan != snap->reference->plan_id) {
      s->sent_plan = snap->reference->plan_id;
      s->sendSlot(kSlotReference, reference_text_, false);
    }
    if (auto st = streams.find("map"); st != streams.end() && map_text && s->sent_map != map_text.get() &&
                                       due(st->second, now, tolerance)) {
      st->second.last_sent = now;
      s->sent_map = map_text.get();
      s->sendSlot(kSlotMap, map_text, false);
    }
    if (auto st = streams.find("edf_slice"); st != streams.end() && snap->field && due(st->second, now, tolerance)) {
      st->second.last_sent = now;
      s->sendSlot(kSlotEdf, edfSlice(*snap->field, st->second.z), true);
    }
  }
}

void Hub::beginShutdown() {
  if (shutting_down_) return;
  shutting_down_ = true;
  event("state", "The assist service is shutting down; the crane is being brought to rest.", "service_shutdown", "");
}

void Hub::closeAll() {
  for (const auto& s : live()) s->closeAfterFlush(websocket::close_code::going_away, "shutting_down");
}

std::string Hub::health() const {
  nlohmann::json j;
  j["ok"] = latest_ != nullptr;
  j["state"] = latest_ ? latest_->status.state : "starting";
  j["sessions"] = sessions_.size();
  j["authority_holder"] = holderName();
  j["protocol"] = protocol::kVersion;
  return j.dump();
}

// ---- HTTP --------------------------------------------------------------------------------

class HttpSession : public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(tcp::socket&& socket, Hub& hub, std::string web_root)
      : stream_(std::move(socket)), hub_(hub), web_root_(std::move(web_root)) {
    beast::error_code ec;
    const auto ep = stream_.socket().remote_endpoint(ec);
    peer_ = ec ? "?" : ep.address().to_string() + ":" + std::to_string(ep.port());
  }
  void run() { net::dispatch(stream_.get_executor(), beast::bind_front_handler(&HttpSession::doRead, shared_from_this())); }

 private:
  void doRead() {
    parser_.emplace();
    parser_->header_limit(16 * 1024);
    parser_->body_limit(16 * 1024);
    stream_.expires_after(std::chrono::seconds(30));
    http::async_read(stream_, buffer_, *parser_, beast::bind_front_handler(&HttpSession::onRead, shared_from_this()));
  }

  void onRead(beast::error_code ec, std::size_t) {
    if (ec == http::error::end_of_stream) {
      stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
      return;
    }
    if (ec) return;
    http::request<http::string_body>& req = parser_->get();
    if (websocket::is_upgrade(req)) {
      upgrade(parser_->release());
      return;
    }
    serve(req);
  }

  void upgrade(http::request<http::string_body> req) {
    const std::string target(req.target());
    if (target != "/ws" && target.rfind("/ws?", 0) != 0) {
      respondText(req, http::status::not_found, "WebSocket endpoint is /ws\n");
      return;
    }
    const auto origin = req.find(http::field::origin);
    if (origin != req.end()) {
      const std::string o(origin->value());
      const auto& allowed = hub_.config().allowed_origins;
      if (std::find(allowed.begin(), allowed.end(), o) == allowed.end()) {
        log::write(log::kWarning, "network", "%s: WebSocket from origin '%s' refused (not in allowed_origins)",
                   peer_.c_str(), o.c_str());
        ++hub_.stats().refused;
        respondText(req, http::status::forbidden, "Origin not allowed\n");
        return;
      }
    }
    if (hub_.count() >= hub_.config().max_sessions) {
      ++hub_.stats().refused;
      respondText(req, http::status::service_unavailable, "Too many connections\n");
      return;
    }
    std::make_shared<WsSession>(stream_.release_socket(), hub_, hub_.nextId(), peer_)->run(std::move(req));
  }

  // Writes a response (kept alive by the handler), then reads the next request on a
  // kept-alive connection or shuts the sending side down.
  template <class Response>
  void send(std::shared_ptr<Response> res) {
    http::async_write(stream_, *res, [self = shared_from_this(), res](beast::error_code ec, std::size_t) {
      if (ec) return;
      if (!res->keep_alive()) {
        self->stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
        return;
      }
      self->doRead();
    });
  }

  void respondText(const http::request<http::string_body>& req, http::status status, const std::string& body,
                   const std::string& type = "text/plain; charset=utf-8") {
    auto res = std::make_shared<http::response<http::string_body>>(status, req.version());
    res->set(http::field::server, kServerName);
    res->set(http::field::content_type, type);
    res->set(http::field::cache_control, "no-store");
    res->keep_alive(req.keep_alive() && status == http::status::ok);
    if (req.method() != http::verb::head) res->body() = body;
    res->prepare_payload();
    send(std::move(res));
  }

  void serve(const http::request<http::string_body>& req) {
    if (req.method() != http::verb::get && req.method() != http::verb::head) {
      respondText(req, http::status::method_not_allowed, "GET or HEAD only\n");
      return;
    }
    std::string path(req.target());
    if (const auto q = path.find('?'); q != std::string::npos) path.resize(q);
    if (path == "/health") {
      respondText(req, http::status::ok, hub_.health() + "\n", "application/json");
      return;
    }
    if (path.empty() || path[0] != '/' || path.find("..") != std::string::npos || path.find('\0') != std::string::npos) {
      respondText(req, http::status::bad_request, "Bad path\n");
      return;
    }
    if (path == "/") path = "/index.html";
    if (path == "/dashboard" || path == "/dashboard/") path = "/dashboard.html";
    const fs::path file = fs::path(web_root_) / path.substr(1);
    std::error_code fec;
    if (web_root_.empty() || !fs::is_regular_file(file, fec)) {
      respondText(req, http::status::not_found, "Not found: " + path + "\n");
      return;
    }
    http::file_body::value_type body;
    beast::error_code ec;
    body.open(file.c_str(), beast::file_mode::scan, ec);
    if (ec) {
      respondText(req, http::status::internal_server_error, "Cannot read " + path + "\n");
      return;
    }
    const auto size = body.size();
    if (req.method() == http::verb::head) {
      respondText(req, http::status::ok, "", mimeType(file));
      return;
    }
    auto res = std::make_shared<http::response<http::file_body>>(std::piecewise_construct,
                                                                  std::make_tuple(std::move(body)),
                                                                  std::make_tuple(http::status::ok, req.version()));
    res->set(http::field::server, kServerName);
    res->set(http::field::content_type, mimeType(file));
    res->set("X-Content-Type-Options", "nosniff");
    res->content_length(size);
    res->keep_alive(req.keep_alive());
    send(std::move(res));
  }

  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  Hub& hub_;
  std::string web_root_;
  std::string peer_;
};

}  // namespace

// ---- NetworkServer -----------------------------------------------------------------------

struct NetworkServer::Impl {
  explicit Impl(const NetworkContext& c) : ctx(c), ioc(1), acceptor(ioc), hub(c, ioc) {}

  void accept() {
    acceptor.async_accept(net::make_strand(ioc), [this](beast::error_code ec, tcp::socket socket) {
      if (ec) {
        if (ec != net::error::operation_aborted) {
          log::write(log::kWarning, "network", "accept: %s", ec.message().c_str());
          accept();
        }
        return;
      }
      // Small frames (acks, status) go out at once: without TCP_NODELAY, Nagle holds a
      // frame behind an unacknowledged one until the peer's delayed ACK (40 ms on Linux).
      beast::error_code nodelay_ec;
      socket.set_option(tcp::no_delay(true), nodelay_ec);
      std::make_shared<HttpSession>(std::move(socket), hub, ctx.config.web_root)->run();
      accept();
    });
  }

  NetworkContext ctx;
  net::io_context ioc;
  tcp::acceptor acceptor;
  Hub hub;
  std::vector<IoAttachment*> attachments;
  std::vector<IoAttachment*> attached;
  std::thread thread;
  int port = 0;
  std::atomic<bool> running{false};
  mutable std::mutex stats_mutex;
  NetworkStats stats_copy;
};

NetworkServer::NetworkServer(const NetworkContext& context) : impl_(std::make_unique<Impl>(context)) {}

NetworkServer::~NetworkServer() { stop(); }

void NetworkServer::attach(IoAttachment& client) { impl_->attachments.push_back(&client); }

void NetworkServer::start() {
  Impl& im = *impl_;
  beast::error_code ec;
  const auto address = net::ip::make_address(im.ctx.config.bind_address, ec);
  if (ec) throw std::runtime_error("server.bind_address: '" + im.ctx.config.bind_address + "' is not an IP address");
  const tcp::endpoint endpoint(address, static_cast<unsigned short>(im.ctx.config.port));
  im.acceptor.open(endpoint.protocol(), ec);
  if (!ec) im.acceptor.set_option(net::socket_base::reuse_address(true), ec);
  if (!ec) im.acceptor.bind(endpoint, ec);
  if (!ec) im.acceptor.listen(net::socket_base::max_listen_connections, ec);
  if (ec) {
    throw std::runtime_error("cannot listen on " + im.ctx.config.bind_address + ":" +
                             std::to_string(im.ctx.config.port) + ": " + ec.message());
  }
  im.port = im.acceptor.local_endpoint().port();
  if (!im.ctx.config.web_root.empty() && !fs::is_directory(im.ctx.config.web_root)) {
    log::write(log::kWarning, "network", "web_root '%s' does not exist: HTTP pages answer 404",
               im.ctx.config.web_root.c_str());
  }
  for (IoAttachment* a : im.attachments) {
    try {
      a->attach(im.ioc);
    } catch (...) {
      for (IoAttachment* done : im.attached) done->detach();
      im.attached.clear();
      throw;
    }
    im.attached.push_back(a);
  }
  im.accept();
  im.hub.startTimers();
  im.running = true;
  im.thread = std::thread([&im] {
    for (;;) {
      try {
        im.ioc.run();
        return;
      } catch (const std::exception& e) {
        // A handler threw: log it and keep serving; one bad message must not end the service.
        log::write(log::kError, "network", "handler failed: %s", e.what());
      }
    }
  });
  setRealtimePriority(im.thread, im.ctx.config.network_realtime_priority, "network");
  log::write(log::kInfo, "network", "listening on %s:%d (WebSocket /ws, web files from %s)",
             im.ctx.config.bind_address.c_str(), im.port, im.ctx.config.web_root.c_str());
}

int NetworkServer::port() const { return impl_->port; }

void NetworkServer::publish(std::shared_ptr<const ControlSnapshot> snapshot) {
  if (!impl_->running.load()) return;
  net::post(impl_->ioc, [this, snap = std::move(snapshot)] {
    impl_->hub.snapshot(snap);
    std::lock_guard lock(impl_->stats_mutex);
    impl_->stats_copy = impl_->hub.stats();
    impl_->stats_copy.sessions = impl_->hub.count();
  });
}

void NetworkServer::beginShutdown() {
  if (!impl_->running.load()) return;
  net::post(impl_->ioc, [this] { impl_->hub.beginShutdown(); });
}

void NetworkServer::stop() {
  Impl& im = *impl_;
  if (!im.running.exchange(false)) {
    for (IoAttachment* a : im.attached) a->detach();  // start() failed after attaching
    im.attached.clear();
    return;
  }
  net::post(im.ioc, [&im] {
    beast::error_code ec;
    im.acceptor.close(ec);
    im.hub.stopTimers();
    im.hub.closeAll();
  });
  // Give the close handshakes a moment, then stop whatever is left.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(2);
  for (;;) {
    std::size_t open = 0;
    {
      auto p = std::make_shared<std::promise<std::size_t>>();
      auto f = p->get_future();
      net::post(im.ioc, [&im, p] { p->set_value(im.hub.count()); });
      if (f.wait_for(std::chrono::milliseconds(200)) == std::future_status::ready) open = f.get();
    }
    if (open == 0 || std::chrono::steady_clock::now() > deadline) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  im.ioc.stop();
  if (im.thread.joinable()) im.thread.join();
  for (IoAttachment* a : im.attached) a->detach();
  im.attached.clear();
}

NetworkStats NetworkServer::stats() const {
  std::lock_guard lock(impl_->stats_mutex);
  return impl_->stats_copy;
}

}  // namespace craneassist::server
