// One HTTP connection, over TLS (HTTPS) or, on a loopback bind only, plain: GET/HEAD of the web pages (static_files.hpp), /health, the upgrade on /foxglove (foxglove_hub.hpp), and the
// WebSocket upgrade on /ws, which hands the socket to a WsSession. Network thread only.
// A request must arrive within http_request_timeout_s (the first, and each next one on a
// kept-alive connection); headers are capped at 8 KiB and bodies at 1 KiB.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/beast/core/flat_buffer.hpp>
#include <boost/beast/http/parser.hpp>
#include <boost/beast/http/string_body.hpp>

#include "server/net/admission.hpp"
#include "server/net/flex_stream.hpp"
#include "server/net/static_files.hpp"

namespace craneassist::server::net {

class Hub;

// What every HTTP session shares (owned by NetworkServer).
struct HttpShared {
  Hub& hub;
  const StaticFiles& files;
  const std::vector<std::string>& allowed_origins;
  boost::asio::ssl::context* tls = nullptr;  // null: plain HTTP (a loopback bind only)
};

class HttpSession : public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(boost::asio::ip::tcp::socket&& socket, const HttpShared& shared, std::string address, std::string peer);
  // Admits the connection (admission.hpp) and starts reading; a refused one is closed.
  void start();

 private:
  using Request = boost::beast::http::request<boost::beast::http::string_body>;
  void onHandshake(boost::beast::error_code ec);
  void doRead();
  void onRead(boost::beast::error_code ec, std::size_t bytes);
  void upgrade(Request req);
  void foxglove(Request req);  // the upgrade on /foxglove (foxglove_hub.hpp)
  void serve(const Request& req);
  void health(const Request& req);
  void respondText(const Request& req, unsigned status, const std::string& body,
                   const std::string& type = "text/plain; charset=utf-8");
  template <class Response>
  void send(std::shared_ptr<Response> res);
  void end();  // the connection is over: its admission slot is freed

  FlexStream stream_;
  boost::beast::flat_buffer buffer_;
  std::optional<boost::beast::http::request_parser<boost::beast::http::string_body>> parser_;
  boost::asio::steady_timer delay_;
  const HttpShared& shared_;
  const std::string address_, peer_;
  Admission::Ticket ticket_ = 0;
};

}  // namespace craneassist::server::net
