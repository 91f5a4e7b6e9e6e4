#include "server/lidar/frame_assembler.hpp"

#include <algorithm>
#include <cmath>

namespace craneassist::lidar {

void FrameAssembler::Added::countInto(LivoxStats& stats, std::size_t bytes, double arrived) const {
  ++stats.packets;
  stats.frames += static_cast<std::uint64_t>(frames);
  stats.points += returns;
  stats.bytes += bytes;
  stats.lost += lost;
  stats.last_packet_at = arrived;
}

void FrameAssembler::reset() {
  frame_.reset();
  next_expected_ = std::numeric_limits<double>::quiet_NaN();
  last_packet_time_ = -std::numeric_limits<double>::infinity();
}

FrameAssembler::Added FrameAssembler::add(double t, double spacing_s, std::span<const livox::Point> points,
                                          double arrived, std::uint32_t status_code, const Sink& sink) {
  Added a;
  if (t < last_packet_time_) {
    a.reordered = true;
    return a;
  }
  const double interval = point_interval_s_;
  if (std::isfinite(next_expected_) && t > next_expected_ + 0.5 * interval) {
    const double per_packet = interval * static_cast<double>(std::max<std::size_t>(points.size(), 1));
    a.lost = static_cast<std::uint64_t>(std::llround((t - next_expected_) / per_packet));
  }
  last_packet_time_ = t;
  next_expected_ = t + interval * static_cast<double>(points.size());
  clock_offset_ = std::min(clock_offset_, arrived - t);
  for (std::size_t i = 0; i < points.size(); ++i) {
    const double ti = t + spacing_s * static_cast<double>(i);
    if (frame_ && ti >= frame_->device_t0 + frame_period_s_) {
      frame_->closed_at = arrived;
      LidarFrame done = std::move(*frame_);
      frame_.reset();
      ++a.frames;
      sink(std::move(done));
    }
    if (!frame_) {
      frame_.emplace();
      frame_->sensor = sensor_;
      frame_->device_t0 = std::floor(ti / frame_period_s_) * frame_period_s_;
      frame_->service_t0 = frame_->device_t0 + clock_offset_;
      frame_->points.reserve(30000);
      frame_->point_dt.reserve(30000);
    }
    const livox::Point& pt = points[i];
    const float dt = static_cast<float>(ti - frame_->device_t0);
    for (int k = 0; k < pt.count; ++k) {
      const livox::Return& r = pt.returns[k];
      if (r.no_return) {
        if (k == 0 && r.has_direction) {
          frame_->no_returns.emplace_back(r.dx, r.dy, r.dz);
          frame_->no_return_dt.push_back(dt);
        }
        continue;
      }
      frame_->points.emplace_back(r.x, r.y, r.z);
      frame_->point_dt.push_back(dt);
      ++a.returns;
    }
  }
  if (frame_) frame_->status_code = status_code;
  return a;
}

}  // namespace craneassist::lidar
