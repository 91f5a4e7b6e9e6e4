// Point packets of the Livox SDK 1 protocol (livox_protocol.hpp): sizes per data type,
// time stamps, parsing and encoding.
#include <algorithm>
#include <bit>
#include <cmath>
#include <ctime>
#include <numbers>

#include "server/lidar/livox_protocol.hpp"
#include "server/lidar/little_endian.hpp"
#include "server/lidar/point_coding.hpp"

namespace craneassist::lidar::livox {

namespace {

constexpr double kGravity = 9.80665;  // the IMU's acceleration comes in g

using detail::f32;
using detail::le;
using detail::put;
using detail::angles;
using detail::cartesian;
using detail::depthMm;
using detail::kCentidegree;
using detail::putCartesian;
using detail::spherical;

}  // namespace

std::size_t pointBytes(DataType t) {
  switch (t) {
    case DataType::kCartesian: return 13;
    case DataType::kSpherical: return 9;
    case DataType::kExtendedCartesian: return 14;
    case DataType::kExtendedSpherical: return 10;
    case DataType::kDualCartesian: return 28;
    case DataType::kDualSpherical: return 16;
    case DataType::kImu: return 24;
    case DataType::kTripleCartesian: return 42;
    case DataType::kTripleSpherical: return 22;
  }
  return 0;
}

std::size_t pointsPerPacket(DataType t) {
  switch (t) {
    case DataType::kCartesian:
    case DataType::kSpherical: return 100;
    case DataType::kExtendedCartesian:
    case DataType::kExtendedSpherical: return 96;
    case DataType::kDualCartesian:
    case DataType::kDualSpherical: return 48;
    case DataType::kImu: return 1;
    case DataType::kTripleCartesian:
    case DataType::kTripleSpherical: return 30;
  }
  return 0;
}

int returnsPerPoint(DataType t) {
  switch (t) {
    case DataType::kDualCartesian:
    case DataType::kDualSpherical: return 2;
    case DataType::kTripleCartesian:
    case DataType::kTripleSpherical: return 3;
    default: return 1;
  }
}

std::optional<double> packetTime(const PacketHeader& h) {
  const std::span<const std::uint8_t> b(h.timestamp);
  switch (h.timestamp_type) {
    case TimestampType::kNone:
    case TimestampType::kPtp:
    case TimestampType::kPps: {
      const std::uint64_t ns = std::uint64_t{le(b, 0, 4)} | (std::uint64_t{le(b, 4, 4)} << 32);
      return static_cast<double>(ns) * 1e-9;
    }
    case TimestampType::kGps: {
      const int year = 2000 + b[0], month = b[1], day = b[2], hour = b[3];
      const std::uint32_t us = le(b, 4, 4);
      if (month < 1 || month > 12 || day < 1 || day > 31 || hour > 23 || us >= 3600u * 1000000u) return std::nullopt;
      std::tm t{};
      t.tm_year = year - 1900;
      t.tm_mon = month - 1;
      t.tm_mday = day;
      t.tm_hour = hour;
      return static_cast<double>(timegm(&t)) + us * 1e-6;
    }
  }
  return std::nullopt;
}

std::array<std::uint8_t, 8> nanosecondStamp(double seconds) {
  const auto ns = static_cast<std::uint64_t>(std::llround(std::max(0.0, seconds) * 1e9));
  std::array<std::uint8_t, 8> out{};
  for (int i = 0; i < 8; ++i) out[i] = static_cast<std::uint8_t>(ns >> (8 * i));
  return out;
}


PacketParse parsePointPacket(std::span<const std::uint8_t> d) {
  PacketParse r;
  if (d.size() < kPacketHeaderBytes) {
    r.error = "truncated: " + std::to_string(d.size()) + " bytes";
    return r;
  }
  if (d[0] != kPacketVersion) {
    r.error = "version " + std::to_string(d[0]);
    return r;
  }
  PointPacket p;
  PacketHeader& h = p.header;
  h.version = d[0];
  h.slot = d[1];
  h.lidar_id = d[2];
  h.status_code = le(d, 4, 4);
  h.timestamp_type = static_cast<TimestampType>(d[8]);
  h.data_type = static_cast<DataType>(d[9]);
  std::copy_n(d.begin() + 10, 8, h.timestamp.begin());
  if (d[8] == 2 || d[8] > 4) {
    r.error = "timestamp type " + std::to_string(d[8]);
    return r;
  }
  const std::size_t size = pointBytes(h.data_type);
  if (size == 0) {
    r.error = "data type " + std::to_string(d[9]);
    return r;
  }
  const std::size_t body = d.size() - kPacketHeaderBytes;
  if (body == 0 || body % size != 0 || body / size > pointsPerPacket(h.data_type)) {
    r.error = std::to_string(d.size()) + " bytes is not 18 + k x " + std::to_string(size) + " with 1 <= k <= " +
              std::to_string(pointsPerPacket(h.data_type)) + " (data type " + std::to_string(d[9]) + ")";
    return r;
  }
  const std::size_t n = body / size;
  if (h.data_type == DataType::kImu) {
    const std::size_t at = kPacketHeaderBytes;
    for (int k = 0; k < 3; ++k) {
      p.gyro[k] = f32(d, at + 4 * k);
      p.accel[k] = static_cast<float>(f32(d, at + 12 + 4 * k) * kGravity);
    }
    r.packet = std::move(p);
    return r;
  }
  p.points.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t at = kPacketHeaderBytes + i * size;
    Point& pt = p.points[i];
    switch (h.data_type) {
      case DataType::kCartesian:
      case DataType::kExtendedCartesian:
        pt.returns[0] = cartesian(d, at, h.data_type == DataType::kExtendedCartesian);
        break;
      case DataType::kDualCartesian:
      case DataType::kTripleCartesian:
        pt.count = returnsPerPoint(h.data_type);
        for (int k = 0; k < pt.count; ++k) pt.returns[k] = cartesian(d, at + 14 * k, true);
        break;
      case DataType::kSpherical:
      case DataType::kExtendedSpherical: {
        const double theta = le(d, at + 4, 2) * kCentidegree, phi = le(d, at + 6, 2) * kCentidegree;
        pt.returns[0] = spherical(theta, phi, le(d, at, 4), d[at + 8],
                                  h.data_type == DataType::kExtendedSpherical ? d[at + 9] : 0);
        break;
      }
      case DataType::kDualSpherical:
      case DataType::kTripleSpherical: {
        const double theta = le(d, at, 2) * kCentidegree, phi = le(d, at + 2, 2) * kCentidegree;
        pt.count = returnsPerPoint(h.data_type);
        for (int k = 0; k < pt.count; ++k) {
          const std::size_t e = at + 4 + 6 * k;
          pt.returns[k] = spherical(theta, phi, le(d, e, 4), d[e + 4], d[e + 5]);
        }
        break;
      }
      case DataType::kImu: break;
    }
    for (int k = 0; k < pt.count; ++k) {
      const Return& ret = pt.returns[k];
      if (!std::isfinite(ret.x) || !std::isfinite(ret.y) || !std::isfinite(ret.z)) {
        r.error = "point " + std::to_string(i) + " is not finite";
        return r;
      }
    }
  }
  r.packet = std::move(p);
  return r;
}


