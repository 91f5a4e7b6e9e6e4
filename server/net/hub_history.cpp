// The hub's answer to a history request (protocol `history`): checked here, read by the
// history reader on its own thread (history_reader.hpp), posted back to this thread. A
// part of the Hub class in a file of its own.
#include "server/net/hub.hpp"

#include <boost/asio/post.hpp>

namespace craneassist::server::net {

void Hub::history(WsSession& s, const protocol::History& h) {
  if (!history_) {
    refuse(s, h.id, "not_available", "This server keeps no black box (server.json blackbox), so it has no event history.");
    return;
  }
  if (s.history_pending) {
    refuse(s, h.id, "busy", "This connection's previous history request is still being read.");
    return;
  }
  const auto done = [poster = poster_, session = s.weak_from_this()](protocol::EventHistory answer) {
    Text text = makeText(protocol::eventHistoryJson(answer));
    std::lock_guard lock(poster->m);
    if (!poster->ioc) return;
    boost::asio::post(*poster->ioc, [session, text = std::move(text)] {
      if (auto live = session.lock()) {
        live->history_pending = false;
        live->sendQueued(text);
      }
    });
  };
  if (!history_->submit(h.id, s.welcome_utc, h.limit, done)) {
    refuse(s, h.id, "busy", "The server is reading the history for other connections; ask again in a moment.");
    return;
  }
  s.history_pending = true;
  answer(s, h.id, makeText(protocol::ackJson(h.id)), false, "", "ack", true);
}

}  // namespace craneassist::server::net
