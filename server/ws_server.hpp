// The network side: Boost.Beast HTTP (the web pages, /health) and WebSocket (/ws,
// protocol/README.md) on one Asio thread. This class is the listener and the thread's
// lifecycle; the pieces live in net/: admission (limits per address and per kind),
// static_files (what HTTP may serve), http_session, ws_session (one connection, its
// queue and back-pressure), hub (authentication, authority, commands, fan-out).
// Beast stays inside net/.
//
// Threading: one network thread runs every session's handlers and the hub, so none of
// that state is locked. Other threads reach it only through publish() and
// beginShutdown(), which post.
//
// Accepting: a failure for want of descriptors (EMFILE, ENFILE) waits, doubling from
// 10 ms to 1 s, and is logged once per episode; the soft RLIMIT_NOFILE is raised towards
// limits.open_files at start.
#pragma once

#include <memory>
#include <string>

#include "protocol/messages.hpp"
#include "server/control_loop.hpp"
#include "server/server_config.hpp"
#include "server/service.hpp"

namespace craneassist::server {

class Recording;
class FoxgloveLive;

class PerceptionWorker;
class SimBackend;
class BlackBox;

// Where the network's own events (connections, authority, commands' echoes, as far as
// they are broadcast) also go, and who holds command authority: the fleet telemetry's
// (server/fleet_telemetry.hpp). Called on the network thread; must not block.
class NetworkEventSink {
 public:
  virtual ~NetworkEventSink() = default;
  virtual void event(const protocol::Event& e) = 0;
  virtual void authorityHolder(const std::string& label) = 0;  // empty: nobody
};

struct NetworkContext {
  const ServerConfig& config;
  protocol::Welcome welcome;       // everything but the session's own fields
  const crane::CraneModel& model;
  double ground_z;
  double map_stale_s;              // the navigator's: goals are refused on an older map
  ControlLoop& control;
  PerceptionWorker& perception;
  SimBackend* sim;                 // nullptr on the real crane
  BlackBox* blackbox = nullptr;    // commands, answers and events are recorded there when set
  Recording* recording = nullptr;  // serve --record: the cycles, commands, events and slices
  FoxgloveLive* foxglove = nullptr;  // the /foxglove channels' encoder (null: no Foxglove endpoint)
  NetworkEventSink* events = nullptr;  // the fleet telemetry's (null: none)
};

class NetworkServer {
 public:
  explicit NetworkServer(const NetworkContext& context);
  ~NetworkServer();
  // Binds and starts the network thread; throws std::runtime_error naming the address
  // when the port cannot be bound.
  void start();
  int port() const;
  void publish(std::shared_ptr<const ControlSnapshot> snapshot);  // any thread
  void beginShutdown();  // any thread: commands are refused with shutting_down from now on
  void stop();           // closes every session ("going away"), joins the thread
  NetworkStats stats() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace craneassist::server
