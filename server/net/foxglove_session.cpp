#include "server/net/foxglove_session.hpp"

#include <chrono>

#include <boost/asio/buffer.hpp>
#include <boost/beast/core/bind_handler.hpp>
#include <boost/beast/core/buffers_to_string.hpp>
#include <boost/beast/websocket.hpp>

#include "server/clock.hpp"
#include "server/log.hpp"
#include "server/net/foxglove_hub.hpp"

namespace craneassist::server::net {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace asio = boost::asio;
using tcp = asio::ip::tcp;

namespace {
std::chrono::steady_clock::duration seconds(double s) {
  return std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(s));
}
// Idle: a client that sends nothing, not even a pong to Beast's keep-alive ping, for this
// long is gone (Foxglove sends nothing once subscribed, but answers pings).
constexpr double kIdle_s = 20.0;
}  // namespace

FoxgloveSession::FoxgloveSession(FlexStream&& stream, FoxgloveHub& hub, std::uint64_t session_id, std::string peer_address,
                                 std::string peer_name, Admission::Ticket admission_ticket)
    : id(session_id),
      name("f" + std::to_string(session_id)),
      address(std::move(peer_address)),
      peer(std::move(peer_name)),
      ticket(admission_ticket),
      ws_(std::move(stream)),
      hub_(hub),
      read_timer_(ws_.get_executor()),
      frames_(hub.config().viewer_frames_per_s, hub.config().viewer_frame_burst) {}

void FoxgloveSession::run(Request request) {
  beast::get_lowest_layer(ws_).expires_never();
  websocket::stream_base::timeout t = websocket::stream_base::timeout::suggested(beast::role_type::server);
  t.handshake_timeout = seconds(hub_.config().hello_timeout_s);
  t.idle_timeout = seconds(kIdle_s);
  t.keep_alive_pings = true;
  ws_.set_option(t);
  ws_.set_option(websocket::stream_base::decorator([](websocket::response_type& res) {
    res.set(http::field::server, kServerName);
    res.set(http::field::sec_websocket_protocol, kFoxgloveSubprotocol);
  }));
  ws_.read_message_max(hub_.config().viewer_message_bytes);
  ws_.async_accept(request, beast::bind_front_handler(&FoxgloveSession::onAccept, shared_from_this()));
}

void FoxgloveSession::onAccept(beast::error_code ec) {
  if (ec) {
    log::write(log::kDebug, "network", "%s: Foxglove handshake failed: %s", peer.c_str(), ec.message().c_str());
    finish();
    return;
  }
  open_ = true;
  hub_.opened(shared_from_this());
  doRead();
}

void FoxgloveSession::doRead() {
  if (finished_ || closing_) return;
  ws_.async_read(buffer_, beast::bind_front_handler(&FoxgloveSession::onRead, shared_from_this()));
}

void FoxgloveSession::onRead(beast::error_code ec, std::size_t) {
  if (ec) {
    if (ec == websocket::error::message_too_big) {
      log::write(log::kWarning, "network", "%s (%s): Foxglove frame over the viewer limit: closed", name.c_str(), peer.c_str());
    }
    finish();
    return;
  }
  const bool binary = !ws_.got_text();
  std::string text = beast::buffers_to_string(buffer_.data());
  buffer_.consume(buffer_.size());
  hub_.message(*this, text, binary);
  if (closing_ || finished_) return;
  const double now = serviceTime();
  if (frames_.take(now)) {
    doRead();
    return;
  }
  // No token: the next frame is read once there is one (TCP holds the client back).
  read_timer_.expires_after(seconds(frames_.waitFor(now)));
  read_timer_.async_wait([self = shared_from_this()](beast::error_code e) {
    if (!e) self->doRead();
  });
}

void FoxgloveSession::push(Out out) {
  if (!open_ || closing_) return;
  if (queue_.size() >= hub_.config().queue_messages) {
    log::write(log::kWarning, "network", "%s (%s): %zu Foxglove messages waiting: the client is not reading, closed",
               name.c_str(), peer.c_str(), queue_.size());
    ++hub_.stats().closed_slow;
    abort();
    return;
  }
  queue_.push_back(std::move(out));
  doWrite();
}

void FoxgloveSession::sendText(const Text& json) { push(Out{json, false, 0, 0}); }

void FoxgloveSession::sendQueued(std::uint32_t subscription, std::uint64_t ns, const Text& payload) {
  push(Out{payload, true, subscription, ns});
}

void FoxgloveSession::sendLatest(std::uint32_t subscription, std::uint64_t ns, const Text& payload) {
  if (!open_ || closing_) return;
  Out& slot = latest_[subscription];
  if (slot.text) ++hub_.stats().foxglove_replaced;
  slot = Out{payload, true, subscription, ns};
  doWrite();
}

void FoxgloveSession::abort() {
  if (finished_) return;
  closing_ = true;
  queue_.clear();
  latest_.clear();
  beast::error_code ignored;
  beast::get_lowest_layer(ws_).socket().shutdown(tcp::socket::shutdown_both, ignored);
  beast::get_lowest_layer(ws_).close();
  finish();
}

void FoxgloveSession::doWrite() {
  if (write_pending_ || !open_ || finished_) return;
  if (!queue_.empty()) {
    writing_ = std::move(queue_.front());
    queue_.pop_front();
  } else {
    if (latest_.empty()) return;
    // Round robin over the subscriptions, so that a slow reader still sees every channel.
    auto it = latest_.lower_bound(next_latest_);
    if (it == latest_.end()) it = latest_.begin();
    next_latest_ = it->first + 1;
    writing_ = std::move(it->second);
    latest_.erase(it);
  }
  write_pending_ = true;
  write_since_ = serviceTime();
  auto done = beast::bind_front_handler(&FoxgloveSession::onWrite, shared_from_this());
  if (!writing_.data) {
    ws_.text(true);
    ws_.async_write(asio::buffer(*writing_.text), std::move(done));
    return;
  }
  // Message Data: opcode 0x01, subscription id (uint32 LE), timestamp in ns (uint64 LE).
  header_[0] = 0x01;
  for (int b = 0; b < 4; ++b) header_[1 + b] = static_cast<unsigned char>(writing_.subscription >> (8 * b));
  for (int b = 0; b < 8; ++b) header_[5 + b] = static_cast<unsigned char>(writing_.ns >> (8 * b));
  const std::array<asio::const_buffer, 2> frame{asio::buffer(header_), asio::buffer(*writing_.text)};
  ws_.binary(true);
  ws_.async_write(frame, std::move(done));
}

void FoxgloveSession::onWrite(beast::error_code ec, std::size_t bytes) {
  write_pending_ = false;
  writing_ = Out{};
  write_since_ = -1;
  if (ec) {
    finish();
    return;
  }
  ++hub_.stats().frames_out;
  ++hub_.stats().foxglove_messages;
  hub_.stats().bytes_out += bytes;
  doWrite();
}

void FoxgloveSession::finish() {
  if (finished_) return;
  finished_ = true;
  open_ = false;
  read_timer_.cancel();
  hub_.closed(*this);
}

}  // namespace craneassist::server::net
