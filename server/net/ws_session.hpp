// One WebSocket connection: its stream, its read loop with back-pressure, its write
// queue and latest-only slots, its pings. The Hub (hub.hpp) decides; the session carries
// out. Network thread only.
//
// Slow clients, one policy in one place:
// - a write that has waited write_stall_s for the client closes the session (the hub's
//   tick checks), except the authority holder's (its pings decide);
// - events and acks: an ordered queue; past queue_messages the session is closed, except
//   the authority holder (a holder that stops reading loses authority by its pings
//   instead) and acks marked exempt (STOP's);
// - status: latest only (a newer status replaces one not yet written);
// - previews (reference, horizon, map, edf_slice): latest only, after status;
// - one write outstanding; a ping, when one is wanted, goes before the queue.
// Reading: after each frame the session takes a token of its frame bucket; with none left
// the next read waits for one, so a flooding client is slowed by TCP itself and costs the
// thread nothing more. Pings count against the same bucket; a ping beyond it closes.
#pragma once

#include <array>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <string>

#include <boost/asio/steady_timer.hpp>
#include <boost/beast/core/flat_buffer.hpp>
#include <boost/beast/http/message.hpp>
#include <boost/beast/http/string_body.hpp>
#include <boost/beast/websocket/stream.hpp>

#include "protocol/messages.hpp"
#include "server/net/admission.hpp"
#include "server/net/flex_stream.hpp"
#include "server/net/token_bucket.hpp"

namespace craneassist::server::net {

// The Server header of every HTTP and WebSocket answer.
inline constexpr const char* kServerName = "craneassist";
// A connection refused (before or at its hello) gets this long for its answer to go out,
// then the socket is closed.
inline constexpr double kPendingGrace_s = 0.25;

using Text = std::shared_ptr<const std::string>;
inline Text makeText(std::string s) { return std::make_shared<const std::string>(std::move(s)); }

enum Slot { kSlotStatus = 0, kSlotReference, kSlotHorizon, kSlotMap, kSlotEdf, kSlotCount };

struct StreamState {
  double rate_hz = 0;  // 0: not subscribed
  double last_sent = -1e9;
  double z = 1.0;      // edf_slice height
  double radius = 12;  // map radius
};

class Hub;

class WsSession : public std::enable_shared_from_this<WsSession> {
 public:
  using Request = boost::beast::http::request<boost::beast::http::string_body>;
  using CloseCode = boost::beast::websocket::close_code;

  WsSession(FlexStream&& stream, Hub& hub, std::uint64_t id, std::string address, std::string peer,
            Admission::Ticket ticket);
  void run(Request request);

  // Events and acks, in order. `exempt`: never counted against the queue limit.
  void sendQueued(const Text& text, bool exempt = false);
  // Status and previews: latest only.
  void sendSlot(Slot slot, const Text& payload, bool binary);
  // A ping now (before whatever is queued); its pong renews lastPong().
  void ping();
  // Flushes what is queued, then closes with the code and reason (the socket is closed
  // after grace_s at the latest).
  void closeAfterFlush(CloseCode code, const std::string& reason, double grace_s = 2.0);
  // After `delay_s`, sends `text` and closes (a refused hello's answer, delayed).
  void refuseAfter(double delay_s, const Text& text, CloseCode code, const std::string& reason);
  // Closes the socket now (a client that does not read cannot receive a close frame).
  void abort();
  // The frame limits of the role the hello opened.
  void authenticated(protocol::Role role, std::size_t message_bytes, double frames_per_s, double frame_burst);

  std::size_t queued() const { return queue_.size(); }
  // How long the write in flight has waited for the client (0 with none in flight).
  double writeStalledFor(double now) const { return write_since_ < 0 ? 0.0 : now - write_since_; }
  double lastPong() const { return last_pong_; }
  void resetPongClock(double now) { last_pong_ = now; }
  bool finished() const { return finished_; }

  // Hub-owned session state (network thread only).
  const std::uint64_t id;
  const std::string name;     // "s<id>"
  const std::string address;  // the peer's IP address (the unit of per-address limits)
  const std::string peer;     // address:port
  Admission::Ticket ticket;
  bool is_authenticated = false;
  bool refusing = false;       // a refusal is on its way: frames are ignored
  bool stalled = false;        // lost authority for not reading; may not take it again until a pong
  protocol::Role role = protocol::Role::kViewer;
  std::string client;          // the hello's client text
  double welcome_utc = 0;      // when its welcome went out (the end of its event history)
  bool history_pending = false;  // a history request is being read
  std::map<std::string, StreamState> streams;
  std::uint64_t sent_plan = 0;
  std::uint64_t sent_map = 0;  // seq of the last map message sent (0: none)
  TokenBucket commands;

 private:
  void onAccept(boost::beast::error_code ec);
  void doRead();
  void onRead(boost::beast::error_code ec, std::size_t bytes);
  void onControl(boost::beast::websocket::frame_type kind, boost::beast::string_view payload);
  void doWrite();
  void onWrite(boost::beast::error_code ec, std::size_t bytes);
  void onHelloTimeout(boost::beast::error_code ec);
  void finish();

  boost::beast::websocket::stream<FlexStream> ws_;
  boost::beast::flat_buffer buffer_;
  Hub& hub_;
  boost::asio::steady_timer hello_timer_, read_timer_;
  TokenBucket frames_;
  std::deque<std::pair<Text, bool>> queue_;  // text, exempt
  std::size_t counted_ = 0;                  // queued entries that count against the limit
  std::array<Text, kSlotCount> slots_{};
  std::array<bool, kSlotCount> slot_binary_{};
  Text writing_;
  bool ping_wanted_ = false;
  bool pinging_ = false;        // a ping waits for its pong
  bool pinging_write_ = false;  // a ping is being written
  std::uint64_t ping_serial_ = 0;
  double last_pong_ = 0;
  double write_since_ = -1;     // service time the write in flight began, -1: none
  bool open_ = false, closing_ = false, finished_ = false;
  boost::beast::websocket::close_reason close_reason_;
};

}  // namespace craneassist::server::net
