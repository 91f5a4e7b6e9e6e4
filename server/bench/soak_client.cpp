#include "server/bench/soak_client.hpp"

#include <deque>
#include <utility>

#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>
#include <nlohmann/json.hpp>

namespace craneassist::bench {

namespace {

namespace beast = boost::beast;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;
using Clock = std::chrono::steady_clock;

// What a flooder sends, in turn: not JSON, cut JSON, deep nesting, an unknown type, a
// command a viewer may not give, a number where a pose belongs, a binary frame, and a frame
// past the viewer's size limit (which ends the connection: the flooder comes back later).
std::vector<std::pair<std::string, bool>> floodFrames() {
  return {{"definitely not json", false},
          {R"({"type":"goal","id":"f1","pose":{"x":)", false},
          {std::string(1000, '[') + std::string(1000, ']'), false},
          {R"({"type":"dance","id":"f2"})", false},
          {R"({"type":"goal","id":"f3","pose":{"x":4,"y":2,"z":1.5,"yaw":0}})", false},
          {R"({"type":"stop","id":"f4"})", false},
          {R"({"type":"mode","id":"f5","mode":7})", false},
          {std::string("\x00\x01\x02\xff", 4), true},
          {R"({"type":"heartbeat","x":")" + std::string(200, 'A') + "\"}", false},
          {std::string(70000, 'x'), false}};
}

class Impl final : public SoakClient, public std::enable_shared_from_this<Impl> {
 public:
  Impl(net::io_context& ioc, Kind kind, int port, std::string source, std::string token)
      : ws_(net::make_strand(ioc)), timer_(ws_.get_executor()), kind_(kind), port_(port), source_(std::move(source)),
        token_(std::move(token)) {}

  void begin() {
    beast::error_code ec;
    auto& socket = beast::get_lowest_layer(ws_).socket();
    socket.open(tcp::v4(), ec);
    if (!ec) socket.bind(tcp::endpoint(net::ip::make_address(source_), 0), ec);
    if (ec) return fail("bind " + source_, ec);
    ws_.read_message_max(8 << 20);
    beast::get_lowest_layer(ws_).async_connect(
        tcp::endpoint(net::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port_)),
        [self = shared_from_this()](beast::error_code ec2) {
          if (ec2) return self->fail("connect", ec2);
          beast::error_code nodelay;
          beast::get_lowest_layer(self->ws_).socket().set_option(tcp::no_delay(true), nodelay);
          self->ws_.async_handshake("127.0.0.1", "/ws", [self](beast::error_code ec3) {
            if (ec3) return self->fail("handshake", ec3);
            self->opened();
          });
        });
  }

  void command(const std::string& id, const std::string& frame) override {
    net::post(ws_.get_executor(), [self = shared_from_this(), id, frame] {
      {
        std::lock_guard lock(self->mutex_);
        ++self->c_.commands_sent;
        if (!id.empty() && id[0] == 's') ++self->c_.stops_sent;
      }
      self->send(frame, false);
    });
  }

  void close(bool graceful) override {
    net::post(ws_.get_executor(), [self = shared_from_this(), graceful] {
      self->closing_ = true;
      self->timer_.cancel();
      if (graceful && self->ws_.is_open()) {
        self->ws_.async_close(websocket::close_code::normal, [self](beast::error_code) {
          beast::error_code ignored;
          beast::get_lowest_layer(self->ws_).socket().close(ignored);
        });
      } else {
        beast::get_lowest_layer(self->ws_).close();
      }
      std::lock_guard lock(self->mutex_);
      self->c_.open = false;
    });
  }

  Counters counters() const override {
    std::lock_guard lock(mutex_);
    return c_;
  }

 private:
  void fail(const std::string& what, beast::error_code ec) {
    std::lock_guard lock(mutex_);
    const bool was_open = c_.open;
    c_.open = false;
    if (closing_) return;
    if (was_open) c_.closed_by_server = true;
    if (c_.failure.empty()) c_.failure = what + ": " + ec.message();
  }

