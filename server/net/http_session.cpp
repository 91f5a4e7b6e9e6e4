#include "server/net/http_session.hpp"

#include <algorithm>
#include <chrono>

#include <boost/beast/core/bind_handler.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket/rfc6455.hpp>

#include "server/clock.hpp"
#include "server/log.hpp"
#include "server/net/foxglove_hub.hpp"
#include "server/net/hub.hpp"
#include "server/net/ws_session.hpp"

namespace craneassist::server::net {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = boost::asio::ip::tcp;

namespace {

template <class Response>
void secureHeaders(Response& res, bool tls) {
  res.set(http::field::server, kServerName);
  res.set("X-Content-Type-Options", "nosniff");
  res.set("X-Frame-Options", "DENY");            // the cab is never framed by another page
  res.set("Referrer-Policy", "no-referrer");     // nothing of the page's address leaves it
  // Once a browser has seen the cab over HTTPS it refuses a plain-HTTP impostor for a year.
  if (tls) res.set(http::field::strict_transport_security, "max-age=31536000");
}
// Whether a Sec-WebSocket-Protocol list ("a, b") offers `wanted`.
bool offersSubprotocol(const std::string& list, std::string_view wanted) {
  std::size_t start = 0;
  while (start <= list.size()) {
    const std::size_t end = std::min(list.find(',', start), list.size());
    std::string_view item(list.data() + start, end - start);
    while (!item.empty() && (item.front() == ' ' || item.front() == '\t')) item.remove_prefix(1);
    while (!item.empty() && (item.back() == ' ' || item.back() == '\t')) item.remove_suffix(1);
    if (item == wanted) return true;
    start = end + 1;
  }
  return false;
}

// The token of an upgrade: `Authorization: Bearer <token>`, else the query's `token=`.
std::string upgradeToken(const http::request<http::string_body>& req) {
  if (const auto auth = req.find(http::field::authorization); auth != req.end()) {
    const std::string value(auth->value());
    constexpr std::string_view kBearer = "Bearer ";
    return value.rfind(kBearer, 0) == 0 ? value.substr(kBearer.size()) : std::string();
  }
  const std::string_view target(req.target().data(), req.target().size());
  const std::size_t q = target.find('?');
  if (q == std::string_view::npos) return {};
  std::string_view query = target.substr(q + 1);
  while (!query.empty()) {
    const std::size_t amp = std::min(query.find('&'), query.size());
    const std::string_view pair = query.substr(0, amp);
    if (pair.rfind("token=", 0) == 0) return std::string(pair.substr(6));
    query.remove_prefix(std::min(amp + 1, query.size()));
  }
  return {};
}
}  // namespace

HttpSession::HttpSession(tcp::socket&& socket, const HttpShared& shared, std::string address, std::string peer)
    : stream_(std::move(socket), shared.tls), delay_(stream_.get_executor()), shared_(shared), address_(std::move(address)),
      peer_(std::move(peer)) {}

void HttpSession::start() {
  std::weak_ptr<HttpSession> weak = weak_from_this();
  ticket_ = shared_.hub.admission().admitHttp(address_, [weak] {
    // Evicted to make room (the oldest HTTP connection at the cap): closed now.
    if (auto self = weak.lock()) {
      self->ticket_ = 0;
      beast::error_code ec;
      beast::get_lowest_layer(self->stream_).socket().close(ec);
    }
  });
  if (ticket_ == 0) {
    log::write(log::kDebug, "network", "%s: connection refused (the address holds its share)", peer_.c_str());
    beast::error_code ec;
    beast::get_lowest_layer(stream_).socket().close(ec);
    return;
  }
  ++shared_.hub.stats().accepted;
  if (!stream_.isTls()) {
    doRead();
    return;
  }
  // The TLS handshake within the request timeout: a client that opens the socket and says
  // nothing (or speaks plain HTTP) holds its slot no longer than one that sends no request.
  beast::get_lowest_layer(stream_).expires_after(std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(shared_.hub.config().http_request_timeout_s)));
  stream_.tls().async_handshake(boost::asio::ssl::stream_base::server,
                                beast::bind_front_handler(&HttpSession::onHandshake, shared_from_this()));
}

void HttpSession::onHandshake(beast::error_code ec) {
  if (ec || ticket_ == 0) {
    ++shared_.hub.stats().tls_failures;
    log::write(log::kDebug, "network", "%s: TLS handshake failed: %s", peer_.c_str(), ec.message().c_str());
    end();
    return;
  }
  doRead();
}

