#include "server/lidar/livox2_device_sim.hpp"

#include <chrono>
#include <optional>
#include <system_error>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/udp.hpp>
#include <boost/asio/steady_timer.hpp>

#include "server/lidar/livox2_protocol.hpp"
#include "server/lidar/udp_link.hpp"

namespace craneassist::lidar {

namespace net = boost::asio;
using udp = net::ip::udp;
using Clock = std::chrono::steady_clock;
namespace l2 = livox2;

namespace {
constexpr std::uint8_t kNotSupported = 0x20;
}  // namespace

struct Livox2DeviceSim::Io {
  Io(net::io_context& io, Livox2DeviceSim& owner)
      : owner(owner), s(owner.settings_), detection(io), cmd(io), push(io), point(io), imu(io), timer(io),
        epoch(Clock::now()) {
    const auto bind = [&](udp::socket& sock, std::uint16_t port) {
      boost::system::error_code ec;
      sock.open(udp::v4());
      sock.bind(udp::endpoint(net::ip::make_address_v4(s.address), port), ec);
      if (ec) throw std::system_error(ec.value(), std::generic_category(), "LiDAR simulator " + s.address + ":" + std::to_string(port));
    };
    bind(detection, l2::kDetectionPort);
    bind(cmd, l2::kCommandPort);
    bind(push, l2::kPushPort);
    bind(point, l2::kPointPort);
    bind(imu, l2::kImuPort);
  }

  Livox2DeviceSim& owner;
  const Device2SimSettings& s;
  udp::socket detection, cmd, push, point, imu;
  net::steady_timer timer;
  Clock::time_point epoch;
  std::array<std::uint8_t, 1500> det_buf{}, cmd_buf{};
  udp::endpoint det_from, cmd_from;
  // The device's state.
  std::optional<udp::endpoint> push_to, point_to, imu_to;
  l2::PointDataType data_type = l2::PointDataType::kCartesianHigh;  // the factory default
  l2::WorkState work = l2::WorkState::kIdle;
  bool imu_on = true, was_silent = false;
  double next_firing = 0, next_imu = 0, last_push = -1e9;
  std::uint64_t packet_index = 0;
  std::uint16_t udp_count = 0;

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
    read(detection, det_buf, det_from);
    read(cmd, cmd_buf, cmd_from);
    tick();
  }

  void read(udp::socket& sock, std::array<std::uint8_t, 1500>& buf, udp::endpoint& from) {
    sock.async_receive_from(net::buffer(buf), from, [this, &sock, &buf, &from](const boost::system::error_code& ec, std::size_t n) {
      if (ec == net::error::operation_aborted) return;
      if (!ec && !silent()) onCommand(sock, std::span(buf.data(), n), from);
      read(sock, buf, from);
    });
  }

  void reply(udp::socket& sock, const l2::ControlFrame& request, std::vector<std::uint8_t> data, const udp::endpoint& to) {
    l2::ControlFrame a;
    a.seq = request.seq;
    a.cmd_id = request.cmd_id;
    a.type = l2::CommandType::kAck;
    a.sender = l2::Sender::kLidar;
    a.data = std::move(data);
    boost::system::error_code ec;
    sock.send_to(net::buffer(l2::encode(a)), to, 0, ec);
  }

  void reboot() {
    push_to.reset();
    point_to.reset();
    imu_to.reset();
    data_type = l2::PointDataType::kCartesianHigh;
    work = l2::WorkState::kIdle;
    imu_on = true;
    publish();
  }

  void publish() {
    update([&](DeviceSimStats& st) {
      st.handshaken = point_to.has_value();
      st.sampling = work == l2::WorkState::kSampling && point_to.has_value();
    });
  }

  std::optional<udp::endpoint> destination(const l2::KeyValue& kv) {
    const auto a = l2::decodeHostAddress(kv.value);
    if (!a) return std::nullopt;
    return udp::endpoint(net::ip::address_v4(a->ip), a->host_port);
  }

