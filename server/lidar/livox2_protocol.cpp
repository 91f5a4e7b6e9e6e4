#include "server/lidar/livox2_protocol.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdio>
#include <numbers>

#include "server/lidar/little_endian.hpp"
#include "server/lidar/point_coding.hpp"

namespace craneassist::lidar::livox2 {

namespace {

constexpr std::uint8_t kSof = 0xAA;
constexpr std::uint8_t kControlVersion = 0;
constexpr std::size_t kCrc16Span = 18;  // the header before its crc16
constexpr std::size_t kDetectionBytes = 24;
constexpr double kGravity = 9.80665;    // the IMU's acceleration comes in g

using livox::detail::f32;
using livox::detail::le;
using livox::detail::put;

std::uint64_t le64(std::span<const std::uint8_t> b, std::size_t at) {
  return std::uint64_t{le(b, at, 4)} | (std::uint64_t{le(b, at + 4, 4)} << 32);
}

std::string hex(unsigned v, int digits) {
  char text[16];
  std::snprintf(text, sizeof text, "0x%0*x", digits, v);
  return text;
}

// The reflected IEEE table, for the point packets' CRC (2000 packets a second per sensor).
constexpr std::array<std::uint32_t, 256> makeCrc32Table() {
  std::array<std::uint32_t, 256> t{};
  for (std::uint32_t i = 0; i < 256; ++i) {
    std::uint32_t c = i;
    for (int k = 0; k < 8; ++k) c = (c & 1u) ? (c >> 1) ^ 0xEDB88320u : c >> 1;
    t[i] = c;
  }
  return t;
}
constexpr std::array<std::uint32_t, 256> kCrc32Table = makeCrc32Table();

}  // namespace

std::uint16_t crc16(std::span<const std::uint8_t> bytes) {
  std::uint16_t crc = 0xFFFF;
  for (std::uint8_t b : bytes) {
    crc ^= static_cast<std::uint16_t>(b << 8);
    for (int k = 0; k < 8; ++k) crc = (crc & 0x8000u) ? static_cast<std::uint16_t>((crc << 1) ^ 0x1021u) : static_cast<std::uint16_t>(crc << 1);
  }
  return crc;
}

std::uint32_t crc32(std::span<const std::uint8_t> bytes) {
  std::uint32_t crc = 0xFFFFFFFFu;
  for (std::uint8_t b : bytes) crc = kCrc32Table[(crc ^ b) & 0xFFu] ^ (crc >> 8);
  return crc ^ 0xFFFFFFFFu;
}

const char* toString(Command c) {
  switch (c) {
    case Command::kDetection: return "detection";
    case Command::kConfigure: return "configure";
    case Command::kQuery: return "query";
    case Command::kPush: return "push";
    case Command::kReboot: return "reboot";
  }
  static thread_local char text[24];
  std::snprintf(text, sizeof text, "command 0x%04x", static_cast<unsigned>(c));
  return text;
}

const char* toString(WorkState s) {
  switch (s) {
    case WorkState::kSampling: return "sampling";
    case WorkState::kIdle: return "idle";
    case WorkState::kError: return "error";
    case WorkState::kSelfCheck: return "self-check";
    case WorkState::kMotorStartup: return "motor starting";
    case WorkState::kUpgrade: return "upgrading";
    case WorkState::kReady: return "ready";
  }
  static thread_local char text[16];
  std::snprintf(text, sizeof text, "state 0x%02x", static_cast<unsigned>(s));
  return text;
}

// ---- control frames ---------------------------------------------------------------------

std::vector<std::uint8_t> encode(const ControlFrame& f) {
  std::vector<std::uint8_t> out;
  out.reserve(kControlHeaderBytes + f.data.size());
  out.push_back(kSof);
  out.push_back(kControlVersion);
  put(out, kControlHeaderBytes + f.data.size(), 2);
  put(out, f.seq, 4);
  put(out, f.cmd_id, 2);
  out.push_back(static_cast<std::uint8_t>(f.type));
  out.push_back(static_cast<std::uint8_t>(f.sender));
  out.insert(out.end(), 6, 0);
  put(out, crc16(std::span(out.data(), kCrc16Span)), 2);
  put(out, f.data.empty() ? 0u : crc32(f.data), 4);
  out.insert(out.end(), f.data.begin(), f.data.end());
  return out;
}

ControlParse parseControl(std::span<const std::uint8_t> b) {
  ControlParse r;
  if (b.size() < kControlHeaderBytes) {
    r.error = "truncated: " + std::to_string(b.size()) + " bytes";
    return r;
  }
  if (b[0] != kSof) {
    r.error = "start of frame " + hex(b[0], 2);
    return r;
  }
  if (b[1] != kControlVersion) {
    r.error = "version " + std::to_string(b[1]);
    return r;
  }
  const std::size_t length = le(b, 2, 2);
  if (length != b.size() || length > kControlMaxBytes) {
    r.error = "length " + std::to_string(length) + " in a datagram of " + std::to_string(b.size()) + " bytes";
    return r;
  }
  if (const std::uint16_t want = crc16(b.first(kCrc16Span)); want != le(b, 18, 2)) {
    r.error = "crc16 " + hex(le(b, 18, 2), 4) + ", computed " + hex(want, 4);
    return r;
  }
  const std::span<const std::uint8_t> data = b.subspan(kControlHeaderBytes);
  if (const std::uint32_t want = data.empty() ? 0u : crc32(data); want != le(b, 20, 4)) {
    r.error = "crc32 " + hex(le(b, 20, 4), 8) + ", computed " + hex(want, 8);
    return r;
  }
  if (b[10] > 1 || b[11] > 1) {
    r.error = "command type " + std::to_string(b[10]) + ", sender " + std::to_string(b[11]);
    return r;
  }
  ControlFrame f;
  f.seq = le(b, 4, 4);
  f.cmd_id = static_cast<std::uint16_t>(le(b, 8, 2));
  f.type = static_cast<CommandType>(b[10]);
  f.sender = static_cast<Sender>(b[11]);
  f.data.assign(data.begin(), data.end());
  r.frame = std::move(f);
  return r;
}

// ---- payloads ---------------------------------------------------------------------------

std::vector<std::uint8_t> encode(const Detection& d) {
  std::vector<std::uint8_t> out;
  out.push_back(d.ret_code);
  out.push_back(d.device_type);
  for (std::size_t i = 0; i < 16; ++i) out.push_back(i < d.serial.size() ? static_cast<std::uint8_t>(d.serial[i]) : 0);
  out.insert(out.end(), d.ip.begin(), d.ip.end());
  put(out, d.cmd_port, 2);
  return out;
}

std::optional<Detection> decodeDetection(std::span<const std::uint8_t> b) {
  if (b.size() != kDetectionBytes) return std::nullopt;
  Detection d;
  d.ret_code = b[0];
  d.device_type = b[1];
  for (std::size_t i = 2; i < 18 && b[i] != 0; ++i) {
    if (b[i] < 0x20 || b[i] > 0x7E) return std::nullopt;  // a serial number is printable ASCII
    d.serial.push_back(static_cast<char>(b[i]));
  }
  std::copy(b.begin() + 18, b.begin() + 22, d.ip.begin());
  d.cmd_port = static_cast<std::uint16_t>(le(b, 22, 2));
  return d;
}

KeyValue keyByte(Key key, std::uint8_t value) { return {static_cast<std::uint16_t>(key), {value}}; }

KeyValue keyHost(Key key, const HostAddress& a) {
  KeyValue kv{static_cast<std::uint16_t>(key), {}};
  kv.value.assign(a.ip.begin(), a.ip.end());
  put(kv.value, a.host_port, 2);
  put(kv.value, a.device_port, 2);
  return kv;
}

std::optional<HostAddress> decodeHostAddress(std::span<const std::uint8_t> v) {
  if (v.size() != 8) return std::nullopt;
  HostAddress a;
  std::copy(v.begin(), v.begin() + 4, a.ip.begin());
  a.host_port = static_cast<std::uint16_t>(le(v, 4, 2));
  a.device_port = static_cast<std::uint16_t>(le(v, 6, 2));
  return a;
}

namespace {

void putList(std::vector<std::uint8_t>& out, std::span<const KeyValue> list) {
  for (const KeyValue& kv : list) {
    put(out, kv.key, 2);
    put(out, kv.value.size(), 2);
    out.insert(out.end(), kv.value.begin(), kv.value.end());
  }
}

// `count` entries from `at`, exactly to the end.
std::optional<std::vector<KeyValue>> readList(std::span<const std::uint8_t> b, std::size_t at, std::size_t count) {
  std::vector<KeyValue> out;
  for (std::size_t k = 0; k < count; ++k) {
    if (at + 4 > b.size()) return std::nullopt;
    KeyValue kv;
    kv.key = static_cast<std::uint16_t>(le(b, at, 2));
    const std::size_t n = le(b, at + 2, 2);
    at += 4;
    if (at + n > b.size()) return std::nullopt;
    kv.value.assign(b.begin() + static_cast<std::ptrdiff_t>(at), b.begin() + static_cast<std::ptrdiff_t>(at + n));
    at += n;
    out.push_back(std::move(kv));
  }
  if (at != b.size()) return std::nullopt;
  return out;
}

}  // namespace

std::vector<std::uint8_t> encodeKeyValues(std::span<const KeyValue> list) {
  std::vector<std::uint8_t> out;
  put(out, list.size(), 2);
  put(out, 0, 2);
  putList(out, list);
  return out;
}

std::optional<std::vector<KeyValue>> decodeKeyValues(std::span<const std::uint8_t> b) {
  if (b.size() < 4) return std::nullopt;
  return readList(b, 4, le(b, 0, 2));
}

std::vector<std::uint8_t> encode(const ConfigureAck& a) {
  std::vector<std::uint8_t> out{a.ret_code};
  put(out, a.error_key, 2);
  return out;
}

std::optional<ConfigureAck> decodeConfigureAck(std::span<const std::uint8_t> b) {
  if (b.size() != 3) return std::nullopt;
  return ConfigureAck{b[0], static_cast<std::uint16_t>(le(b, 1, 2))};
}

std::vector<std::uint8_t> encodeQuery(std::span<const Key> keys) {
  std::vector<std::uint8_t> out;
  put(out, keys.size(), 2);
  put(out, 0, 2);
  for (Key k : keys) put(out, static_cast<std::uint16_t>(k), 2);
  return out;
}

std::optional<std::vector<std::uint16_t>> decodeQuery(std::span<const std::uint8_t> b) {
  if (b.size() < 4) return std::nullopt;
  const std::size_t n = le(b, 0, 2);
  if (b.size() != 4 + 2 * n) return std::nullopt;
  std::vector<std::uint16_t> keys;
  for (std::size_t k = 0; k < n; ++k) keys.push_back(static_cast<std::uint16_t>(le(b, 4 + 2 * k, 2)));
  return keys;
}

std::vector<std::uint8_t> encode(const QueryAck& a) {
  std::vector<std::uint8_t> out{a.ret_code};
  put(out, a.values.size(), 2);
  putList(out, a.values);
  return out;
}

std::optional<QueryAck> decodeQueryAck(std::span<const std::uint8_t> b) {
  if (b.size() < 3) return std::nullopt;
  auto list = readList(b, 3, le(b, 1, 2));
  if (!list) return std::nullopt;
  return QueryAck{b[0], std::move(*list)};
}

const KeyValue* find(std::span<const KeyValue> list, Key key) {
  for (const KeyValue& kv : list) {
    if (kv.key == static_cast<std::uint16_t>(key)) return &kv;
  }
  return nullptr;
}

// ---- point packets ----------------------------------------------------------------------

std::size_t recordBytes(PointDataType t) {
  switch (t) {
    case PointDataType::kImu: return 24;
    case PointDataType::kCartesianHigh: return 14;
    case PointDataType::kCartesianLow: return 8;
    case PointDataType::kSpherical: return 10;
  }
  return 0;
}

std::vector<std::uint8_t> encode(const PacketHeader& h, std::span<const livox::Point> points,
                                 const std::array<float, 3>& gyro, const std::array<float, 3>& accel) {
  const bool imu = h.data_type == PointDataType::kImu;
  const std::size_t n = imu ? 1 : points.size();
  std::vector<std::uint8_t> out;
  out.reserve(kPacketHeaderBytes + n * recordBytes(h.data_type));
  out.push_back(h.version);
  put(out, kPacketHeaderBytes + n * recordBytes(h.data_type), 2);
  put(out, static_cast<std::uint16_t>(std::clamp(std::lround(h.time_interval_s * 1e7), 0L, 65535L)), 2);
  put(out, n, 2);
  put(out, h.udp_count, 2);
  out.push_back(h.frame_count);
  out.push_back(static_cast<std::uint8_t>(h.data_type));
  out.push_back(static_cast<std::uint8_t>(h.time_type));
  out.insert(out.end(), 12, 0);
  put(out, 0, 4);  // crc32, below
  put(out, h.timestamp_ns, 8);
  if (imu) {
    for (float g : gyro) put(out, std::bit_cast<std::uint32_t>(g), 4);
    for (float a : accel) put(out, std::bit_cast<std::uint32_t>(static_cast<float>(a / kGravity)), 4);
  } else {
    for (const livox::Point& p : points) {
      const livox::Return& r = p.returns[0];
      switch (h.data_type) {
        case PointDataType::kCartesianHigh: livox::detail::putCartesian(out, r, true); break;
        case PointDataType::kCartesianLow: {
          const auto cm = [&](float v) {
            return r.no_return ? 0u : static_cast<std::uint32_t>(static_cast<std::int16_t>(std::clamp(std::lround(v * 100.0), -32768L, 32767L)));
          };
          put(out, cm(r.x), 2);
          put(out, cm(r.y), 2);
          put(out, cm(r.z), 2);
          out.push_back(r.reflectivity);
          out.push_back(r.tag);
          break;
        }
        case PointDataType::kSpherical: {
          put(out, livox::detail::depthMm(r), 4);
          const auto [theta, phi] = livox::detail::angles(r);
          put(out, theta, 2);
          put(out, phi, 2);
          out.push_back(r.reflectivity);
          out.push_back(r.tag);
          break;
        }
        case PointDataType::kImu: break;
      }
    }
  }
  const std::uint32_t crc = crc32(std::span(out).subspan(28));
  for (int i = 0; i < 4; ++i) out[24 + i] = static_cast<std::uint8_t>(crc >> (8 * i));
  return out;
}

PacketParse parsePointPacket(std::span<const std::uint8_t> b) {
  PacketParse r;
  if (b.size() < kPacketHeaderBytes) {
    r.error = "truncated: " + std::to_string(b.size()) + " bytes";
    return r;
  }
  if (b[0] != 0) {
    r.error = "version " + std::to_string(b[0]);
    return r;
  }
  const std::size_t length = le(b, 1, 2);
  if (length != b.size()) {
    r.error = "length " + std::to_string(length) + " in a datagram of " + std::to_string(b.size()) + " bytes";
    return r;
  }
  const std::uint8_t type = b[10];
  if (type > 3) {
    r.error = "data type " + std::to_string(type);
    return r;
  }
  PointPacket p;
  PacketHeader& h = p.header;
  h.version = b[0];
  h.time_interval_s = le(b, 3, 2) * 1e-7;
  const std::size_t dots = le(b, 5, 2);
  h.udp_count = static_cast<std::uint16_t>(le(b, 7, 2));
  h.frame_count = b[9];
  h.data_type = static_cast<PointDataType>(type);
  if (b[11] > 2) {
    r.error = "time type " + std::to_string(b[11]);
    return r;
  }
  h.time_type = static_cast<TimeType>(b[11]);
  const std::size_t record = recordBytes(h.data_type);
  if (b.size() != kPacketHeaderBytes + dots * record) {
    r.error = std::to_string(b.size()) + " bytes is not 36 + " + std::to_string(dots) + " x " + std::to_string(record);
    return r;
  }
  if (dots > kPointsPerPacket) {
    r.error = std::to_string(dots) + " points in one packet";
    return r;
  }
  if (const std::uint32_t want = crc32(b.subspan(28)); want != le(b, 24, 4)) {
    r.error = "crc32 " + hex(le(b, 24, 4), 8) + ", computed " + hex(want, 8);
    return r;
  }
  h.timestamp_ns = le64(b, 28);
  const std::span<const std::uint8_t> d = b.subspan(kPacketHeaderBytes);
  if (h.data_type == PointDataType::kImu) {
    if (dots != 1) {
      r.error = std::to_string(dots) + " IMU records in one packet";
      return r;
    }
    for (int i = 0; i < 3; ++i) {
      p.gyro[i] = f32(d, 4 * i);
      p.accel[i] = static_cast<float>(f32(d, 12 + 4 * i) * kGravity);
    }
    r.packet = std::move(p);
    return r;
  }
  p.points.resize(dots);
  for (std::size_t i = 0; i < dots; ++i) {
    const std::size_t at = i * record;
    livox::Return& ret = p.points[i].returns[0];
    switch (h.data_type) {
      case PointDataType::kCartesianHigh: ret = livox::detail::cartesian(d, at, true); break;
      case PointDataType::kCartesianLow: {
        const auto cm = [&](std::size_t k) { return static_cast<std::int16_t>(le(d, at + k, 2)) * 0.01; };
        ret.x = static_cast<float>(cm(0));
        ret.y = static_cast<float>(cm(2));
        ret.z = static_cast<float>(cm(4));
        ret.reflectivity = d[at + 6];
        ret.tag = d[at + 7];
        ret.no_return = ret.x == 0 && ret.y == 0 && ret.z == 0;
        break;
      }
      case PointDataType::kSpherical: {
        const double theta = le(d, at + 4, 2) * livox::detail::kCentidegree;
        const double phi = le(d, at + 6, 2) * livox::detail::kCentidegree;
        if (theta > std::numbers::pi + 1e-9 || phi >= 2 * std::numbers::pi + 1e-9) {
          r.error = "point " + std::to_string(i) + ": angles out of range";
          return r;
        }
        ret = livox::detail::spherical(theta, phi, le(d, at, 4), d[at + 8], d[at + 9]);
        break;
      }
      case PointDataType::kImu: break;
    }
  }
  r.packet = std::move(p);
  return r;
}

}  // namespace craneassist::lidar::livox2