void HttpSession::end() {
  if (ticket_ != 0) shared_.hub.admission().leave(ticket_);
  ticket_ = 0;
  beast::error_code ec;
  beast::get_lowest_layer(stream_).socket().shutdown(tcp::socket::shutdown_both, ec);
  beast::get_lowest_layer(stream_).socket().close(ec);
}

void HttpSession::doRead() {
  parser_.emplace();
  parser_->header_limit(8 * 1024);
  parser_->body_limit(1024);
  beast::get_lowest_layer(stream_).expires_after(std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(shared_.hub.config().http_request_timeout_s)));
  http::async_read(stream_, buffer_, *parser_, beast::bind_front_handler(&HttpSession::onRead, shared_from_this()));
}

void HttpSession::onRead(beast::error_code ec, std::size_t) {
  if (ec || ticket_ == 0) {
    end();
    return;
  }
  Request& req = parser_->get();
  if (websocket::is_upgrade(req)) {
    upgrade(parser_->release());
    return;
  }
  serve(req);
}

void HttpSession::upgrade(Request req) {
  const std::string target(req.target());
  if (target == "/foxglove" || target.rfind("/foxglove?", 0) == 0) {
    foxglove(std::move(req));
    return;
  }
  if (target != "/ws" && target.rfind("/ws?", 0) != 0) {
    respondText(req, 404, "Not found\n");
    return;
  }
  if (const auto origin = req.find(http::field::origin); origin != req.end()) {
    const std::string o(origin->value());
    const auto& allowed = shared_.allowed_origins;
    if (std::find(allowed.begin(), allowed.end(), o) == allowed.end()) {
      log::write(log::kWarning, "network", "%s: WebSocket from origin '%.80s' refused (not an allowed origin)",
                 peer_.c_str(), o.c_str());
      ++shared_.hub.stats().refused;
      respondText(req, 403, "Origin not allowed\n");
      return;
    }
  }
  Hub& hub = shared_.hub;
  Admission::Ticket ticket = ticket_;
  // The eviction callback names the session, which exists only once the slot is granted.
  auto evictable = std::make_shared<std::weak_ptr<WsSession>>();
  const Refusal r = hub.admission().upgrade(ticket, [evictable] {
    // Evicted: the oldest connection that has not said hello, closed to make room.
    if (auto s = evictable->lock()) {
      s->ticket = 0;
      s->abort();
    }
  });
  if (r != Refusal::kNone) {
    respondText(req, 503, "Too many connections from this address are waiting to say hello\n");
    return;
  }
  ticket_ = 0;  // the WebSocket session owns the slot now
  auto session = std::make_shared<WsSession>(std::move(stream_), hub, hub.nextId(), address_, peer_, ticket);
  *evictable = session;
  session->run(std::move(req));
}

void HttpSession::foxglove(Request req) {
  Hub& hub = shared_.hub;
  FoxgloveHub* fox = hub.foxglove();
  if (!fox) {
    respondText(req, 404, "The Foxglove endpoint is off (server.json foxglove.enabled).\n");
    return;
  }
  const auto offered = req.find(http::field::sec_websocket_protocol);
  if (offered == req.end() || !offersSubprotocol(std::string(offered->value()), kFoxgloveSubprotocol)) {
    ++hub.stats().foxglove_refused;
    respondText(req, 400, std::string("This endpoint speaks the WebSocket subprotocol ").append(kFoxgloveSubprotocol).append(" only.\n"));
    return;
  }
  // No origin check here: Foxglove's app runs from its own origin. The token is the key,
  // and a wrong one costs what a wrong hello costs.
  if (!hub.tokenValid(upgradeToken(req))) {
    ++hub.stats().foxglove_refused;
    const HelloFailure f = hub.admission().helloFailed(address_, serviceTime());
    if (f.log) log::write(log::kWarning, "network", "%s: /foxglove with a token that opens nothing", peer_.c_str());
    auto req_copy = std::make_shared<Request>(std::move(req));
    delay_.expires_after(std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(f.delay_s)));
    delay_.async_wait([self = shared_from_this(), req_copy](beast::error_code ec) {
      if (ec || self->ticket_ == 0) {
        self->end();
        return;
      }
      self->respondText(*req_copy, 401, "The token opens nothing here (Authorization: Bearer, or ?token=).\n");
    });
    return;
  }
  Admission::Ticket ticket = ticket_;
  auto evictable = std::make_shared<std::weak_ptr<FoxgloveSession>>();
  const auto evict = [evictable] {
    if (auto s = evictable->lock()) {
      s->ticket = 0;
      s->abort();
    }
  };
  if (!fox->hasRoom() || hub.admission().upgrade(ticket, evict) != Refusal::kNone) {
    ++hub.stats().foxglove_refused;
    respondText(req, 503, "Every Foxglove slot is taken.\n");
    return;
  }
  ticket_ = 0;  // the session owns the slot now (refused below: freed here)
  if (hub.admission().authenticate(ticket, false) != Refusal::kNone) {
    hub.admission().leave(ticket);
    ++hub.stats().foxglove_refused;
    // The connection's admission is gone: answer without keeping it open.
    auto res = std::make_shared<http::response<http::string_body>>(http::status::service_unavailable, req.version());
    secureHeaders(*res, stream_.isTls());
    res->set(http::field::content_type, "text/plain; charset=utf-8");
    res->keep_alive(false);
    res->body() = "Every viewer slot is taken.\n";
    res->prepare_payload();
    send(std::move(res));
    return;
  }
  auto session = std::make_shared<FoxgloveSession>(std::move(stream_), *fox, fox->nextId(), address_, peer_, ticket);
  *evictable = session;
  session->run(std::move(req));
}

