// Point packets into 0.1 s frames by the device's clock, for both Livox drivers: points whose
// device time falls in [t0, t0 + frame_period_s) make one frame, t0 on a grid of the device's
// clock (so that frame boundaries do not drift); a packet past a frame's end closes it. Each
// point keeps its own time, for deskewing. The device's clock is mapped to the service's by
// the smallest (arrival - device time) seen: the transport's least latency.
//
// Loss: the devices number nothing reliable, so a lost packet shows as a gap in the time
// stamps: the gap, in the nominal point interval, rounded to whole packets. A packet stamped
// before the previous one is refused (reordered).
#pragma once

#include <cstdint>
#include <functional>
#include <limits>
#include <optional>
#include <span>
#include <string>

#include "server/lidar/livox_driver.hpp"
#include "server/lidar/livox_protocol.hpp"

namespace craneassist::lidar {

class FrameAssembler {
 public:
  using Sink = std::function<void(LidarFrame&&)>;
  FrameAssembler(std::string sensor, double frame_period_s, double point_interval_s)
      : sensor_(std::move(sensor)), frame_period_s_(frame_period_s), point_interval_s_(point_interval_s) {}

  struct Added {
    bool reordered = false;   // refused: stamped before the previous packet
    std::uint64_t lost = 0;   // packets missing before this one
    std::size_t returns = 0;  // returns taken (no-returns are kept apart)
    int frames = 0;           // frames closed into the sink
    // Adds this packet (of `bytes`, arrived at `arrived`) to a driver's statistics.
    void countInto(LivoxStats& stats, std::size_t bytes, double arrived) const;
  };
  // One packet: its first point at device time t (s), the next ones `spacing_s` apart;
  // `arrived` on the service's clock. Calls `sink` for each frame it closes.
  Added add(double t, double spacing_s, std::span<const livox::Point> points, double arrived,
            std::uint32_t status_code, const Sink& sink);
  // Forget the device's clock and the frame being built (a device lost and found again).
  void reset();

 private:
  std::string sensor_;
  double frame_period_s_, point_interval_s_;
  double next_expected_ = std::numeric_limits<double>::quiet_NaN();  // device time of the next packet
  double last_packet_time_ = -std::numeric_limits<double>::infinity();
  double clock_offset_ = std::numeric_limits<double>::infinity();    // min(arrival - device time)
  std::optional<LidarFrame> frame_;
};

}  // namespace craneassist::lidar
