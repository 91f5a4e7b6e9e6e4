// Internal to server/lidar: the point records the Livox protocols share (SDK 1's extended
// types and SDK 2's Cartesian-high and spherical records have the same layouts): a
// Cartesian return of int32 mm, a spherical return of u32 mm depth and two angles in 0.01
// degree (theta from +z, phi from +x towards +y), and their encodings.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <span>
#include <utility>
#include <vector>

#include "server/lidar/little_endian.hpp"
#include "server/lidar/livox_protocol.hpp"

namespace craneassist::lidar::livox::detail {

// A Cartesian return: int32 mm x, y, z, reflectivity, then (extended) a tag.
inline Return cartesian(std::span<const std::uint8_t> b, std::size_t at, bool tagged) {
  Return r;
  const auto mm = [&](std::size_t k) { return static_cast<std::int32_t>(le(b, at + k, 4)); };
  const std::int32_t x = mm(0), y = mm(4), z = mm(8);
  r.x = static_cast<float>(x * 1e-3);
  r.y = static_cast<float>(y * 1e-3);
  r.z = static_cast<float>(z * 1e-3);
  r.reflectivity = b[at + 12];
  r.tag = tagged ? b[at + 13] : 0;
  r.no_return = x == 0 && y == 0 && z == 0;
  return r;
}

// A spherical return from its direction and u32 mm depth, reflectivity, tag.
inline Return spherical(double theta, double phi, std::uint32_t depth_mm, std::uint8_t reflectivity, std::uint8_t tag) {
  Return r;
  r.has_direction = true;
  r.dx = static_cast<float>(std::sin(theta) * std::cos(phi));
  r.dy = static_cast<float>(std::sin(theta) * std::sin(phi));
  r.dz = static_cast<float>(std::cos(theta));
  const double d = depth_mm * 1e-3;
  r.x = static_cast<float>(d * r.dx);
  r.y = static_cast<float>(d * r.dy);
  r.z = static_cast<float>(d * r.dz);
  r.reflectivity = reflectivity;
  r.tag = tag;
  r.no_return = depth_mm == 0;
  return r;
}

inline constexpr double kCentidegree = std::numbers::pi / 18000.0;

inline void putCartesian(std::vector<std::uint8_t>& out, const Return& r, bool tagged) {
  const auto mm = [](float v) {
    return static_cast<std::uint32_t>(static_cast<std::int32_t>(std::lround(std::clamp(v * 1000.0, -2e9, 2e9))));
  };
  put(out, r.no_return ? 0 : mm(r.x), 4);
  put(out, r.no_return ? 0 : mm(r.y), 4);
  put(out, r.no_return ? 0 : mm(r.z), 4);
  out.push_back(r.reflectivity);
  if (tagged) out.push_back(r.tag);
}

// theta (zenith) and phi (azimuth) in 0.01 degree of a return's direction.
inline std::pair<std::uint16_t, std::uint16_t> angles(const Return& r) {
  double x = r.dx, y = r.dy, z = r.dz;
  if (!r.has_direction) x = r.x, y = r.y, z = r.z;
  const double norm = std::sqrt(x * x + y * y + z * z);
  if (norm == 0) return {0, 0};
  const double theta = std::acos(std::clamp(z / norm, -1.0, 1.0));
  double phi = std::atan2(y, x);
  if (phi < 0) phi += 2 * std::numbers::pi;
  return {static_cast<std::uint16_t>(std::lround(theta / kCentidegree)),
          static_cast<std::uint16_t>(std::lround(phi / kCentidegree) % 36000)};
}

inline std::uint32_t depthMm(const Return& r) {
  if (r.no_return) return 0;
  return static_cast<std::uint32_t>(std::lround(std::sqrt(double(r.x) * r.x + double(r.y) * r.y + double(r.z) * r.z) * 1e3));
}


}  // namespace craneassist::lidar::livox::detail
