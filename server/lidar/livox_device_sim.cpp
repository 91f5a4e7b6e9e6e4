#include "server/lidar/livox_device_sim.hpp"

#include <chrono>
#include <optional>
#include <system_error>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/udp.hpp>
#include <boost/asio/steady_timer.hpp>

#include "server/lidar/udp_link.hpp"

namespace craneassist::lidar {

namespace net = boost::asio;
using udp = net::ip::udp;
using Clock = std::chrono::steady_clock;


struct LivoxDeviceSim::Io {
  Io(net::io_context& io, LivoxDeviceSim& owner)
      : owner(owner), s(owner.settings_), socket(io), data_socket(io), timer(io), epoch(Clock::now()) {
    boost::system::error_code ec;
    socket.open(udp::v4());
    socket.bind(udp::endpoint(net::ip::make_address_v4(s.address), s.port), ec);
    if (ec) throw std::system_error(ec.value(), std::generic_category(), "LiDAR simulator " + s.address + ":" + std::to_string(s.port));
    data_socket.open(udp::v4());
    data_socket.bind(udp::endpoint(net::ip::make_address_v4(s.address), 0), ec);
    if (ec) throw std::system_error(ec.value(), std::generic_category(), "LiDAR simulator data socket on " + s.address);
    spherical = s.spherical;
  }

  LivoxDeviceSim& owner;
  const DeviceSimSettings& s;
  udp::socket socket, data_socket;
  net::steady_timer timer;
  Clock::time_point epoch;
  std::array<std::uint8_t, 1500> buf{};
  udp::endpoint from;
  std::optional<udp::endpoint> host_cmd, host_data;
  bool spherical = true;
  double last_broadcast = -1e9, last_heartbeat = 0;
  double next_firing = 0;  // device time of the next firing to send
  std::uint64_t packet_index = 0;

  double now() const { return std::chrono::duration<double>(Clock::now() - epoch).count(); }

  bool silent() {
    std::lock_guard lock(owner.mutex_);
    return owner.silent_;
  }
  template <class F>
  void update(F f) {
    std::lock_guard lock(owner.mutex_);
    f(owner.stats_);
  }

  void start() {
    read();
    tick();
  }

  void read() {
    socket.async_receive_from(net::buffer(buf), from, [this](const boost::system::error_code& ec, std::size_t n) {
      if (ec == net::error::operation_aborted) return;
      if (!ec && !silent()) onCommand(std::span(buf.data(), n), from);
      read();
    });
  }

  void reply(const livox::ControlFrame& request, std::vector<std::uint8_t> payload, const udp::endpoint& to) {
    livox::ControlFrame ack = request;
    ack.type = livox::CommandType::kAck;
    ack.data = std::move(payload);
    boost::system::error_code ec;
    socket.send_to(net::buffer(livox::encode(ack)), to, 0, ec);
  }

  void onCommand(std::span<const std::uint8_t> bytes, const udp::endpoint& sender) {
    const livox::ControlParse p = livox::parseControl(bytes);
    if (!p.frame || p.frame->type != livox::CommandType::kCommand) return;
    const livox::ControlFrame& f = *p.frame;
    update([](DeviceSimStats& st) { ++st.commands; });
    switch (f.command()) {
      case livox::Command::kHandshake: {
        const auto h = livox::decodeHandshake(f.data);
        if (!h) return reply(f, {1}, sender);
        const auto ip = net::ip::address_v4(h->host_ip);
        host_cmd = udp::endpoint(ip, h->cmd_port);
        host_data = udp::endpoint(ip, h->data_port);
        last_heartbeat = now();
        update([](DeviceSimStats& st) {
          st.handshaken = true;
          ++st.handshakes;
        });
        return reply(f, {0}, sender);
      }
      case livox::Command::kHeartbeat: {
        if (!host_cmd) return;
        last_heartbeat = now();
        update([](DeviceSimStats& st) { ++st.heartbeats; });
        livox::StatusCode status;
        livox::HeartbeatAck a{0, livox::WorkState::kNormal, 0, livox::encodeStatus(status)};
        return reply(f, livox::encode(a), sender);
      }
      case livox::Command::kCoordinateSystem:
        if (f.data.size() != 1 || f.data[0] > 1) return reply(f, {1}, sender);
        spherical = f.data[0] == 1;
        return reply(f, {0}, sender);
      case livox::Command::kSetReturnMode:
        // This simulated sensor gives one return per firing: only "first" and "strongest".
        return reply(f, {static_cast<std::uint8_t>(f.data.size() == 1 && f.data[0] <= 1 ? 0 : 1)}, sender);
      case livox::Command::kSampling: {
        if (f.data.size() != 1) return reply(f, {1}, sender);
        const bool on = f.data[0] == 1;
        if (on) next_firing = std::max(next_firing, now());
        update([on](DeviceSimStats& st) { st.sampling = on; });
        return reply(f, {0}, sender);
      }
      default:
        return reply(f, {1}, sender);
    }
  }

