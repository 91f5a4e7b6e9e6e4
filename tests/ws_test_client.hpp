// A WebSocket client for the API tests: a synchronous API on top of asynchronous Beast,
// so that every wait has a deadline and a test never hangs on a silent server.
//
// One client owns one io_context and runs it only while a call waits (run_one_for up to
// the call's deadline). While connected, one read is always outstanding: every frame
// that arrives is kept, in arrival order, with its arrival time. next() and waitFor()
// hand out the first kept message that matches and that no earlier call handed out;
// received() and countOf() see all of them. Binary frames are kept apart.
//
// The optional heartbeat ({"type":"heartbeat"} every 0.1 s) runs while a call waits, so
// a test that pauses must pause with pump(seconds), not sleep. Not thread-safe: one
// thread at a time (BackgroundViewer below runs one client on its own thread).
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/beast/core/flat_buffer.hpp>
#include <boost/asio/ssl/context.hpp>
#include <boost/beast/websocket/stream.hpp>
#include <nlohmann/json.hpp>

#include "server/net/flex_stream.hpp"

namespace craneassist::tests {

using Clock = std::chrono::steady_clock;

struct ConnectOptions {
  std::string path = "/ws";
  std::optional<std::string> origin;           // the Origin header, none when empty
  std::optional<int> receive_buffer_bytes;     // SO_RCVBUF before connecting (a slow reader's small window)
  std::optional<std::string> source;           // the client's own address (127.0.0.x: another machine on loopback)
  double timeout_s = 5;
  // WSS: the certificate (PEM) the server's must be or be signed by; the server's name or
  // address is checked against it as a browser does. Empty: plain ws://.
  std::optional<std::string> tls_ca;
};

struct ConnectResult {
  bool ok = false;        // the WebSocket handshake succeeded
  int http_status = 0;    // the server's HTTP status when it declined the upgrade (403, ...), else 0
  std::string error;      // what went wrong, for test messages
};

struct CloseInfo {
  int code = 0;           // the close frame's code; 0 when the connection ended without one
  std::string reason;     // the close frame's reason, or the transport error
};

struct Received {
  nlohmann::json message;
  Clock::time_point arrival;
  bool taken = false;     // handed out by next() or waitFor()
};

class WsTestClient {
 public:
  WsTestClient();
  ~WsTestClient();
  WsTestClient(const WsTestClient&) = delete;
  WsTestClient& operator=(const WsTestClient&) = delete;

  ConnectResult connect(const std::string& host, int port, const ConnectOptions& options = {});
  ConnectResult connect(const std::string& host, int port, const std::string& path,
                        const std::optional<std::string>& origin = std::nullopt);
  bool isOpen() const { return open_; }

  // Queue a frame and wait (at most timeout_s) until it is written. False when the
  // connection is not open, the write failed or did not finish in time.
  bool send(const std::string& text, double timeout_s = 5);
  bool send(const char* text, double timeout_s = 5) { return send(std::string(text), timeout_s); }
  bool send(const nlohmann::json& message, double timeout_s = 5) { return send(message.dump(), timeout_s); }
  bool sendBinary(const std::string& bytes, double timeout_s = 5);
  // Queue without waiting (a burst); the frames go out during the next wait.
  void queue(const std::string& text);

  // The first message of this type not handed out yet, reading until one arrives.
  std::optional<nlohmann::json> next(const std::string& type, double timeout_s);
  // The first message not handed out yet for which pred holds.
  std::optional<nlohmann::json> waitFor(const std::function<bool(const nlohmann::json&)>& pred, double timeout_s);
  // A refusal with this code: an `error` frame, or a failed `ack` (any id).
  std::optional<nlohmann::json> nextRefusal(const std::string& code, double timeout_s);
  // The ack of command `id`.
  std::optional<nlohmann::json> ack(const std::string& id, double timeout_s);
  // Run the connection for `seconds` (reading, heartbeats, queued writes).
  void pump(double seconds);
  // Wait until the connection has ended; its close info then.
  std::optional<CloseInfo> waitClosed(double timeout_s);