  // One key of a configure command; false: refused.
  bool apply(const l2::KeyValue& kv) {
    switch (static_cast<l2::Key>(kv.key)) {
      case l2::Key::kPushHost: return (push_to = destination(kv)).has_value();
      case l2::Key::kPointHost: return (point_to = destination(kv)).has_value();
      case l2::Key::kImuHost: return (imu_to = destination(kv)).has_value();
      case l2::Key::kPointDataType:
        if (kv.value.size() != 1 || kv.value[0] < 1 || kv.value[0] > 3) return false;
        data_type = static_cast<l2::PointDataType>(kv.value[0]);
        return true;
      case l2::Key::kWorkMode:
        if (kv.value.size() != 1 || (kv.value[0] != 1 && kv.value[0] != 2 && kv.value[0] != 9)) return false;
        work = static_cast<l2::WorkState>(kv.value[0]);
        return true;
      case l2::Key::kImuEnable:
        if (kv.value.size() != 1) return false;
        imu_on = kv.value[0] != 0;
        return true;
      default: return false;
    }
  }

  void onCommand(udp::socket& sock, std::span<const std::uint8_t> bytes, const udp::endpoint& sender) {
    const l2::ControlParse p = l2::parseControl(bytes);
    if (!p.frame || p.frame->type != l2::CommandType::kCommand || p.frame->sender != l2::Sender::kHost) return;
    const l2::ControlFrame& f = *p.frame;
    update([](DeviceSimStats& st) { ++st.commands; });
    if (&sock == &detection) {
      if (f.command() != l2::Command::kDetection) return;  // the detection port takes nothing else
      l2::Detection d;
      d.serial = s.serial;
      d.ip = net::ip::make_address_v4(s.address).to_bytes();
      d.cmd_port = l2::kCommandPort;
      return reply(sock, f, l2::encode(d), sender);
    }
    switch (f.command()) {
      case l2::Command::kConfigure: {
        const auto list = l2::decodeKeyValues(f.data);
        l2::ConfigureAck a;
        if (!list) {
          a.ret_code = 0x23;  // bad length
        } else {
          for (const l2::KeyValue& kv : *list) {
            if (!apply(kv)) {
              a.ret_code = kNotSupported;
              a.error_key = kv.key;
              break;
            }
          }
        }
        publish();
        update([](DeviceSimStats& st) { ++st.handshakes; });
        return reply(sock, f, l2::encode(a), sender);
      }
      case l2::Command::kQuery: {
        const auto keys = l2::decodeQuery(f.data);
        l2::QueryAck a;
        if (!keys) a.ret_code = 0x23;
        for (std::uint16_t k : keys.value_or(std::vector<std::uint16_t>{})) {
          if (k == static_cast<std::uint16_t>(l2::Key::kWorkState)) a.values.push_back(l2::keyByte(l2::Key::kWorkState, static_cast<std::uint8_t>(work)));
          if (k == static_cast<std::uint16_t>(l2::Key::kFirmwareType)) a.values.push_back(l2::keyByte(l2::Key::kFirmwareType, 1));
          if (k == static_cast<std::uint16_t>(l2::Key::kSerial)) {
            l2::KeyValue kv{k, std::vector<std::uint8_t>(16, 0)};
            std::copy(s.serial.begin(), s.serial.begin() + static_cast<std::ptrdiff_t>(std::min<std::size_t>(16, s.serial.size())), kv.value.begin());
            a.values.push_back(std::move(kv));
          }
        }
        update([](DeviceSimStats& st) { ++st.heartbeats; });
        return reply(sock, f, l2::encode(a), sender);
      }
      case l2::Command::kReboot:
        reply(sock, f, {0}, sender);
        return reboot();
      default:
        return reply(sock, f, {kNotSupported}, sender);
    }
  }

