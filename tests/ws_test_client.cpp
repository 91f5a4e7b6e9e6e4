#include "tests/ws_test_client.hpp"

#include <algorithm>
#include <functional>

#include <boost/asio/buffer.hpp>
#include <boost/asio/ip/address.hpp>
#include <boost/beast/core/buffers_to_string.hpp>
#include <boost/beast/http/field.hpp>
#include <boost/beast/websocket/error.hpp>
#include <boost/asio/ssl/host_name_verification.hpp>
#include <openssl/ssl.h>

namespace craneassist::tests {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace websocket = boost::beast::websocket;
using tcp = boost::asio::ip::tcp;
using boost::system::error_code;

namespace {

Clock::time_point after(double seconds) {
  return Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
}

bool isType(const nlohmann::json& j, const std::string& type) {
  return j.is_object() && j.contains("type") && j["type"].is_string() && j["type"].get<std::string>() == type;
}

}  // namespace

WsTestClient::WsTestClient() : heartbeat_timer_(ioc_) {}

WsTestClient::~WsTestClient() { teardown(); }

void WsTestClient::teardown() {
  if (!ws_) return;
  error_code ec;
  heartbeat_timer_.cancel();
  beast::get_lowest_layer(*ws_).socket().shutdown(tcp::socket::shutdown_both, ec);
  beast::get_lowest_layer(*ws_).socket().close(ec);
  // Let the cancelled operations finish so that no handler outlives the stream.
  runUntil([this] { return pending_ == 0; }, after(2.0));
  open_ = false;
  ws_.reset();
}

ConnectResult WsTestClient::connect(const std::string& host, int port, const std::string& path,
                                    const std::optional<std::string>& origin) {
  ConnectOptions o;
  o.path = path;
  o.origin = origin;
  return connect(host, port, o);
}

ConnectResult WsTestClient::connect(const std::string& host, int port, const ConnectOptions& options) {
  teardown();
  closed_.reset();
  received_.clear();
  binary_.clear();
  outbox_.clear();
  write_failed_ = false;
  ConnectResult result;
  const Clock::time_point deadline = after(options.timeout_s);

  tcp::endpoint endpoint;
  {
    error_code ec;
    const asio::ip::address address = asio::ip::make_address(host, ec);
    if (!ec) {
      endpoint = tcp::endpoint(address, static_cast<unsigned short>(port));
    } else {
      tcp::resolver resolver(ioc_);
      const auto results = resolver.resolve(host, std::to_string(port), ec);
      if (ec || results.empty()) {
        result.error = "cannot resolve " + host + ": " + ec.message();
        return result;
      }
      endpoint = results.begin()->endpoint();
    }
  }

  tls_.reset();
  if (options.tls_ca) {
    tls_ = std::make_unique<asio::ssl::context>(asio::ssl::context::tls_client);
    error_code ec;
    tls_->load_verify_file(*options.tls_ca, ec);
    if (ec) {
      result.error = "TLS: cannot load " + *options.tls_ca + ": " + ec.message();
      return result;
    }
    tls_->set_verify_mode(asio::ssl::verify_peer);
  }
  ws_ = std::make_unique<Ws>(server::net::FlexStream(tcp::socket(ioc_), tls_.get()));
  auto& socket = beast::get_lowest_layer(*ws_).socket();
  {
    error_code ec;
    socket.open(endpoint.protocol(), ec);
    if (!ec && options.receive_buffer_bytes) {
      socket.set_option(asio::socket_base::receive_buffer_size(*options.receive_buffer_bytes), ec);
    }
    if (!ec && options.source) socket.bind(tcp::endpoint(asio::ip::make_address(*options.source, ec), 0), ec);
    if (ec) {
      result.error = "socket: " + ec.message();
      return result;
    }
  }

  // One asynchronous step of the connection, waited for up to the deadline: kDone, or on
  // failure the result names the step and the connection is torn down (its handlers run
  // first).
  enum Step { kDone, kTimedOut, kFailed };
  const auto step = [&](const char* what, const std::function<void(std::function<void(error_code)>)>& begin) {
    bool done = false;
    error_code step_ec;
    ++pending_;
    begin([&](error_code ec) {
      --pending_;
      step_ec = ec;
      done = true;
    });
    Step outcome = kDone;
    if (!runUntil([&] { return done; }, deadline)) {
      result.error = std::string(what) + " timed out";
      outcome = kTimedOut;
    } else if (step_ec) {
      result.error = std::string(what) + ": " + step_ec.message();
      outcome = kFailed;
    }
    if (outcome != kDone) teardown();
    return outcome;
  };

  if (step("TCP connect", [&](auto handler) { socket.async_connect(endpoint, handler); }) != kDone) return result;

  // As browsers do: no Nagle on a WebSocket (a small frame would otherwise wait for the
  // peer's delayed ACK of the one before, up to 40 ms on Linux).
  {
    error_code ec;
    socket.set_option(tcp::no_delay(true), ec);
  }

  // TLS handshake: the certificate must be the expected one's and name this host.
  if (tls_) {
    auto& tls = ws_->next_layer().tls();
    error_code address_ec;
    asio::ip::make_address(host, address_ec);
    if (address_ec) SSL_set_tlsext_host_name(tls.native_handle(), host.c_str());  // SNI for a name, not an address
    tls.set_verify_callback(asio::ssl::host_name_verification(host));
    if (step("TLS handshake", [&](auto handler) { tls.async_handshake(asio::ssl::stream_base::client, handler); }) != kDone) {
      return result;
    }
  }

  // WebSocket handshake.
  ws_->set_option(websocket::stream_base::timeout{websocket::stream_base::none(), websocket::stream_base::none(), false});
  if (options.origin) {
    const std::string origin = *options.origin;
    ws_->set_option(websocket::stream_base::decorator(
        [origin](websocket::request_type& req) { req.set(beast::http::field::origin, origin); }));
  }
  ws_->read_message_max(64u << 20);
  ws_->auto_fragment(false);
  auto response = std::make_shared<websocket::response_type>();
  const std::string host_header = host + ":" + std::to_string(port);
  const Step upgraded =
      step("WebSocket handshake", [&](auto handler) { ws_->async_handshake(*response, host_header, options.path, handler); });
  if (upgraded != kDone) {
    if (upgraded == kFailed) result.http_status = response->result_int();  // the server's answer, when it declined
    return result;
  }
  open_ = true;
  result.ok = true;
  startRead();
  armHeartbeat();
  return result;
}

bool WsTestClient::runUntil(const std::function<bool()>& done, Clock::time_point deadline) {
  while (!done()) {
    if (Clock::now() >= deadline) return false;
    ioc_.restart();
    const std::size_t n = ioc_.run_one_until(deadline);
    if (n == 0 && ioc_.stopped() && Clock::now() < deadline) {
      // Out of work: nothing will ever make done() true.
      return done();
    }
  }
  return true;
}

void WsTestClient::startRead() {
  if (!open_ || reading_) return;
  reading_ = true;
  ++pending_;
  read_buffer_.clear();
  ws_->async_read(read_buffer_, [this](error_code ec, std::size_t bytes) {
    --pending_;
    onRead(ec, bytes);
  });
}

void WsTestClient::onRead(error_code ec, std::size_t /*bytes*/) {
  reading_ = false;
  if (ec) {
    if (ec == websocket::error::closed) {
      const websocket::close_reason& r = ws_->reason();
      markClosed(static_cast<int>(r.code), std::string(r.reason.c_str()));
    } else {
      markClosed(0, ec.message());
    }
    return;
  }
  std::string data = beast::buffers_to_string(read_buffer_.data());
  if (ws_->got_text()) {
    nlohmann::json j = nlohmann::json::parse(data, nullptr, /*allow_exceptions=*/false);
    if (j.is_discarded()) j = nlohmann::json{{"type", "<not json>"}, {"raw", data}};
    received_.push_back({std::move(j), Clock::now(), false});
  } else {
    binary_.push_back(std::move(data));
  }
  startRead();
}

void WsTestClient::markClosed(int code, std::string reason) {
  open_ = false;
  if (!closed_) closed_ = CloseInfo{code, std::move(reason)};
  heartbeat_timer_.cancel();
}

void WsTestClient::armHeartbeat() {
  if (!open_ || timer_armed_) return;
  timer_armed_ = true;
  heartbeat_timer_.expires_after(std::chrono::milliseconds(100));
  ++pending_;
  heartbeat_timer_.async_wait([this](error_code ec) {
    --pending_;
    timer_armed_ = false;
    if (ec || !open_) return;
    if (heartbeat_) enqueue(msg::heartbeat().dump(), false);
    armHeartbeat();
  });
}

std::uint64_t WsTestClient::enqueue(std::string data, bool binary) {
  const std::uint64_t serial = next_serial_++;
  outbox_.push_back({std::move(data), binary, serial});
  startWrite();
  return serial;
}

void WsTestClient::startWrite() {
  if (writing_ || outbox_.empty() || !open_) return;
  writing_ = true;
  ws_->text(!outbox_.front().binary);
  ++pending_;
  ws_->async_write(asio::buffer(outbox_.front().data), [this](error_code ec, std::size_t) {
    --pending_;
    writing_ = false;
    if (ec) {
      write_failed_ = true;
      outbox_.clear();
      return;
    }
    written_serial_ = outbox_.front().serial;
    outbox_.pop_front();
    startWrite();
  });
}

bool WsTestClient::waitWritten(std::uint64_t serial, double timeout_s) {
  runUntil([&] { return written_serial_ >= serial || write_failed_ || !open_; }, after(timeout_s));
  return written_serial_ >= serial;
}

bool WsTestClient::send(const std::string& text, double timeout_s) {
  if (!open_) return false;
  return waitWritten(enqueue(text, false), timeout_s);
}

bool WsTestClient::sendBinary(const std::string& bytes, double timeout_s) {
  if (!open_) return false;
  return waitWritten(enqueue(bytes, true), timeout_s);
}

void WsTestClient::queue(const std::string& text) {
  if (open_) enqueue(text, false);
}

std::optional<nlohmann::json> WsTestClient::take(const std::function<bool(const nlohmann::json&)>& pred) {
  for (Received& r : received_) {
    if (!r.taken && pred(r.message)) {
      r.taken = true;
      return r.message;
    }
  }
  return std::nullopt;
}

std::optional<nlohmann::json> WsTestClient::waitFor(const std::function<bool(const nlohmann::json&)>& pred,
                                                    double timeout_s) {
  std::optional<nlohmann::json> found;
  runUntil([&] { return (found = take(pred)).has_value() || !open_; }, after(timeout_s));
  if (!found) found = take(pred);  // frames that arrived together with the close
  return found;
}

std::optional<nlohmann::json> WsTestClient::next(const std::string& type, double timeout_s) {
  return waitFor([&](const nlohmann::json& j) { return isType(j, type); }, timeout_s);
}

std::optional<nlohmann::json> WsTestClient::nextRefusal(const std::string& code, double timeout_s) {
  return waitFor(
      [&](const nlohmann::json& j) {
        if (isType(j, "error")) return j.value("code", "") == code;
        if (isType(j, "ack") && j.value("ok", true) == false && j.contains("error") && j["error"].is_object()) {
          return j["error"].value("code", "") == code;
        }
        return false;
      },
      timeout_s);
}

std::optional<nlohmann::json> WsTestClient::ack(const std::string& id, double timeout_s) {
  return waitFor([&](const nlohmann::json& j) { return isType(j, "ack") && j.value("id", "") == id; }, timeout_s);
}

void WsTestClient::pump(double seconds) {
  const Clock::time_point deadline = after(seconds);
  runUntil([] { return false; }, deadline);
  std::this_thread::sleep_until(deadline);
}

std::optional<CloseInfo> WsTestClient::waitClosed(double timeout_s) {
  runUntil([&] { return closed_.has_value(); }, after(timeout_s));
  return closed_;
}

std::size_t WsTestClient::countOf(const std::string& type) const {
  return static_cast<std::size_t>(
      std::count_if(received_.begin(), received_.end(), [&](const Received& r) { return isType(r.message, type); }));
}

std::vector<nlohmann::json> WsTestClient::allOf(const std::string& type) const {
  std::vector<nlohmann::json> out;
  for (const Received& r : received_) {
    if (isType(r.message, type)) out.push_back(r.message);
  }
  return out;
}

void WsTestClient::close(double timeout_s) {
  if (!open_) {
    teardown();
    return;
  }
  heartbeat_ = false;
  bool done = false;
  ++pending_;
  ws_->async_close(websocket::close_code::normal, [&](error_code) {
    --pending_;
    done = true;
  });
  runUntil([&] { return done && !reading_ && !writing_; }, after(timeout_s));
  if (!closed_) closed_ = CloseInfo{static_cast<int>(websocket::close_code::normal), "closed by the client"};
  teardown();
}

// ---- BackgroundViewer ---------------------------------------------------------------

BackgroundViewer::BackgroundViewer(const std::string& host, int port, const std::string& token,
                                   const nlohmann::json& subscribe) {
  const ConnectResult c = client_.connect(host, port);
  if (!c.ok) {
    failure_ = "connect: " + c.error;
    return;
  }
  client_.send(msg::hello("viewer", token));
  if (!client_.next("welcome", 3.0)) {
    failure_ = "no welcome";
    return;
  }
  if (!subscribe.is_null()) {
    client_.send(subscribe);
    const std::optional<nlohmann::json> a = client_.ack(subscribe.value("id", ""), 3.0);
    if (!a || !a->value("ok", false)) {
      failure_ = "subscription refused: " + (a ? a->dump() : std::string("no ack"));
      return;
    }
  }
  welcome_at_ = Clock::now();
  started_ = true;
  thread_ = std::thread([this] {
    while (!stop_.load()) client_.pump(0.02);
  });
}

BackgroundViewer::~BackgroundViewer() { stop(); }

void BackgroundViewer::stop() {
  if (thread_.joinable()) {
    stop_.store(true);
    thread_.join();
    stopped_at_ = Clock::now();
  }
}

std::vector<Clock::time_point> BackgroundViewer::statusArrivals() const {
  std::vector<Clock::time_point> out;
  for (const Received& r : client_.received()) {
    if (isType(r.message, "status")) out.push_back(r.arrival);
  }
  return out;
}

double BackgroundViewer::longestStatusGap() const {
  if (!started_) return 1e9;
  const std::vector<Clock::time_point> t = statusArrivals();
  Clock::time_point last = welcome_at_;
  double gap = 0;
  for (const Clock::time_point& a : t) {
    gap = std::max(gap, std::chrono::duration<double>(a - last).count());
    last = a;
  }
  const Clock::time_point end = stopped_at_ == Clock::time_point{} ? Clock::now() : stopped_at_;
  return std::max(gap, std::chrono::duration<double>(end - last).count());
}

double BackgroundViewer::statusRate() const {
  if (!started_) return 0;
  const Clock::time_point end = stopped_at_ == Clock::time_point{} ? Clock::now() : stopped_at_;
  const double span = std::chrono::duration<double>(end - welcome_at_).count();
  return span > 0 ? static_cast<double>(statusArrivals().size()) / span : 0;
}

// ---- messages -------------------------------------------------------------------------

namespace msg {

nlohmann::json hello(const std::string& role, const std::string& token) {
  return {{"type", "hello"}, {"role", role}, {"token", token}};
}
nlohmann::json heartbeat() { return {{"type", "heartbeat"}}; }
nlohmann::json goal(const std::string& id, double x, double y, double z, double yaw) {
  return {{"type", "goal"}, {"id", id}, {"pose", {{"x", x}, {"y", y}, {"z", z}, {"yaw", yaw}}}};
}
nlohmann::json stop(const std::string& id) { return {{"type", "stop"}, {"id", id}}; }
nlohmann::json resume(const std::string& id) { return {{"type", "resume"}, {"id", id}}; }
nlohmann::json claim(const std::string& id) { return {{"type", "claim"}, {"id", id}}; }
nlohmann::json release(const std::string& id) { return {{"type", "release"}, {"id", id}}; }
nlohmann::json disturb(const std::string& id, const std::array<double, 3>& force, double duration_s) {
  return {{"type", "disturb"}, {"id", id}, {"force", force}, {"duration", duration_s}};
}
nlohmann::json subscribe(const std::string& id, const nlohmann::json& streams) {
  return {{"type", "subscribe"}, {"id", id}, {"streams", streams}};
}
nlohmann::json sceneAddBox(const std::string& id, const std::array<double, 3>& center,
                           const std::array<double, 3>& size, double yaw) {
  return {{"type", "scene"},
          {"id", id},
          {"op", "add"},
          {"box", {{"center", center}, {"size", size}, {"yaw", yaw}}}};
}
nlohmann::json sceneRemove(const std::string& id, const std::string& object_id) {
  return {{"type", "scene"}, {"id", id}, {"op", "remove"}, {"object_id", object_id}};
}

}  // namespace msg

}  // namespace craneassist::tests
