#include "server/ws_server.hpp"

#include <sys/resource.h>

#include <algorithm>

#include <atomic>
#include <chrono>
#include <future>
#include <mutex>
#include <thread>
#include <vector>

#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/ssl/context.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>

#include "server/clock.hpp"
#include "server/log.hpp"
#include "server/net/http_session.hpp"
#include "server/net/hub.hpp"
#include "server/net/static_files.hpp"
#include "server/realtime.hpp"

#include <openssl/ssl.h>

namespace craneassist::server {

namespace asio = boost::asio;
using tcp = asio::ip::tcp;
using boost::system::error_code;

namespace {

// The origins of the service's own pages: http://<bind>:<port>, and the loopback names on
// a loopback or wildcard bind, with the port actually bound (so --port carries over).
std::vector<std::string> effectiveOrigins(const ServerConfig& c, int port) {
  std::vector<std::string> out = c.allowed_origins;
  const auto add = [&](const std::string& host) {
    const std::string o = std::string(c.tls() ? "https://" : "http://") + host + ":" + std::to_string(port);
    if (std::find(out.begin(), out.end(), o) == out.end()) out.push_back(o);
  };
  error_code ec;
  const asio::ip::address a = asio::ip::make_address(c.bind_address, ec);
  if (ec) return out;
  if (a.is_v6()) {
    if (!a.is_unspecified()) add("[" + a.to_string() + "]");
  } else if (!a.is_unspecified()) {
    add(a.to_string());
  }
  if (a.is_loopback() || a.is_unspecified()) {
    add("localhost");
    add("127.0.0.1");
    add("[::1]");
  }
  return out;
}

// Raises the soft descriptor limit towards `wanted` (never above the hard limit); the
// limit in force afterwards.
std::size_t raiseOpenFileLimit(std::size_t wanted) {
  rlimit rl{};
  if (getrlimit(RLIMIT_NOFILE, &rl) != 0) return 0;
  const rlim_t target = rl.rlim_max == RLIM_INFINITY ? wanted : std::min<rlim_t>(wanted, rl.rlim_max);
  if (rl.rlim_cur != RLIM_INFINITY && rl.rlim_cur < target) {
    rlimit raised = rl;
    raised.rlim_cur = target;
    if (setrlimit(RLIMIT_NOFILE, &raised) == 0) rl = raised;
  }
  return rl.rlim_cur == RLIM_INFINITY ? wanted : static_cast<std::size_t>(rl.rlim_cur);
}

// The listener's TLS: TLS 1.2 and 1.3 only, the certificate chain and its key from the
// configured PEM files, the key checked against the certificate.
std::unique_ptr<asio::ssl::context> tlsContext(const ServerConfig& c) {
  auto ctx = std::make_unique<asio::ssl::context>(asio::ssl::context::tls_server);
  ctx->set_options(asio::ssl::context::default_workarounds | asio::ssl::context::no_sslv2 |
                   asio::ssl::context::no_sslv3 | asio::ssl::context::no_tlsv1 | asio::ssl::context::no_tlsv1_1 |
                   asio::ssl::context::single_dh_use);
  error_code ec;
  ctx->use_certificate_chain_file(c.tls_certificate, ec);
  if (ec) throw std::runtime_error("server.tls.certificate: cannot load '" + c.tls_certificate + "': " + ec.message());
  ctx->use_private_key_file(c.tls_private_key, asio::ssl::context::pem, ec);
  if (ec) throw std::runtime_error("server.tls.private_key: cannot load '" + c.tls_private_key + "': " + ec.message());
  if (SSL_CTX_check_private_key(ctx->native_handle()) != 1) {
    throw std::runtime_error("server.tls.private_key: '" + c.tls_private_key + "' is not the key of '" +
                             c.tls_certificate + "'");
  }
  return ctx;
}

bool outOfDescriptors(const error_code& ec) {
  return ec == boost::system::errc::too_many_files_open || ec == boost::system::errc::too_many_files_open_in_system ||
         ec == boost::system::errc::no_buffer_space || ec == boost::system::errc::not_enough_memory;
}

}  // namespace

// ---- NetworkServer -----------------------------------------------------------------------

struct NetworkServer::Impl {
  explicit Impl(const NetworkContext& c)
      : ctx(c), ioc(1), acceptor(ioc), backoff_timer(ioc), hub(c, ioc), files(c.config.web_root),
        shared{hub, files, origins} {}

  void accept() {
    acceptor.async_accept(ioc, [this](error_code ec, tcp::socket socket) {
      if (ec == asio::error::operation_aborted) return;
      if (outOfDescriptors(ec)) {
        // No descriptor for the connection: wait (doubling up to 1 s) instead of retrying
        // at once, which would spin and flood the log. One line per episode.
        if (backoff_ms == 0) {
          backoff_ms = 10;
          backoff_since = serviceTime();
          ++hub.stats().accept_backoffs;
          log::write(log::kError, "network", "accept: %s: new connections wait until descriptors are free",
                     ec.message().c_str());
        } else {
          backoff_ms = std::min(backoff_ms * 2, 1000);
        }
        backoff_timer.expires_after(std::chrono::milliseconds(backoff_ms));
        backoff_timer.async_wait([this](error_code e) {
          if (!e) accept();
        });
        return;
      }
      if (ec) {
        log::write(log::kDebug, "network", "accept: %s", ec.message().c_str());
        accept();
        return;
      }
      if (backoff_ms != 0) {
        log::write(log::kWarning, "network", "accept: connections are accepted again after %.1f s",
                   serviceTime() - backoff_since);
        backoff_ms = 0;
      }
      // Small frames (acks, status) go out at once: without TCP_NODELAY, Nagle holds a
      // frame behind an unacknowledged one until the peer's delayed ACK (40 ms on Linux).
      error_code option_ec;
      socket.set_option(tcp::no_delay(true), option_ec);
      const tcp::endpoint ep = socket.remote_endpoint(option_ec);
      const std::string address = option_ec ? std::string("?") : ep.address().to_string();
      const std::string peer = option_ec ? address : address + ":" + std::to_string(ep.port());
      std::make_shared<net::HttpSession>(std::move(socket), shared, address, peer)->start();
      accept();
    });
  }

