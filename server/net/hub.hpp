// The hub: every session's shared state on the network thread (no locks): admission,
// authentication, command authority and its lease, rate limits, subscriptions, event
// fan-out, /health. What an authority holder may ask of the crane (goals, modes, resumes)
// is the command gate's (command_gate.hpp). Sessions call in; other threads reach it only
// through NetworkServer, which posts.
//
// Authority: one operator session holds it. It renews its lease with heartbeats and by
// answering pings (sent every holder_ping_s): without a heartbeat, or without a pong, for
// authority_lease_s it loses authority; a holder that stopped reading also gets the crane
// stopped (operator_link_lost) and may not take authority again until it answers a ping.
//
// Fan-out: the control loop's events go to everyone, always. Events that clients cause
// (commands, authority, operator connections) pass a token bucket (client_events_per_s);
// past it they are counted and summed up in one event a second, so no client's traffic
// can fill another's queue. Refusals go to their sender only. A snapshot reaches the
// authority holder first, then the others in chunks of 16 sessions, each chunk its own
// turn of the loop, so that a command never waits behind the whole fan-out.
//
// The black box (blackbox.hpp), when configured: every command's answer and every event is
// recorded from here. A command's ack is sent once its record is committed (the writer's
// completion posts it back to this thread), or after blackbox.ack_wait_s at the latest
// (counted as a late ack), so an acked command is in the black box. A refusal changes
// nothing on the crane and goes out at once, recorded behind it.
#pragma once

#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <boost/asio/io_context.hpp>
#include <boost/asio/steady_timer.hpp>

#include "server/blackbox.hpp"
#include "server/net/admission.hpp"
#include "server/net/authority.hpp"
#include "server/net/command_gate.hpp"
#include "server/net/foxglove_hub.hpp"
#include "server/net/history_reader.hpp"
#include "server/net/token_bucket.hpp"
#include "server/net/ws_session.hpp"
#include "server/ws_server.hpp"

namespace craneassist::server::net {

class Hub {
 public:
  Hub(const NetworkContext& ctx, boost::asio::io_context& ioc);
  ~Hub();

  void startTimers() { armTick(); }
  void stopTimers() { tick_timer_.cancel(); }

  std::uint64_t nextId() { return next_id_++; }
  std::size_t count() const { return sessions_.size(); }
  const ServerConfig& config() const { return config_; }
  NetworkStats& stats() { return stats_; }
  NetworkStats statsNow() const;
  Admission& admission() { return admission_; }
  bool holds(const WsSession& s) const { return authority_.heldBy(s.id); }

  void opened(const std::shared_ptr<WsSession>& s) { sessions_[s->id] = s; }
  void closed(WsSession& s);
  // One frame. True when it was exempt from the frame limit (STOP from an operator).
  bool message(WsSession& s, const std::string& text, bool binary);
  void helloTimedOut(WsSession& s);
  // Delivers one cycle's snapshot; a builder that refuses a value (non-finite) costs
  // that cycle's delivery and a log line, never the network thread.
  void snapshot(const std::shared_ptr<const ControlSnapshot>& snap);
  void beginShutdown();
  void closeAll();
  // /health: the state for anyone; sessions and the authority holder only when `detailed`
  // (the request carried a valid token).
  std::string health(bool detailed) const;
  bool tokenValid(const std::string& token) const;
  // The /foxglove endpoint (null when server.json's foxglove is disabled).
  FoxgloveHub* foxglove() { return foxglove_.get(); }

 private:
  struct Fanout;
  void deliver(const std::shared_ptr<const ControlSnapshot>& snap);
  void deliverChunk(const std::shared_ptr<Fanout>& f);
  void deliverTo(WsSession& s, Fanout& f);
  std::vector<std::shared_ptr<WsSession>> live() const;
  void hello(WsSession& s, const protocol::Hello& h);
  // Disturb and scene edits, after the checks every command passes (hub_simulation.cpp).
  void simulationCommand(WsSession& s, const protocol::ClientMessage& m, const std::string& id);
  bool command(WsSession& s, const protocol::ClientMessage& m);
  void subscribe(WsSession& s, const protocol::Subscribe& sub);
  void ack(WsSession& s, const std::string& id, bool exempt = false);
  void refuse(WsSession& s, const std::string& id, const std::string& code, const std::string& message);
  // A command's answer: recorded in the black box, then sent (see above). `changes_nothing`
  // (a refusal, or the ack of a read such as history): sent at once and recorded under the
  // refusals' rate, so that a flood of them keeps the writer from the acks that wait for it.
  void answer(WsSession& s, const std::string& id, const Text& text, bool exempt, const std::string& code,
              const std::string& message, bool changes_nothing = false);
  void record(const std::string& kind, double time, const std::string& text, const std::string& code,
              const std::string& session);
  void sendLateAnswers();
  // true: the frame drives the crane (the rest are refused with an error frame)
  bool joystick(WsSession& s, const protocol::Joystick& js);
  void broadcast(const Text& text);
  void clientEvent(const std::string& kind, const std::string& text, const std::string& code, const std::string& session);
  void flushStopEvents();
  bool takeAuthority(WsSession& s);
  void releaseAuthority(const std::string& why);
  std::string holderName() const;
  void armTick();
  void tick();
  void updateMapWanted();
  void history(WsSession& s, const protocol::History& h);
  Text edfSlice(const perception::DistanceFieldSnapshot& field, double z);

  NetworkContext ctx_;
  CommandGate gate_;
  Authority authority_;
  boost::asio::io_context& ioc_;
  const ServerConfig& config_;
  protocol::Welcome welcome_;
  Admission admission_;
  std::map<std::uint64_t, std::weak_ptr<WsSession>> sessions_;
  std::uint64_t next_id_ = 1;
  boost::asio::steady_timer tick_timer_;
  TokenBucket client_events_;
  std::uint64_t events_suppressed_ = 0;
  double last_summary_ = -1e9;
  std::map<std::string, int> stops_pending_;  // stop events not yet broadcast, by session
  std::shared_ptr<const ControlSnapshot> latest_;
  std::uint64_t reference_plan_id_ = 0;  // the plan reference_text_ was built from (0: none)
  Text reference_text_;
  std::uint64_t edf_version_ = 0;
  std::map<int, Text> edf_cache_;  // by z cell, for edf_version_
  bool shutting_down_ = false;
  NetworkStats stats_;
  // Answers waiting for their black-box commit.
  struct PendingAnswer {
    std::weak_ptr<WsSession> session;
    Text text;
    bool exempt = false;
    double deadline = 0;
    bool sent = false;
    void send();
  };
  // The writer thread's way back to this thread: emptied when the hub ends, so a commit
  // that completes later posts nowhere.
  struct Poster {
    std::mutex m;
    boost::asio::io_context* ioc = nullptr;
  };
  std::shared_ptr<Poster> poster_;
  std::unique_ptr<HistoryReader> history_;  // with a black box
  std::deque<std::shared_ptr<PendingAnswer>> pending_answers_;
  std::string current_frame_;  // the command being handled, as received (its record's detail)
  // Refusals recorded one by one up to this rate; beyond it counted and summed up once a
  // second, so that a flood of refused frames neither fills the black box (rotating the
  // history away) nor keeps its writer busy.
  TokenBucket refusal_records_{20.0, 40.0};
  std::uint64_t refusals_unrecorded_ = 0;
  double last_refusal_summary_ = -1e9;
  std::unique_ptr<FoxgloveHub> foxglove_;  // last: it holds references to the members above
};

}  // namespace craneassist::server::net
