#include "server/lidar/livox_driver.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <system_error>

#include <sys/socket.h>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/udp.hpp>
#include <boost/asio/steady_timer.hpp>

#include "server/clock.hpp"
#include "server/lidar/frame_assembler.hpp"
#include "server/lidar/livox_protocol.hpp"
#include "server/lidar/udp_link.hpp"

namespace craneassist::lidar {

namespace net = boost::asio;
using udp = net::ip::udp;
using server::serviceTime;

const char* toString(LinkState s) {
  switch (s) {
    case LinkState::kSearching: return "searching";
    case LinkState::kHandshaking: return "handshaking";
    case LinkState::kConnected: return "connected";
    case LinkState::kSampling: return "sampling";
  }
  return "searching";
}

std::uint16_t freeUdpPort() {
  net::io_context io;
  udp::socket s(io, udp::endpoint(udp::v4(), 0));
  return s.local_endpoint().port();
}

int enlargeReceiveBuffer(int fd, int bytes) {
  int got = 0;
  socklen_t len = sizeof got;
  ::setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &bytes, sizeof bytes);
  ::getsockopt(fd, SOL_SOCKET, SO_RCVBUF, &got, &len);
  if (got < bytes) {
    ::setsockopt(fd, SOL_SOCKET, SO_RCVBUFFORCE, &bytes, sizeof bytes);
    ::getsockopt(fd, SOL_SOCKET, SO_RCVBUF, &got, &len);
  }
  return got;
}

struct LivoxDriver::Io {
  Io(net::io_context& io, const LivoxSettings& s, FrameSink& sink, std::mutex& m, LivoxStats& st)
      : settings(s), sink(sink), mutex(m), stats(st), cmd(io), data(io), timer(io) {
    const auto bind = [](udp::socket& sock, const char* what, std::uint16_t port, bool reuse) {
      sock.open(udp::v4());
      if (reuse) sock.set_option(net::socket_base::reuse_address(true));
      boost::system::error_code ec;
      sock.bind(udp::endpoint(udp::v4(), port), ec);
      if (ec) throw std::system_error(ec.value(), std::generic_category(), std::string("LiDAR ") + what + " port " + std::to_string(port));
    };
    bind(cmd, "command", s.cmd_port, false);
    bind(data, "data", s.data_port, false);
    rcvbuf = enlargeReceiveBuffer(data.native_handle(), udp_link::kDataBufferBytes);
    if (s.discovery_port != 0) {
      discovery.emplace(io);
      bind(*discovery, "discovery", s.discovery_port, true);  // several drivers listen to one broadcast port
    }
    if (!s.device_ip.empty()) device = udp::endpoint(net::ip::make_address_v4(s.device_ip), s.device_port);
  }

  const LivoxSettings& settings;
  FrameSink& sink;
  std::mutex& mutex;  // stats: the driver's, read from any thread
  LivoxStats& stats;
  udp::socket cmd, data;
  std::optional<udp::socket> discovery;
  net::steady_timer timer;
  std::array<std::uint8_t, udp_link::kDatagramMax> cmd_buf{}, data_buf{}, disc_buf{};
  udp::endpoint cmd_from, data_from, disc_from;
  std::optional<udp::endpoint> device;  // where commands go
  int rcvbuf = 0;
  std::uint16_t seq = 0;

  // The connection.
  double sent_at = -1;        // the pending command's time
  livox::Command pending = livox::Command::kHandshake;
  double last_heartbeat_sent = -1, last_heartbeat_ack = -1;

  // The frame being assembled.
  FrameAssembler assembler{settings.name, settings.frame_period_s, settings.point_interval_s};

  void start() {
    {
      std::lock_guard lock(mutex);
      stats.receive_buffer_bytes = rcvbuf;
    }
    readCmd();
    readData();
    if (discovery) readDiscovery();
    tick();
  }

  void setState(LinkState s) {
    std::lock_guard lock(mutex);
    stats.state = s;
  }
  LinkState state() const {
    std::lock_guard lock(mutex);
    return stats.state;
  }

  void send(livox::Command c, std::vector<std::uint8_t> payload = {}) {
    if (!device) return;
    const std::vector<std::uint8_t> frame = livox::encode(livox::makeFrame(livox::CommandType::kCommand, ++seq, c, std::move(payload)));
    boost::system::error_code ec;
    cmd.send_to(net::buffer(frame), *device, 0, ec);
    pending = c;
    sent_at = serviceTime();
  }

