#include "server/net/ws_session.hpp"

#include <chrono>

#include <boost/asio/buffer.hpp>
#include <boost/beast/core/bind_handler.hpp>
#include <boost/beast/core/buffers_to_string.hpp>
#include <boost/beast/websocket.hpp>

#include "server/clock.hpp"
#include "server/log.hpp"
#include "server/net/hub.hpp"

namespace craneassist::server::net {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace asio = boost::asio;
using tcp = asio::ip::tcp;

namespace {
constexpr std::size_t kHolderQueueFactor = 4;  // the holder's queue may grow to this many times the limit

std::chrono::steady_clock::duration seconds(double s) {
  return std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(s));
}
}  // namespace

WsSession::WsSession(FlexStream&& stream, Hub& hub, std::uint64_t session_id, std::string peer_address,
                     std::string peer_name, Admission::Ticket admission_ticket)
    : id(session_id),
      name("s" + std::to_string(session_id)),
      address(std::move(peer_address)),
      peer(std::move(peer_name)),
      ticket(admission_ticket),
      commands(hub.config().commands_per_s, hub.config().command_burst),
      ws_(std::move(stream)),
      hub_(hub),
      hello_timer_(ws_.get_executor()),
      read_timer_(ws_.get_executor()),
      frames_(hub.config().viewer_frames_per_s, hub.config().viewer_frame_burst) {}

void WsSession::run(Request request) {
  beast::get_lowest_layer(ws_).expires_never();
  // Beast's server defaults (30 s handshake, idle timeout) are replaced by ours: the hello
  // deadline before the hello, the lease's pings for the holder after it.
  websocket::stream_base::timeout t = websocket::stream_base::timeout::suggested(beast::role_type::server);
  t.handshake_timeout = seconds(hub_.config().hello_timeout_s);
  ws_.set_option(t);
  ws_.set_option(websocket::stream_base::decorator(
      [](websocket::response_type& res) { res.set(http::field::server, kServerName); }));
  ws_.read_message_max(hub_.config().hello_message_bytes);
  ws_.control_callback([this](websocket::frame_type kind, beast::string_view payload) { onControl(kind, payload); });
  // The hello deadline runs from the upgrade request, so a slow handshake counts too.
  hello_timer_.expires_after(seconds(hub_.config().hello_timeout_s));
  hello_timer_.async_wait(beast::bind_front_handler(&WsSession::onHelloTimeout, shared_from_this()));
  ws_.async_accept(request, beast::bind_front_handler(&WsSession::onAccept, shared_from_this()));
}

void WsSession::authenticated(protocol::Role r, std::size_t message_bytes, double frames_per_s, double frame_burst) {
  is_authenticated = true;
  role = r;
  hello_timer_.cancel();
  ws_.read_message_max(message_bytes);
  frames_ = TokenBucket(frames_per_s, frame_burst);
  last_pong_ = serviceTime();
}

void WsSession::onAccept(beast::error_code ec) {
  if (ec) {
    log::write(log::kDebug, "network", "%s: WebSocket handshake failed: %s", peer.c_str(), ec.message().c_str());
    finish();
    return;
  }
  open_ = true;
  hub_.opened(shared_from_this());
  doRead();
}

void WsSession::onHelloTimeout(beast::error_code ec) {
  if (ec || is_authenticated || finished_ || refusing) return;
  if (!open_) {  // the handshake itself did not finish in time
    abort();
    return;
  }
  hub_.helloTimedOut(*this);
}

void WsSession::doRead() {
  if (finished_ || closing_) return;
  ws_.async_read(buffer_, beast::bind_front_handler(&WsSession::onRead, shared_from_this()));
}

void WsSession::onRead(beast::error_code ec, std::size_t) {
  if (ec) {
    if (ec == websocket::error::message_too_big) {
      log::write(log::kWarning, "network", "%s (%s): frame over the %s limit: closed", name.c_str(), peer.c_str(),
                 is_authenticated ? protocol::toString(role) : "hello");
    }
    finish();
    return;
  }
  const bool binary = !ws_.got_text();
  std::string text = beast::buffers_to_string(buffer_.data());
  buffer_.consume(buffer_.size());
  const bool exempt = hub_.message(*this, text, binary);
  if (closing_ || finished_) return;
  const double now = serviceTime();
  if (exempt || frames_.take(now)) {
    doRead();
    return;
  }
  // No token: the next frame is read once there is one (TCP holds the client back).
  read_timer_.expires_after(seconds(frames_.waitFor(now)));
  read_timer_.async_wait([self = shared_from_this()](beast::error_code e) {
    if (!e) self->doRead();
  });
}

