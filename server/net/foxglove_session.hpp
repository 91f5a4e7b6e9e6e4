// One Foxglove WebSocket connection (subprotocol foxglove.websocket.v1, read-only): its
// stream, its read loop with the viewers' frame limits, its writes. FoxgloveHub
// (foxglove_hub.hpp) decides; the session carries out. Network thread only.
//
// Slow clients follow the viewers' policy (ws_session.hpp):
// - a write that has waited write_stall_s for the client closes the session (the hub's tick);
// - JSON ops (serverInfo, advertise, status) and the event channels (/events, /log): an
//   ordered queue; past queue_messages the session is closed;
// - every other channel: latest only per subscription (a newer message replaces one not
//   yet written), so a client that reads slowly sees fewer, never older, messages;
// - one write outstanding; a message's 13-byte header and its payload (shared by every
//   subscriber) go out as one frame without copying the payload.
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

#include "server/net/admission.hpp"
#include "server/net/flex_stream.hpp"
#include "server/net/token_bucket.hpp"
#include "server/net/ws_session.hpp"

namespace craneassist::server::net {

class FoxgloveHub;

inline constexpr const char* kFoxgloveSubprotocol = "foxglove.websocket.v1";

class FoxgloveSession : public std::enable_shared_from_this<FoxgloveSession> {
 public:
  using Request = boost::beast::http::request<boost::beast::http::string_body>;

  FoxgloveSession(FlexStream&& stream, FoxgloveHub& hub, std::uint64_t id, std::string address, std::string peer,
                  Admission::Ticket ticket);
  void run(Request request);

  // A JSON op or an event-channel message, in order (counted against queue_messages).
  void sendText(const Text& json);
  void sendQueued(std::uint32_t subscription, std::uint64_t ns, const Text& payload);
  // A latest-only message for one subscription.
  void sendLatest(std::uint32_t subscription, std::uint64_t ns, const Text& payload);
  void abort();
  double writeStalledFor(double now) const { return write_since_ < 0 ? 0.0 : now - write_since_; }
  bool finished() const { return finished_; }

  const std::uint64_t id;
  const std::string name;  // "f<id>"
  const std::string address, peer;
  Admission::Ticket ticket;
  std::map<std::uint32_t, std::uint32_t> subscriptions;  // subscription id -> channel id

 private:
  struct Out {
    Text text;                  // a JSON op, or a message's payload
    bool data = false;          // a message: header below, then the payload, binary
    std::uint32_t subscription = 0;
    std::uint64_t ns = 0;
  };
  void onAccept(boost::beast::error_code ec);
  void doRead();
  void onRead(boost::beast::error_code ec, std::size_t bytes);
  void doWrite();
  void onWrite(boost::beast::error_code ec, std::size_t bytes);
  void push(Out out);
  void finish();

  boost::beast::websocket::stream<FlexStream> ws_;
  boost::beast::flat_buffer buffer_;
  FoxgloveHub& hub_;
  boost::asio::steady_timer read_timer_;
  TokenBucket frames_;
  std::deque<Out> queue_;
  std::map<std::uint32_t, Out> latest_;  // by subscription
  std::uint32_t next_latest_ = 0;         // the round robin's next subscription
  Out writing_;
  bool write_pending_ = false;
  std::array<unsigned char, 13> header_{};
  double write_since_ = -1;
  bool open_ = false, closing_ = false, finished_ = false;
};

}  // namespace craneassist::server::net
