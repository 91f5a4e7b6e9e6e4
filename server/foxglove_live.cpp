#include "server/foxglove_live.hpp"

#include <algorithm>
#include <chrono>

#include <sys/resource.h>
#include <unistd.h>

#include "perception/point_cloud.hpp"
#include "perception/stopwatch.hpp"
#include "server/field_slice.hpp"
#include "server/foxglove_messages.hpp"

namespace craneassist::server {

namespace {
constexpr std::size_t kMaxLiveJobs = 4;
constexpr int kLiveEncoderNice = 10;  // below the network, perception and control threads
}  // namespace

FoxgloveLive::FoxgloveLive(const FoxgloveConfig& config) : config_(config), encoder_([this] { loop(); }) {}

FoxgloveLive::~FoxgloveLive() {
  {
    std::lock_guard lock(m_);
    stopping_ = true;
    jobs_.clear();
  }
  cv_.notify_all();
  encoder_.join();
}

void FoxgloveLive::setSink(Sink sink) {
  std::lock_guard lock(sink_m_);
  sink_ = std::move(sink);
}

void FoxgloveLive::want(bool clouds, bool slices) {
  std::lock_guard lock(m_);
  want_clouds_ = clouds && config_.cloud_hz > 0;
  want_slices_ = slices && config_.edf_hz > 0;
}

void FoxgloveLive::post(Kind kind, std::function<void()> job) {
  {
    std::lock_guard lock(m_);
    if (jobs_.size() >= kMaxLiveJobs) {
      ++stats_.dropped;
      return;
    }
    jobs_.emplace_back(kind, std::move(job));
  }
  cv_.notify_one();
}

void FoxgloveLive::clouds(double utc, const std::vector<perception::PointCloud>& scans) {
  {
    std::lock_guard lock(m_);
    if (!want_clouds_ || utc - last_cloud_ < 1.0 / config_.cloud_hz - 1e-3) return;
    last_cloud_ = utc;
  }
  const auto started = std::chrono::steady_clock::now();
  std::string packed = foxglove::thinnedPoints(scans, config_.cloud_max_points);
  post(Kind::kCloud, [this, utc, packed = std::move(packed)] { deliver(Kind::kCloud, utc, foxglove::pointCloudJson(utc, packed)); });
  const double us = 1e3 * perception::msSince(started);
  std::lock_guard lock(m_);
  stats_.handover_us_max = std::max(stats_.handover_us_max, us);
}

bool FoxgloveLive::sliceDue(double utc) const {
  std::lock_guard lock(m_);
  return want_slices_ && utc - last_slice_ >= 1.0 / config_.edf_hz - 1e-3;
}

void FoxgloveLive::slice(double utc, std::shared_ptr<const perception::DistanceFieldSnapshot> field) {
  if (!field) return;
  {
    std::lock_guard lock(m_);
    last_slice_ = utc;
  }
  const double z = config_.edf_z;
  post(Kind::kSlice, [this, utc, z, field = std::move(field)] { deliver(Kind::kSlice, utc, foxglove::gridJson(utc, edfSliceOf(*field, z))); });
}

void FoxgloveLive::deliver(Kind kind, double utc, std::string json) {
  std::lock_guard lock(sink_m_);
  if (sink_) sink_(kind, utc, std::move(json));
}

void FoxgloveLive::loop() {
  ::setpriority(PRIO_PROCESS, static_cast<id_t>(::gettid()), kLiveEncoderNice);
  std::unique_lock lock(m_);
  for (;;) {
    cv_.wait(lock, [&] { return stopping_ || !jobs_.empty(); });
    if (stopping_) return;
    auto [kind, job] = std::move(jobs_.front());
    jobs_.pop_front();
    lock.unlock();
    const auto started = std::chrono::steady_clock::now();
    bool ok = true;
    try {
      job();
    } catch (const std::exception&) {
      ok = false;  // a non-finite value in a cloud or a slice: that message is not sent
    }
    const double ms = perception::msSince(started);
    lock.lock();
    if (!ok) {
      ++stats_.dropped;
      continue;
    }
    encode_ms_total_ += ms;
    stats_.encode_ms_max = std::max(stats_.encode_ms_max, ms);
    ++(kind == Kind::kCloud ? stats_.clouds : stats_.slices);
  }
}

FoxgloveLiveStats FoxgloveLive::stats() const {
  std::lock_guard lock(m_);
  FoxgloveLiveStats s = stats_;
  const std::uint64_t n = s.clouds + s.slices;
  s.encode_ms_mean = n ? encode_ms_total_ / static_cast<double>(n) : 0;
  return s;
}

}  // namespace craneassist::server