void WsSession::onControl(websocket::frame_type kind, beast::string_view payload) {
  if (finished_) return;
  const double now = serviceTime();
  if (kind == websocket::frame_type::ping) {
    if (!frames_.take(now)) {
      log::write(log::kWarning, "network", "%s (%s): pings beyond the frame limit: closed", name.c_str(), peer.c_str());
      hub_.stats().closed_flooding++;
      abort();
    }
    return;
  }
  if (kind == websocket::frame_type::pong && pinging_ && payload == std::to_string(ping_serial_)) {
    pinging_ = false;
    last_pong_ = now;
    if (stalled) {
      stalled = false;
      log::write(log::kInfo, "network", "%s (%s) reads again", name.c_str(), peer.c_str());
    }
  }
}

void WsSession::sendQueued(const Text& text, bool exempt) {
  if (!open_ || closing_) return;
  std::size_t limit = hub_.config().queue_messages;
  if (hub_.holds(*this)) limit *= kHolderQueueFactor;
  if (!exempt && counted_ >= limit) {
    log::write(log::kWarning, "network", "%s (%s): %zu messages waiting: the client is not reading, closed",
               name.c_str(), peer.c_str(), queue_.size());
    ++hub_.stats().closed_slow;
    abort();
    return;
  }
  queue_.emplace_back(text, exempt);
  if (!exempt) ++counted_;
  doWrite();
}

void WsSession::sendSlot(Slot slot, const Text& payload, bool binary) {
  if (!open_ || closing_) return;
  slots_[slot] = payload;
  slot_binary_[slot] = binary;
  doWrite();
}

void WsSession::ping() {
  if (!open_ || closing_ || pinging_) return;  // one ping outstanding: its pong is what counts
  ping_wanted_ = true;
  doWrite();
}

void WsSession::closeAfterFlush(CloseCode code, const std::string& reason, double grace_s) {
  if (!open_ || closing_) return;
  closing_ = true;
  close_reason_ = websocket::close_reason(code, reason);
  for (std::size_t k = 1; k < slots_.size(); ++k) slots_[k].reset();  // previews are dropped
  // A peer that never answers the close (or never reads) does not keep its session: a
  // grace for the flush and the close handshake, then the socket is closed.
  read_timer_.cancel();
  hello_timer_.expires_after(seconds(grace_s));
  hello_timer_.async_wait([self = shared_from_this()](beast::error_code ec) {
    if (!ec && !self->finished_) self->abort();
  });
  doWrite();
}

void WsSession::refuseAfter(double delay_s, const Text& text, CloseCode code, const std::string& reason) {
  refusing = true;
  read_timer_.cancel();
  hello_timer_.expires_after(seconds(delay_s));
  hello_timer_.async_wait([self = shared_from_this(), text, code, reason](beast::error_code ec) {
    if (ec || self->finished_) return;
    self->sendQueued(text, true);
    self->closeAfterFlush(code, reason, kPendingGrace_s);
  });
}

void WsSession::abort() {
  if (finished_) return;
  closing_ = true;
  queue_.clear();
  counted_ = 0;
  for (Text& s : slots_) s.reset();
  beast::error_code ignored;
  beast::get_lowest_layer(ws_).socket().shutdown(tcp::socket::shutdown_both, ignored);
  beast::get_lowest_layer(ws_).close();
  finish();
}

void WsSession::doWrite() {
  if (writing_ || pinging_write_ || !open_) return;
  if (ping_wanted_ && !closing_) {
    ping_wanted_ = false;
    pinging_ = true;
    pinging_write_ = true;
    ++ping_serial_;
    write_since_ = serviceTime();
    ws_.async_ping(websocket::ping_data(std::to_string(ping_serial_)),
                   [self = shared_from_this()](beast::error_code ec) {
                     self->pinging_write_ = false;
                     self->write_since_ = -1;
                     if (ec) {
                       self->finish();
                       return;
                     }
                     self->doWrite();
                   });
    return;
  }
  bool binary = false;
  if (!queue_.empty()) {
    writing_ = std::move(queue_.front().first);
    if (!queue_.front().second) --counted_;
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
  write_since_ = serviceTime();
  ws_.async_write(asio::buffer(*writing_), beast::bind_front_handler(&WsSession::onWrite, shared_from_this()));
}

void WsSession::onWrite(beast::error_code ec, std::size_t bytes) {
  writing_.reset();
  write_since_ = -1;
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
  read_timer_.cancel();
  hub_.closed(*this);
}

}  // namespace craneassist::server::net