  const std::deque<Received>& received() const { return received_; }
  std::size_t countOf(const std::string& type) const;
  std::vector<nlohmann::json> allOf(const std::string& type) const;
  const std::vector<std::string>& binaryFrames() const { return binary_; }
  // Set once the connection has ended (close frame, EOF or error).
  const std::optional<CloseInfo>& closed() const { return closed_; }

  void setHeartbeat(bool on) { heartbeat_ = on; }
  bool heartbeat() const { return heartbeat_; }

  // Sends a close frame and waits (briefly) for the server's.
  void close(double timeout_s = 2);

 private:
  using Ws = boost::beast::websocket::stream<server::net::FlexStream>;
  struct Outgoing {
    std::string data;
    bool binary = false;
    std::uint64_t serial = 0;
  };

  // Runs handlers until done() or the deadline; returns done().
  bool runUntil(const std::function<bool()>& done, Clock::time_point deadline);
  void startRead();
  void onRead(boost::system::error_code ec, std::size_t bytes);
  void startWrite();
  void armHeartbeat();
  std::uint64_t enqueue(std::string data, bool binary);
  bool waitWritten(std::uint64_t serial, double timeout_s);
  void markClosed(int code, std::string reason);
  std::optional<nlohmann::json> take(const std::function<bool(const nlohmann::json&)>& pred);
  void teardown();

  boost::asio::io_context ioc_;
  std::unique_ptr<boost::asio::ssl::context> tls_;
  std::unique_ptr<Ws> ws_;
  boost::asio::steady_timer heartbeat_timer_;
  boost::beast::flat_buffer read_buffer_;
  bool open_ = false;
  bool reading_ = false, writing_ = false, timer_armed_ = false;
  int pending_ = 0;  // asynchronous operations whose handlers have not run yet
  bool heartbeat_ = false;
  std::deque<Outgoing> outbox_;
  std::uint64_t next_serial_ = 1, written_serial_ = 0;  // frames go out in order: all up to written_serial_ are written
  bool write_failed_ = false;
  std::deque<Received> received_;
  std::vector<std::string> binary_;
  std::optional<CloseInfo> closed_;
};

// A viewer on its own thread that reads throughout a test (so that its arrival times
// are real, whatever the test's thread waits on): connect, hello, then pump until stop().
// Results are read after stop().
class BackgroundViewer {
 public:
  // `subscribe`: sent after the welcome when not null.
  BackgroundViewer(const std::string& host, int port, const std::string& token,
                   const nlohmann::json& subscribe = nullptr);
  ~BackgroundViewer();
  // True when the handshake and the welcome happened.
  bool started() const { return started_; }
  const std::string& failure() const { return failure_; }
  void stop();

  // After stop(): the arrival times of the status frames since the welcome, and the
  // client itself (everything it received).
  std::vector<Clock::time_point> statusArrivals() const;
  double longestStatusGap() const;   // s, between consecutive status frames (and from the welcome to the first)
  double statusRate() const;         // status frames per second between welcome and stop
  const WsTestClient& client() const { return client_; }

 private:
  WsTestClient client_;
  std::thread thread_;
  std::atomic<bool> stop_{false};
  bool started_ = false;
  std::string failure_;
  Clock::time_point welcome_at_{}, stopped_at_{};
};

// Minimal valid client messages (protocol/schema/*.json).
namespace msg {
nlohmann::json hello(const std::string& role, const std::string& token);
nlohmann::json heartbeat();
nlohmann::json goal(const std::string& id, double x, double y, double z, double yaw);
nlohmann::json stop(const std::string& id);
nlohmann::json resume(const std::string& id);
nlohmann::json claim(const std::string& id);
nlohmann::json release(const std::string& id);
// A pull on the gripper (N, world frame) for duration_s (simulated crane only).
nlohmann::json disturb(const std::string& id, const std::array<double, 3>& force, double duration_s);
// streams: e.g. {"status": {"rate_hz": 10}, "map": {"rate_hz": 1, "radius": 12}}
nlohmann::json subscribe(const std::string& id, const nlohmann::json& streams);
// The object is named by the command id (scene.schema.json).
nlohmann::json sceneAddBox(const std::string& id, const std::array<double, 3>& center,
                           const std::array<double, 3>& size, double yaw = 0);
nlohmann::json sceneRemove(const std::string& id, const std::string& object_id);
}  // namespace msg

}  // namespace craneassist::tests
