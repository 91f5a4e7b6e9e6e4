// What both Livox drivers and both simulated devices share about their UDP link: one
// datagram's largest size, the receive buffer of the point-data socket, and the timers.
// Internal to server/lidar.
#pragma once

#include <chrono>
#include <cstddef>

namespace craneassist::lidar::udp_link {

inline constexpr std::size_t kDatagramMax = 1500;
// An Avia sends 2.5 MB/s, a Mid-360 2.8 MB/s: 8 MiB holds 3 s of packets while the thread
// is kept from reading (a default 208 KiB holds 80 ms).
inline constexpr int kDataBufferBytes = 8 << 20;
inline constexpr double kDriverTick = 0.05;  // s: a driver's state-machine timer
// A simulated device sends its packets in bursts of about five per tick.
inline constexpr auto kDeviceSendTick = std::chrono::milliseconds(2);

}  // namespace craneassist::lidar::udp_link