  void opened() {
    {
      std::lock_guard lock(mutex_);
      c_.open = true;
    }
    const std::string role = kind_ == Kind::kOperator ? "operator" : "viewer";
    send(nlohmann::json({{"type", "hello"}, {"role", role}, {"token", token_}, {"client", "bench soak"}}).dump(), false);
    if (kind_ == Kind::kOperator) {
      send(R"({"type":"subscribe","id":"sub","streams":{"status":{"rate_hz":10}}})", false);
      heartbeat();
    } else if (kind_ != Kind::kFlooder) {
      send(R"({"type":"subscribe","id":"sub","streams":{"status":{"rate_hz":10},"horizon":{"rate_hz":5},)"
           R"("reference":{"rate_hz":1},"map":{"rate_hz":1,"radius":12},"edf_slice":{"rate_hz":1,"z":1.0}}})",
           false);
    }
    if (kind_ != Kind::kSlow) read();  // a slow reader never reads: the service must let it go
    if (kind_ == Kind::kFlooder) {
      flood_ = floodFrames();
      send(flood_[0].first, flood_[0].second);
    }
  }

  void heartbeat() {
    send(R"({"type":"heartbeat"})", false);
    timer_.expires_after(std::chrono::milliseconds(200));
    timer_.async_wait([self = shared_from_this()](beast::error_code ec) {
      if (!ec && !self->closing_) self->heartbeat();
    });
  }

  void send(std::string text, bool binary) {
    if (closing_) return;
    out_.emplace_back(std::move(text), binary);
    if (out_.size() == 1) write();
  }

  void write() {
    ws_.binary(out_.front().second);
    ws_.async_write(net::buffer(out_.front().first), [self = shared_from_this()](beast::error_code ec, std::size_t) {
      if (ec) return self->fail("write", ec);
      self->out_.pop_front();
      if (self->kind_ == Kind::kFlooder && self->out_.empty() && !self->closing_) {
        const auto& next = self->flood_[static_cast<std::size_t>(++self->flood_next_) % self->flood_.size()];
        self->out_.push_back(next);
        std::lock_guard lock(self->mutex_);
        ++self->c_.sent;
      }
      if (!self->out_.empty()) self->write();
    });
  }

  void read() {
    ws_.async_read(buffer_, [self = shared_from_this()](beast::error_code ec, std::size_t) {
      if (ec) return self->fail("read", ec);
      if (self->ws_.got_text()) self->take(beast::buffers_to_string(self->buffer_.data()));
      self->buffer_.consume(self->buffer_.size());
      self->read();
    });
  }

  void take(const std::string& text) {
    std::lock_guard lock(mutex_);
    ++c_.frames;
    if (kind_ != Kind::kOperator) {
      if (text.compare(0, 17, R"({"type":"status",)") == 0) ++c_.statuses;
      return;
    }
    const auto j = nlohmann::json::parse(text, nullptr, false);
    if (!j.is_object() || !j.contains("type")) return;
    const std::string type = j["type"].get<std::string>();
    if (type == "status") {
      const auto now = Clock::now();
      if (c_.statuses > 0) {
        const double gap = std::chrono::duration<double>(now - last_status_).count();
        c_.status_gap_max_s = std::max(c_.status_gap_max_s, gap);
        if (gap > 0.3) ++c_.status_gaps_over_limit;
      }
      last_status_ = now;
      ++c_.statuses;
      const double jitter = j.value("loop_jitter_ms", 0.0);
      c_.loop_jitter_ms.push_back(jitter);
      c_.loop_jitter_ms_max = std::max(c_.loop_jitter_ms_max, jitter);
      const long overruns = j.value("loop_overruns", 0L);
      if (c_.loop_overruns_first < 0) c_.loop_overruns_first = overruns;
      c_.loop_overruns_last = overruns;
    } else if (type == "event") {
      const std::string kind = j.value("kind", "");
      if (kind == "state" || kind == "stop" || kind == "mode" || kind == "plan") ++c_.control_events;
    } else if (type == "ack") {
      const std::string id = j.value("id", "");
      if (id == "sub") return;
      ++c_.acks;
      if (!j.value("ok", false)) ++c_.acks_refused;
      if (!id.empty() && id[0] == 's' && j.value("ok", false)) ++c_.stop_acks;
    }
  }

  websocket::stream<beast::tcp_stream> ws_;
  net::steady_timer timer_;
  beast::flat_buffer buffer_;
  std::deque<std::pair<std::string, bool>> out_;
  std::vector<std::pair<std::string, bool>> flood_;
  long flood_next_ = 0;
  Kind kind_;
  int port_;
  std::string source_, token_;
  bool closing_ = false;
  Clock::time_point last_status_{};
  mutable std::mutex mutex_;
  Counters c_;
};

}  // namespace

std::shared_ptr<SoakClient> SoakClient::start(net::io_context& ioc, Kind kind, int port, std::string source,
                                              std::string token) {
  auto c = std::make_shared<Impl>(ioc, kind, port, std::move(source), std::move(token));
  c->begin();
  return c;
}

}  // namespace craneassist::bench