std::vector<std::uint8_t> encode(const PacketHeader& h, std::span<const Point> points) {
  std::vector<std::uint8_t> out;
  out.reserve(kPacketHeaderBytes + points.size() * pointBytes(h.data_type));
  out.push_back(h.version);
  out.push_back(h.slot);
  out.push_back(h.lidar_id);
  out.push_back(0);
  put(out, h.status_code, 4);
  out.push_back(static_cast<std::uint8_t>(h.timestamp_type));
  out.push_back(static_cast<std::uint8_t>(h.data_type));
  out.insert(out.end(), h.timestamp.begin(), h.timestamp.end());
  const int returns = returnsPerPoint(h.data_type);
  for (const Point& p : points) {
    switch (h.data_type) {
      case DataType::kCartesian:
      case DataType::kExtendedCartesian:
        putCartesian(out, p.returns[0], h.data_type == DataType::kExtendedCartesian);
        break;
      case DataType::kDualCartesian:
      case DataType::kTripleCartesian:
        for (int k = 0; k < returns; ++k) putCartesian(out, p.returns[k], true);
        break;
      case DataType::kSpherical:
      case DataType::kExtendedSpherical: {
        const auto [theta, phi] = angles(p.returns[0]);
        put(out, depthMm(p.returns[0]), 4);
        put(out, theta, 2);
        put(out, phi, 2);
        out.push_back(p.returns[0].reflectivity);
        if (h.data_type == DataType::kExtendedSpherical) out.push_back(p.returns[0].tag);
        break;
      }
      case DataType::kDualSpherical:
      case DataType::kTripleSpherical: {
        const auto [theta, phi] = angles(p.returns[0]);
        put(out, theta, 2);
        put(out, phi, 2);
        for (int k = 0; k < returns; ++k) {
          put(out, depthMm(p.returns[k]), 4);
          out.push_back(p.returns[k].reflectivity);
          out.push_back(p.returns[k].tag);
        }
        break;
      }
      case DataType::kImu:
        for (int k = 0; k < 6; ++k) put(out, 0, 4);
        break;
    }
  }
  return out;
}

}  // namespace craneassist::lidar::livox