  void handshake() {
    livox::Handshake h;
    const auto ip = net::ip::make_address_v4(settings.host_ip).to_bytes();
    std::copy(ip.begin(), ip.end(), h.host_ip.begin());
    h.data_port = data.local_endpoint().port();
    h.cmd_port = cmd.local_endpoint().port();
    h.imu_port = h.data_port;
    setState(LinkState::kHandshaking);
    send(livox::Command::kHandshake, livox::encode(h));
  }

  void tick() {
    const double now = serviceTime();
    const LinkState s = state();
    if (s == LinkState::kSearching && device && settings.discovery_port == 0) handshake();
    if ((s == LinkState::kHandshaking || s == LinkState::kConnected) && now - sent_at > settings.command_timeout_s) {
      if (s == LinkState::kHandshaking) handshake();  // the device may not have heard it
      else send(pending, pending == livox::Command::kSampling ? std::vector<std::uint8_t>{1} : configPayload(pending));
    }
    if (s == LinkState::kConnected || s == LinkState::kSampling) {
      if (now - last_heartbeat_sent >= settings.heartbeat_s) {
        const std::vector<std::uint8_t> f =
            livox::encode(livox::makeFrame(livox::CommandType::kCommand, ++seq, livox::Command::kHeartbeat));
        boost::system::error_code ec;
        cmd.send_to(net::buffer(f), *device, 0, ec);
        last_heartbeat_sent = now;
      }
      if (now - last_heartbeat_ack > settings.heartbeat_timeout_s) {
        {
          std::lock_guard lock(mutex);
          stats.state = LinkState::kSearching;
          ++stats.connections_lost;
          stats.last_drop = "no heartbeat answer for " + std::to_string(now - last_heartbeat_ack).substr(0, 4) + " s";
        }
        if (settings.device_ip.empty()) device.reset();
        assembler.reset();
      }
    }
    timer.expires_after(std::chrono::duration_cast<net::steady_timer::duration>(std::chrono::duration<double>(udp_link::kDriverTick)));
    timer.async_wait([this](const boost::system::error_code& ec) {
      if (!ec) tick();
    });
  }

  std::vector<std::uint8_t> configPayload(livox::Command c) const {
    if (c == livox::Command::kCoordinateSystem) return {1};  // spherical
    if (c == livox::Command::kSetReturnMode) return {static_cast<std::uint8_t>(settings.return_mode)};
    return {};
  }

  // The next step after an acked command.
  void acked(livox::Command c) {
    const double now = serviceTime();
    switch (c) {
      case livox::Command::kHandshake:
        {
          std::lock_guard lock(mutex);
          ++stats.handshakes;
          stats.state = LinkState::kConnected;
        }
        last_heartbeat_ack = now;
        last_heartbeat_sent = -1;
        send(livox::Command::kCoordinateSystem, configPayload(livox::Command::kCoordinateSystem));
        break;
      case livox::Command::kCoordinateSystem:
        send(livox::Command::kSetReturnMode, configPayload(livox::Command::kSetReturnMode));
        break;
      case livox::Command::kSetReturnMode:
        send(livox::Command::kSampling, {1});
        break;
      case livox::Command::kSampling:
        setState(LinkState::kSampling);
        sent_at = std::numeric_limits<double>::infinity();  // nothing pending
        break;
      default: break;
    }
  }

  void readCmd() {
    cmd.async_receive_from(net::buffer(cmd_buf), cmd_from, [this](const boost::system::error_code& ec, std::size_t n) {
      if (ec == net::error::operation_aborted) return;
      if (!ec) onControl(std::span(cmd_buf.data(), n), cmd_from);
      readCmd();
    });
  }

  void readDiscovery() {
    discovery->async_receive_from(net::buffer(disc_buf), disc_from, [this](const boost::system::error_code& ec, std::size_t n) {
      if (ec == net::error::operation_aborted) return;
      if (!ec) onControl(std::span(disc_buf.data(), n), disc_from);
      readDiscovery();
    });
  }

  void readData() {
    data.async_receive_from(net::buffer(data_buf), data_from, [this](const boost::system::error_code& ec, std::size_t n) {
      if (ec == net::error::operation_aborted) return;
      if (!ec) onData(std::span(data_buf.data(), n), data_from);
      readData();
    });
  }

  void drop(std::uint64_t LivoxStats::*counter, std::string why) {
    std::lock_guard lock(mutex);
    ++(stats.*counter);
    stats.last_drop = std::move(why);
  }