  NetworkContext ctx;
  asio::io_context ioc;
  tcp::acceptor acceptor;
  asio::steady_timer backoff_timer;
  int backoff_ms = 0;
  double backoff_since = 0;
  net::Hub hub;
  net::StaticFiles files;
  std::vector<std::string> origins;
  net::HttpShared shared;
  std::unique_ptr<asio::ssl::context> tls;
  std::thread thread;
  int port = 0;
  std::atomic<bool> running{false};
  mutable std::mutex stats_mutex;
  NetworkStats stats_copy;
};

NetworkServer::NetworkServer(const NetworkContext& context) : impl_(std::make_unique<Impl>(context)) {}

NetworkServer::~NetworkServer() { stop(); }

void NetworkServer::start() {
  Impl& im = *impl_;
  error_code ec;
  const auto address = asio::ip::make_address(im.ctx.config.bind_address, ec);
  if (ec) throw std::runtime_error("server.bind_address: '" + im.ctx.config.bind_address + "' is not an IP address");
  const tcp::endpoint endpoint(address, static_cast<unsigned short>(im.ctx.config.port));
  im.acceptor.open(endpoint.protocol(), ec);
  if (!ec) im.acceptor.set_option(asio::socket_base::reuse_address(true), ec);
  if (!ec) im.acceptor.bind(endpoint, ec);
  if (!ec) im.acceptor.listen(asio::socket_base::max_listen_connections, ec);
  if (ec) {
    throw std::runtime_error("cannot listen on " + im.ctx.config.bind_address + ":" +
                             std::to_string(im.ctx.config.port) + ": " + ec.message());
  }
  im.port = im.acceptor.local_endpoint().port();
  im.origins = effectiveOrigins(im.ctx.config, im.port);
  if (!im.ctx.config.web_root.empty() && !im.files.available()) {
    log::write(log::kWarning, "network", "web_root '%s' does not exist: HTTP pages answer 404",
               im.ctx.config.web_root.c_str());
  }
  const ServerConfig& cfg = im.ctx.config;
  if (cfg.tls()) {
    im.tls = tlsContext(cfg);
    im.shared.tls = im.tls.get();
  }
  const std::size_t needed = cfg.max_sessions + cfg.max_pending_hello + cfg.max_http_connections + 64;
  const std::size_t limit = raiseOpenFileLimit(cfg.open_files);
  if (limit < needed) {
    log::write(log::kWarning, "network",
               "only %zu file descriptors (RLIMIT_NOFILE) for %zu connections at most: raise LimitNOFILE or lower the "
               "limits in server.json",
               limit, needed - 64);
  }
  im.accept();
  im.hub.startTimers();
  im.running = true;
  im.thread = std::thread([&im] {
    for (;;) {
      try {
        im.ioc.run();
        return;
      } catch (const std::exception& e) {
        // A handler threw: log it and keep serving; one bad message must not end the service.
        log::write(log::kError, "network", "handler failed: %s", e.what());
      }
    }
  });
  setRealtimePriority(im.thread, im.ctx.config.network_realtime_priority, "network");
  log::write(log::kInfo, "network", "listening on %s:%d (%s, WebSocket /ws, web files from %s)",
             im.ctx.config.bind_address.c_str(), im.port,
             cfg.tls() ? "HTTPS and WSS only" : "plain HTTP, loopback only", im.ctx.config.web_root.c_str());
}

int NetworkServer::port() const { return impl_->port; }

void NetworkServer::publish(std::shared_ptr<const ControlSnapshot> snapshot) {
  if (!impl_->running.load()) return;
  asio::post(impl_->ioc, [this, snap = std::move(snapshot)] {
    impl_->hub.snapshot(snap);
    std::lock_guard lock(impl_->stats_mutex);
    impl_->stats_copy = impl_->hub.statsNow();
  });
}

void NetworkServer::beginShutdown() {
  if (!impl_->running.load()) return;
  asio::post(impl_->ioc, [this] { impl_->hub.beginShutdown(); });
}

void NetworkServer::stop() {
  Impl& im = *impl_;
  if (!im.running.exchange(false)) return;
  asio::post(im.ioc, [&im] {
    error_code ec;
    im.acceptor.close(ec);
    im.backoff_timer.cancel();
    im.hub.stopTimers();
    im.hub.closeAll();
  });
  // Give the close handshakes a moment, then stop whatever is left.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(2);
  for (;;) {
    std::size_t open = 0;
    {
      auto p = std::make_shared<std::promise<std::size_t>>();
      auto f = p->get_future();
      asio::post(im.ioc, [&im, p] { p->set_value(im.hub.count()); });
      if (f.wait_for(std::chrono::milliseconds(200)) == std::future_status::ready) open = f.get();
    }
    if (open == 0 || std::chrono::steady_clock::now() > deadline) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  im.ioc.stop();
  if (im.thread.joinable()) im.thread.join();
}

NetworkStats NetworkServer::stats() const {
  std::lock_guard lock(impl_->stats_mutex);
  return impl_->stats_copy;
}

}  // namespace craneassist::server
