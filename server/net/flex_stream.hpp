// One connection's byte stream, TLS or plain, chosen when the connection is accepted:
// the HTTP session and the WebSocket session above it are one type whatever the listener
// serves. With TLS every read and write goes through OpenSSL (Beast's ssl_stream over the
// tcp_stream); plain, straight to the tcp_stream. next_layer() is the tcp_stream in both
// cases, so beast::get_lowest_layer() reaches the socket and its timeouts as before.
// Network thread only. Included by the network's own files (it brings in OpenSSL's and
// Beast's SSL headers).
#pragma once

#include <memory>
#include <utility>

#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/ssl/context.hpp>
#include <boost/beast/core/tcp_stream.hpp>
#include <boost/beast/ssl/ssl_stream.hpp>
#include <boost/beast/websocket/ssl.hpp>
#include <boost/beast/websocket/teardown.hpp>

namespace craneassist::server::net {

class FlexStream {
 public:
  using TlsStream = boost::beast::ssl_stream<boost::beast::tcp_stream>;
  using executor_type = boost::beast::tcp_stream::executor_type;

  // `tls`: the listener's TLS context, or null for plain TCP (a loopback bind only,
  // server_config.hpp).
  FlexStream(boost::asio::ip::tcp::socket&& socket, boost::asio::ssl::context* tls) {
    if (tls) {
      tls_ = std::make_unique<TlsStream>(std::move(socket), *tls);
    } else {
      plain_ = std::make_unique<boost::beast::tcp_stream>(std::move(socket));
    }
  }

  bool isTls() const { return tls_ != nullptr; }
  TlsStream& tls() { return *tls_; }
  boost::beast::tcp_stream& next_layer() { return tls_ ? tls_->next_layer() : *plain_; }
  const boost::beast::tcp_stream& next_layer() const { return tls_ ? tls_->next_layer() : *plain_; }
  executor_type get_executor() noexcept { return next_layer().get_executor(); }

  template <class MutableBuffers, class ReadHandler>
  auto async_read_some(const MutableBuffers& buffers, ReadHandler&& handler) {
    if (tls_) return tls_->async_read_some(buffers, std::forward<ReadHandler>(handler));
    return plain_->async_read_some(buffers, std::forward<ReadHandler>(handler));
  }
  template <class ConstBuffers, class WriteHandler>
  auto async_write_some(const ConstBuffers& buffers, WriteHandler&& handler) {
    if (tls_) return tls_->async_write_some(buffers, std::forward<WriteHandler>(handler));
    return plain_->async_write_some(buffers, std::forward<WriteHandler>(handler));
  }

  // The WebSocket close's teardown (found by Beast through ADL): TLS's close_notify then
  // the TCP shutdown, or the TCP shutdown alone.
  friend void teardown(boost::beast::role_type role, FlexStream& s, boost::beast::error_code& ec) {
    using boost::beast::websocket::teardown;
    if (s.tls_) {
      teardown(role, *s.tls_, ec);
    } else {
      teardown(role, *s.plain_, ec);
    }
  }
  template <class TeardownHandler>
  friend void async_teardown(boost::beast::role_type role, FlexStream& s, TeardownHandler&& handler) {
    using boost::beast::websocket::async_teardown;
    if (s.tls_) {
      async_teardown(role, *s.tls_, std::forward<TeardownHandler>(handler));
    } else {
      async_teardown(role, *s.plain_, std::forward<TeardownHandler>(handler));
    }
  }

 private:
  std::unique_ptr<TlsStream> tls_;
  std::unique_ptr<boost::beast::tcp_stream> plain_;
};

}  // namespace craneassist::server::net