  void onControl(std::span<const std::uint8_t> bytes, const udp::endpoint& from) {
    const livox::ControlParse p = livox::parseControl(bytes);
    if (!p.frame) return drop(&LivoxStats::control_corrupt, "control frame from " + from.address().to_string() + ": " + p.error);
    const livox::ControlFrame& f = *p.frame;
    if (f.command() == livox::Command::kBroadcast && f.type == livox::CommandType::kMessage) {
      const auto b = livox::decodeBroadcast(f.data);
      if (!b) return drop(&LivoxStats::control_corrupt, "broadcast of " + std::to_string(f.data.size()) + " bytes");
      // Ours: the configured code; else the configured address; else (commissioning) the
      // first device heard.
      const bool ours = !settings.broadcast_code.empty() ? b->broadcast_code == settings.broadcast_code
                        : !settings.device_ip.empty()    ? from.address().to_string() == settings.device_ip
                                                         : !device || from.address() == device->address();
      if (!ours || state() != LinkState::kSearching) return;
      device = udp::endpoint(from.address(), settings.device_port);
      {
        std::lock_guard lock(mutex);
        stats.device = from.address().to_string() + " (" + b->broadcast_code + ")";
      }
      handshake();
      return;
    }
    if (!device || from.address() != device->address()) return drop(&LivoxStats::foreign, "control frame from " + from.address().to_string());
    if (f.type == livox::CommandType::kAck) {
      const auto ret = livox::returnCode(f.data);
      if (f.command() == livox::Command::kHeartbeat) {
        if (const auto a = livox::decodeHeartbeatAck(f.data); a && a->ret_code == 0) {
          last_heartbeat_ack = serviceTime();
          std::lock_guard lock(mutex);
          stats.device_status = livox::describe(livox::decodeStatus(a->status_code));
        }
        return;
      }
      if (f.command() != pending || !ret) return;
      if (*ret == 0) return acked(f.command());
      {
        std::lock_guard lock(mutex);
        stats.last_drop = std::string("the device refused ") + livox::toString(f.command()) + " (return code " +
                          std::to_string(*ret) + ")";
      }
      // A refused setting leaves the device's own; sampling goes on without it. A refused
      // handshake or start is asked again at the next timeout.
      if (f.command() == livox::Command::kCoordinateSystem || f.command() == livox::Command::kSetReturnMode) {
        acked(f.command());
      }
      return;
    }
    if (f.command() == livox::Command::kAbnormalStatus && f.data.size() == 4) {
      const std::uint32_t word = f.data[0] | (f.data[1] << 8) | (f.data[2] << 16) | (std::uint32_t{f.data[3]} << 24);
      std::lock_guard lock(mutex);
      stats.device_status = livox::describe(livox::decodeStatus(word));
    }
  }

  void onData(std::span<const std::uint8_t> bytes, const udp::endpoint& from) {
    const double arrived = serviceTime();
    if (!device || from.address() != device->address()) return drop(&LivoxStats::foreign, "data from " + from.address().to_string());
    const livox::PacketParse p = livox::parsePointPacket(bytes);
    if (!p.packet) {
      const bool unknown = p.error.rfind("data type", 0) == 0;
      return drop(unknown ? &LivoxStats::unknown_type : &LivoxStats::corrupt, p.error);
    }
    const livox::PointPacket& pkt = *p.packet;
    if (pkt.header.data_type == livox::DataType::kImu) {  // counted; the map has no use for it
      std::lock_guard lock(mutex);
      ++stats.imu_packets;
      return;
    }
    const std::optional<double> t = livox::packetTime(pkt.header);
    if (!t) return drop(&LivoxStats::corrupt, "time stamp invalid");
    const FrameAssembler::Added added =
        assembler.add(*t, settings.point_interval_s, pkt.points, arrived, pkt.header.status_code, sink);
    if (added.reordered) return drop(&LivoxStats::reordered, "packet before the previous one");
    std::lock_guard lock(mutex);
    added.countInto(stats, bytes.size(), arrived);
  }
};

LivoxDriver::LivoxDriver(LivoxSettings settings, FrameSink sink) : settings_(std::move(settings)), sink_(std::move(sink)) {}

LivoxDriver::~LivoxDriver() = default;

void LivoxDriver::attach(net::io_context& io) {
  io_ = std::make_unique<Io>(io, settings_, sink_, mutex_, stats_);
  io_->start();
}

void LivoxDriver::detach() { io_.reset(); }

LivoxStats LivoxDriver::stats() const {
  std::lock_guard lock(mutex_);
  return stats_;
}

std::uint16_t LivoxDriver::cmdPort() const { return io_ ? io_->cmd.local_endpoint().port() : 0; }
std::uint16_t LivoxDriver::dataPort() const { return io_ ? io_->data.local_endpoint().port() : 0; }
std::uint16_t LivoxDriver::discoveryPort() const {
  return io_ && io_->discovery ? io_->discovery->local_endpoint().port() : 0;
}

}  // namespace craneassist::lidar
