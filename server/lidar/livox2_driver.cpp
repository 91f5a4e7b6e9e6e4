#include "server/lidar/livox2_driver.hpp"

#include <array>
#include <cstdio>
#include <limits>
#include <optional>
#include <system_error>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/udp.hpp>
#include <boost/asio/steady_timer.hpp>

#include "server/clock.hpp"
#include "server/lidar/frame_assembler.hpp"
#include "server/lidar/livox2_protocol.hpp"
#include "server/lidar/udp_link.hpp"

namespace craneassist::lidar {

namespace net = boost::asio;
using udp = net::ip::udp;
using server::serviceTime;
namespace l2 = livox2;

namespace {

std::array<std::uint8_t, 4> octets(const std::string& ip) { return net::ip::make_address_v4(ip).to_bytes(); }
}  // namespace

struct Livox2Driver::Io {
  Io(net::io_context& io, const Livox2Settings& s, FrameSink& sink, std::mutex& m, LivoxStats& st)
      : settings(s), sink(sink), mutex(m), stats(st), cmd(io), push(io), point(io), imu(io), timer(io),
        assembler(s.name, s.frame_period_s, s.point_interval_s) {
    const auto bind = [](udp::socket& sock, const char* what, std::uint16_t port) {
      sock.open(udp::v4());
      boost::system::error_code ec;
      sock.bind(udp::endpoint(udp::v4(), port), ec);
      if (ec) throw std::system_error(ec.value(), std::generic_category(), std::string("LiDAR ") + what + " port " + std::to_string(port));
    };
    bind(cmd, "command", s.cmd_port);
    bind(push, "push", s.push_port);
    bind(point, "point data", s.point_port);
    bind(imu, "IMU", s.imu_port);
    rcvbuf = enlargeReceiveBuffer(point.native_handle(), udp_link::kDataBufferBytes);
    if (s.detection_port != 0 || s.device_ip.empty()) {
      detection.emplace(io);
      detection->open(udp::v4());
      detection->set_option(net::socket_base::reuse_address(true));  // several drivers, one detection port
      detection->set_option(net::socket_base::broadcast(true));
      boost::system::error_code ec;
      detection->bind(udp::endpoint(udp::v4(), s.detection_port), ec);
      if (ec) throw std::system_error(ec.value(), std::generic_category(), "LiDAR detection port " + std::to_string(s.detection_port));
    }
    const std::string target = s.device_ip.empty() ? s.detection_target : s.device_ip;
    detection_to = udp::endpoint(net::ip::make_address_v4(target), s.device_detection_port);
  }

  const Livox2Settings& settings;
  FrameSink& sink;
  std::mutex& mutex;
  LivoxStats& stats;
  udp::socket cmd, push, point, imu;
  std::optional<udp::socket> detection;  // also where detection ACKs come back
  net::steady_timer timer;
  FrameAssembler assembler;
  std::array<std::uint8_t, udp_link::kDatagramMax> cmd_buf{}, push_buf{}, point_buf{}, imu_buf{}, det_buf{};
  udp::endpoint cmd_from, push_from, point_from, imu_from, det_from, detection_to;
  std::optional<udp::endpoint> device;  // its command endpoint
  std::string serial;
  int rcvbuf = 0;
  std::uint32_t seq = 0;

  double last_detection = -1e9;
  double sent_at = -1e9;            // the pending command's time
  std::uint32_t pending_seq = 0;    // 0: nothing pending
  double last_query = -1e9, last_heard = -1e9;