template <class Response>
void HttpSession::send(std::shared_ptr<Response> res) {
  http::async_write(stream_, *res, [self = shared_from_this(), res](beast::error_code ec, std::size_t) {
    if (ec || !res->keep_alive() || self->ticket_ == 0) {
      self->end();
      return;
    }
    self->doRead();
  });
}

void HttpSession::respondText(const Request& req, unsigned status, const std::string& body, const std::string& type) {
  auto res = std::make_shared<http::response<http::string_body>>(static_cast<http::status>(status), req.version());
  secureHeaders(*res, stream_.isTls());
  res->set(http::field::content_type, type);
  res->set(http::field::cache_control, "no-store");
  res->keep_alive(req.keep_alive() && status == 200);
  if (req.method() != http::verb::head) res->body() = body;
  res->prepare_payload();
  send(std::move(res));
}

void HttpSession::health(const Request& req) {
  Hub& hub = shared_.hub;
  const auto auth = req.find(http::field::authorization);
  if (auth == req.end()) {
    respondText(req, 200, hub.health(false) + "\n", "application/json");
    return;
  }
  const std::string value(auth->value());
  constexpr std::string_view kBearer = "Bearer ";
  if (value.rfind(kBearer, 0) == 0 && hub.tokenValid(value.substr(kBearer.size()))) {
    respondText(req, 200, hub.health(true) + "\n", "application/json");
    return;
  }
  // A wrong token costs what a wrong hello costs: the answer waits.
  const HelloFailure f = hub.admission().helloFailed(address_, serviceTime());
  if (f.log) log::write(log::kWarning, "network", "%s: /health with a wrong token", peer_.c_str());
  auto req_copy = std::make_shared<Request>(req);
  delay_.expires_after(std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(f.delay_s)));
  delay_.async_wait([self = shared_from_this(), req_copy](beast::error_code ec) {
    if (ec || self->ticket_ == 0) {
      self->end();
      return;
    }
    self->respondText(*req_copy, 401, "The token opens nothing here.\n");
  });
}

void HttpSession::serve(const Request& req) {
  if (req.method() != http::verb::get && req.method() != http::verb::head) {
    respondText(req, 405, "GET or HEAD only\n");
    return;
  }
  std::string_view target(req.target().data(), req.target().size());
  if (target == "/health" || target.rfind("/health?", 0) == 0) {
    health(req);
    return;
  }
  const std::optional<StaticFile> file = shared_.files.resolve(target);
  if (!file) {
    respondText(req, 404, "Not found\n");
    return;
  }
  http::file_body::value_type body;
  beast::error_code ec;
  body.open(file->file.c_str(), beast::file_mode::scan, ec);
  if (ec) {
    respondText(req, 404, "Not found\n");
    return;
  }
  const auto size = body.size();
  if (req.method() == http::verb::head) {
    auto res = std::make_shared<http::response<http::empty_body>>(http::status::ok, req.version());
    secureHeaders(*res, stream_.isTls());
    res->set(http::field::content_type, file->mime);
    res->content_length(size);
    res->keep_alive(req.keep_alive());
    send(std::move(res));
    return;
  }
  auto res = std::make_shared<http::response<http::file_body>>(std::piecewise_construct, std::make_tuple(std::move(body)),
                                                               std::make_tuple(http::status::ok, req.version()));
  secureHeaders(*res, stream_.isTls());
  res->set(http::field::content_type, file->mime);
  res->content_length(size);
  res->keep_alive(req.keep_alive());
  send(std::move(res));
}

}  // namespace craneassist::server::net