  void tick() {
    const double t = now();
    if (!silent()) {
      bool handshaken = false, sampling = false;
      {
        std::lock_guard lock(owner.mutex_);
        handshaken = owner.stats_.handshaken;
        sampling = owner.stats_.sampling;
      }
      if (handshaken && t - last_heartbeat > s.heartbeat_timeout_s) {
        host_cmd.reset();
        host_data.reset();
        handshaken = sampling = false;
        update([](DeviceSimStats& st) { st.handshaken = st.sampling = false; });
      }
      if (!handshaken && t - last_broadcast >= s.broadcast_s) {
        const livox::Broadcast b{s.broadcast_code, s.device_type};
        const auto frame = livox::encode(livox::makeFrame(livox::CommandType::kMessage, 0, livox::Command::kBroadcast, livox::encode(b)));
        boost::system::error_code ec;
        socket.send_to(net::buffer(frame), udp::endpoint(net::ip::make_address_v4(s.discovery_host), s.discovery_port), 0, ec);
        last_broadcast = t;
      }
      if (sampling && host_data) sendDue(t);
    }
    timer.expires_after(udp_link::kDeviceSendTick);
    timer.async_wait([this](const boost::system::error_code& ec) {
      if (!ec) tick();
    });
  }

  // Every whole packet whose firings lie before t.
  void sendDue(double t) {
    const livox::DataType type = spherical ? livox::DataType::kExtendedSpherical : livox::DataType::kExtendedCartesian;
    const std::size_t per = livox::pointsPerPacket(type);
    const double span = s.point_interval_s * static_cast<double>(per);
    int drop_every = 0;
    {
      std::lock_guard lock(owner.mutex_);
      drop_every = owner.drop_every_;
    }
    while (next_firing + span <= t) {
      const std::vector<livox::Point> points = owner.source_(next_firing, per);
      if (points.empty()) {
        next_firing += span;
        continue;
      }
      livox::PacketHeader h;
      h.data_type = type;
      h.timestamp = livox::nanosecondStamp(next_firing);
      next_firing += span;
      ++packet_index;
      if (drop_every > 0 && packet_index % static_cast<std::uint64_t>(drop_every) == 0) {
        update([](DeviceSimStats& st) { ++st.packets_dropped; });
        continue;
      }
      boost::system::error_code ec;
      data_socket.send_to(net::buffer(livox::encode(h, points)), *host_data, 0, ec);
      update([](DeviceSimStats& st) { ++st.packets_sent; });
    }
  }
};

LivoxDeviceSim::LivoxDeviceSim(DeviceSimSettings settings, FiringSource source)
    : settings_(std::move(settings)), source_(std::move(source)) {}

LivoxDeviceSim::~LivoxDeviceSim() = default;

void LivoxDeviceSim::attach(net::io_context& io) {
  io_ = std::make_unique<Io>(io, *this);
  io_->start();
}

void LivoxDeviceSim::detach() { io_.reset(); }

void LivoxDeviceSim::dropEvery(int n) {
  std::lock_guard lock(mutex_);
  drop_every_ = n;
}

void LivoxDeviceSim::setSilent(bool s) {
  std::lock_guard lock(mutex_);
  silent_ = s;
}

DeviceSimStats LivoxDeviceSim::stats() const {
  std::lock_guard lock(mutex_);
  return stats_;
}

}  // namespace craneassist::lidar