  void start() {
    {
      std::lock_guard lock(mutex);
      stats.receive_buffer_bytes = rcvbuf;
    }
    readControl(cmd, cmd_buf, cmd_from);
    readControl(push, push_buf, push_from);
    if (detection) readControl(*detection, det_buf, det_from);
    readData(point, point_buf, point_from);
    readData(imu, imu_buf, imu_from);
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
  void drop(std::uint64_t LivoxStats::*counter, std::string why) {
    std::lock_guard lock(mutex);
    ++(stats.*counter);
    stats.last_drop = std::move(why);
  }

  std::uint32_t send(udp::socket& from, const udp::endpoint& to, l2::Command c, std::vector<std::uint8_t> data = {}) {
    l2::ControlFrame f;
    f.seq = ++seq;
    f.cmd_id = static_cast<std::uint16_t>(c);
    f.data = std::move(data);
    boost::system::error_code ec;
    from.send_to(net::buffer(l2::encode(f)), to, 0, ec);
    return f.seq;
  }

  // Our address and ports, and spherical points.
  void configure() {
    setState(LinkState::kHandshaking);
    const std::array<std::uint8_t, 4> host = octets(settings.host_ip);
    const std::vector<l2::KeyValue> keys = {
        l2::keyHost(l2::Key::kPushHost, {host, push.local_endpoint().port(), l2::kPushPort}),
        l2::keyHost(l2::Key::kPointHost, {host, point.local_endpoint().port(), l2::kPointPort}),
        l2::keyHost(l2::Key::kImuHost, {host, imu.local_endpoint().port(), l2::kImuPort}),
        l2::keyByte(l2::Key::kPointDataType, static_cast<std::uint8_t>(l2::PointDataType::kSpherical)),
    };
    pending_seq = send(cmd, *device, l2::Command::kConfigure, l2::encodeKeyValues(keys));
    sent_at = serviceTime();
  }

  void startSampling() {
    setState(LinkState::kConnected);
    const std::vector<l2::KeyValue> keys = {l2::keyByte(l2::Key::kWorkMode, static_cast<std::uint8_t>(l2::WorkState::kSampling))};
    pending_seq = send(cmd, *device, l2::Command::kConfigure, l2::encodeKeyValues(keys));
    sent_at = serviceTime();
  }

  void lose(double now) {
    {
      std::lock_guard lock(mutex);
      stats.state = LinkState::kSearching;
      ++stats.connections_lost;
      char why[96];
      std::snprintf(why, sizeof why, "nothing from the device for %.1f s", now - last_heard);
      stats.last_drop = why;
    }
    if (settings.device_ip.empty()) device.reset();
    pending_seq = 0;
    assembler.reset();
  }

  void tick() {
    const double now = serviceTime();
    const LinkState s = state();
    if (s == LinkState::kSearching && now - last_detection >= settings.detection_s) {
      // From the detection socket where there is one (its port is where ACKs come back).
      send(detection ? *detection : cmd, detection_to, l2::Command::kDetection);
      last_detection = now;
    }
    if ((s == LinkState::kHandshaking || s == LinkState::kConnected) && now - sent_at > settings.command_timeout_s) {
      if (s == LinkState::kHandshaking) configure();
      else startSampling();
    }
    if (s == LinkState::kSampling && now - last_query >= settings.keepalive_s) {
      const std::array<l2::Key, 1> keys = {l2::Key::kWorkState};
      send(cmd, *device, l2::Command::kQuery, l2::encodeQuery(keys));
      last_query = now;
    }
    if (s != LinkState::kSearching && now - last_heard > settings.lost_after_s) lose(now);
    timer.expires_after(std::chrono::duration_cast<net::steady_timer::duration>(std::chrono::duration<double>(udp_link::kDriverTick)));
    timer.async_wait([this](const boost::system::error_code& ec) {
      if (!ec) tick();
    });
  }

  void readControl(udp::socket& sock, std::array<std::uint8_t, udp_link::kDatagramMax>& buf, udp::endpoint& from) {
    sock.async_receive_from(net::buffer(buf), from, [this, &sock, &buf, &from](const boost::system::error_code& ec, std::size_t n) {
      if (ec == net::error::operation_aborted) return;
      if (!ec) onControl(std::span(buf.data(), n), from);
      readControl(sock, buf, from);
    });
  }

  void readData(udp::socket& sock, std::array<std::uint8_t, udp_link::kDatagramMax>& buf, udp::endpoint& from) {
    sock.async_receive_from(net::buffer(buf), from, [this, &sock, &buf, &from](const boost::system::error_code& ec, std::size_t n) {
      if (ec == net::error::operation_aborted) return;
      if (!ec) onData(std::span(buf.data(), n), from);
      readData(sock, buf, from);
    });
  }

  void workState(std::span<const l2::KeyValue> values) {
    const l2::KeyValue* w = l2::find(values, l2::Key::kWorkState);
    if (!w || w->value.size() != 1) return;
    const auto ws = static_cast<l2::WorkState>(w->value[0]);
    {
      std::lock_guard lock(mutex);
      stats.device_status = ws == l2::WorkState::kSampling ? "" : std::string("work state ") + l2::toString(ws);
    }
    // Idle or ready while we think it samples: it rebooted and forgot us.
    if (state() == LinkState::kSampling && (ws == l2::WorkState::kIdle || ws == l2::WorkState::kReady)) configure();
  }

  void onControl(std::span<const std::uint8_t> bytes, const udp::endpoint& from) {
    const l2::ControlParse p = l2::parseControl(bytes);
    if (!p.frame) return drop(&LivoxStats::control_corrupt, "control frame from " + from.address().to_string() + ": " + p.error);
    const l2::ControlFrame& f = *p.frame;
    if (f.sender != l2::Sender::kLidar) return;  // our own detection, echoed by a broadcast
    if (f.command() == l2::Command::kDetection) {
      if (f.type != l2::CommandType::kAck) return;
      const auto d = l2::decodeDetection(f.data);
      if (!d) return drop(&LivoxStats::control_corrupt, "detection answer of " + std::to_string(f.data.size()) + " bytes");
      const auto ip = net::ip::address_v4(d->ip);
      // A device answers from the address it names; an answer that names another is not
      // taken (it would send our commands, and take our points, from elsewhere).
      if (from.address() != net::ip::address(ip)) {
        return drop(&LivoxStats::foreign, "detection answer from " + from.address().to_string() + " naming " + ip.to_string());
      }
      const bool ours = !settings.serial.empty()      ? d->serial == settings.serial
                        : !settings.device_ip.empty() ? ip.to_string() == settings.device_ip
                                                      : !device || ip == device->address();
      if (!ours || d->ret_code != 0 || state() != LinkState::kSearching) return;
      device = udp::endpoint(ip, d->cmd_port);
      serial = d->serial;
      {
        std::lock_guard lock(mutex);
        stats.device = ip.to_string() + " (" + d->serial + ")";
        ++stats.handshakes;
      }
      last_heard = serviceTime();
      configure();
      return;
    }
    if (!device || from.address() != device->address()) return drop(&LivoxStats::foreign, "control frame from " + from.address().to_string());
    last_heard = serviceTime();
    if (f.command() == l2::Command::kPush && f.type == l2::CommandType::kCommand) {
      if (const auto values = l2::decodeKeyValues(f.data)) workState(*values);
      return;
    }
    if (f.type != l2::CommandType::kAck) return;
    if (f.command() == l2::Command::kQuery) {
      if (const auto a = l2::decodeQueryAck(f.data); a && a->ret_code == 0) workState(a->values);
      return;
    }
    if (f.command() != l2::Command::kConfigure || f.seq != pending_seq) return;
    const auto a = l2::decodeConfigureAck(f.data);
    if (!a) return drop(&LivoxStats::control_corrupt, "configure answer of " + std::to_string(f.data.size()) + " bytes");
    const LinkState s = state();
    if (a->ret_code != 0 || a->error_key != 0) {
      char why[96];
      std::snprintf(why, sizeof why, "the device refused key 0x%04x (return code %u)", a->error_key, a->ret_code);
      {
        std::lock_guard lock(mutex);
        stats.last_drop = why;
      }
      // A refused data type leaves the device's own; anything else is asked again at the
      // next timeout.
      if (!(s == LinkState::kHandshaking && a->error_key == static_cast<std::uint16_t>(l2::Key::kPointDataType))) return;
    }
    pending_seq = 0;
    if (s == LinkState::kHandshaking) {
      startSampling();
    } else if (s == LinkState::kConnected) {
      setState(LinkState::kSampling);
      last_query = serviceTime();
    }
  }

  void onData(std::span<const std::uint8_t> bytes, const udp::endpoint& from) {
    const double arrived = serviceTime();
    if (!device || from.address() != device->address()) return drop(&LivoxStats::foreign, "data from " + from.address().to_string());
    const l2::PacketParse p = l2::parsePointPacket(bytes);
    if (!p.packet) {
      const bool unknown = p.error.rfind("data type", 0) == 0;
      return drop(unknown ? &LivoxStats::unknown_type : &LivoxStats::corrupt, p.error);
    }
    last_heard = arrived;
    const l2::PointPacket& pkt = *p.packet;
    if (pkt.header.data_type == l2::PointDataType::kImu) {
      std::lock_guard lock(mutex);
      ++stats.imu_packets;
      return;
    }
    const double t = static_cast<double>(pkt.header.timestamp_ns) * 1e-9;
    const double spacing = pkt.points.size() > 1 ? pkt.header.time_interval_s / static_cast<double>(pkt.points.size() - 1) : 0.0;
    const FrameAssembler::Added added = assembler.add(t, spacing, pkt.points, arrived, 0, sink);
    if (added.reordered) return drop(&LivoxStats::reordered, "packet before the previous one");
    std::lock_guard lock(mutex);
    added.countInto(stats, bytes.size(), arrived);
  }
};

Livox2Driver::Livox2Driver(Livox2Settings settings, FrameSink sink) : settings_(std::move(settings)), sink_(std::move(sink)) {}

Livox2Driver::~Livox2Driver() = default;

void Livox2Driver::attach(net::io_context& io) {
  io_ = std::make_unique<Io>(io, settings_, sink_, mutex_, stats_);
  io_->start();
}

void Livox2Driver::detach() { io_.reset(); }

LivoxStats Livox2Driver::stats() const {
  std::lock_guard lock(mutex_);
  return stats_;
}

std::uint16_t Livox2Driver::detectionPort() const {
  return io_ && io_->detection ? io_->detection->local_endpoint().port() : 0;
}
std::uint16_t Livox2Driver::cmdPort() const { return io_ ? io_->cmd.local_endpoint().port() : 0; }
std::uint16_t Livox2Driver::pointPort() const { return io_ ? io_->point.local_endpoint().port() : 0; }

}  // namespace craneassist::lidar