  void tick() {
    const double t = now();
    const bool quiet = silent();
    if (quiet) {
      was_silent = true;
      next_firing = next_imu = t;  // powered off: nothing is measured meanwhile
    } else {
      if (was_silent) {
        was_silent = false;
        reboot();  // it comes back from a power cycle
      }
      if (push_to && t - last_push >= s.push_s) {
        const std::vector<l2::KeyValue> state = {l2::keyByte(l2::Key::kWorkState, static_cast<std::uint8_t>(work))};
        l2::ControlFrame f;
        f.cmd_id = static_cast<std::uint16_t>(l2::Command::kPush);
        f.sender = l2::Sender::kLidar;
        f.data = l2::encodeKeyValues(state);
        boost::system::error_code ec;
        push.send_to(net::buffer(l2::encode(f)), *push_to, 0, ec);
        last_push = t;
      }
      if (work == l2::WorkState::kSampling && point_to) sendDue(t);
      else next_firing = t;
      if (work == l2::WorkState::kSampling && imu_to && imu_on) sendImu(t);
      else next_imu = t;
    }
    timer.expires_after(udp_link::kDeviceSendTick);
    timer.async_wait([this](const boost::system::error_code& ec) {
      if (!ec) tick();
    });
  }

  void sendDue(double t) {
    const std::size_t per = l2::kPointsPerPacket;
    const double span = s.point_interval_s * static_cast<double>(per);
    int drop_every = 0;
    {
      std::lock_guard lock(owner.mutex_);
      drop_every = owner.drop_every_;
    }
    while (next_firing + span <= t) {
      const std::vector<livox::Point> points = owner.source_(next_firing, per);
      l2::PacketHeader h;
      h.data_type = data_type;
      h.timestamp_ns = static_cast<std::uint64_t>(std::llround(next_firing * 1e9));
      h.time_interval_s = s.point_interval_s * static_cast<double>(std::max<std::size_t>(points.size(), 1) - 1);
      h.udp_count = udp_count++;
      next_firing += span;
      if (points.empty()) continue;
      ++packet_index;
      if (drop_every > 0 && packet_index % static_cast<std::uint64_t>(drop_every) == 0) {
        update([](DeviceSimStats& st) { ++st.packets_dropped; });
        continue;
      }
      boost::system::error_code ec;
      point.send_to(net::buffer(l2::encode(h, points)), *point_to, 0, ec);
      update([](DeviceSimStats& st) { ++st.packets_sent; });
    }
  }

  void sendImu(double t) {
    while (next_imu + s.imu_period_s <= t) {
      l2::PacketHeader h;
      h.data_type = l2::PointDataType::kImu;
      h.timestamp_ns = static_cast<std::uint64_t>(std::llround(next_imu * 1e9));
      next_imu += s.imu_period_s;
      boost::system::error_code ec;
      imu.send_to(net::buffer(l2::encode(h, {}, {0, 0, 0}, {0, 0, 9.80665f})), *imu_to, 0, ec);
    }
  }
};

Livox2DeviceSim::Livox2DeviceSim(Device2SimSettings settings, FiringSource source)
    : settings_(std::move(settings)), source_(std::move(source)) {}

Livox2DeviceSim::~Livox2DeviceSim() = default;

void Livox2DeviceSim::attach(net::io_context& io) {
  io_ = std::make_unique<Io>(io, *this);
  io_->start();
}

void Livox2DeviceSim::detach() { io_.reset(); }

void Livox2DeviceSim::dropEvery(int n) {
  std::lock_guard lock(mutex_);
  drop_every_ = n;
}

void Livox2DeviceSim::setSilent(bool s) {
  std::lock_guard lock(mutex_);
  silent_ = s;
}

DeviceSimStats Livox2DeviceSim::stats() const {
  std::lock_guard lock(mutex_);
  return stats_;
}

}  // namespace craneassist::lidar
