// The heavy part of the live Foxglove channels, off the network thread: point clouds and
// distance-field slices are encoded on a thread of their own at nice 10 (a slice took
// 2.3 ms on average, 20 ms at worst, on the network thread, recording.hpp), and only while
// a Foxglove client is subscribed (want()). The perception thread hands over the thinned
// points of a step when due (cloud_hz); the network thread the field snapshot when due
// (edf_hz). Each result goes to the sink (the hub, which posts it to its thread); past a
// queue of 4 jobs a job is dropped and counted. Every method may be called from any thread.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "server/recording_config.hpp"

namespace craneassist::perception {
class DistanceFieldSnapshot;
struct PointCloud;
}  // namespace craneassist::perception

namespace craneassist::server {

struct FoxgloveLiveStats {
  std::uint64_t clouds = 0, slices = 0;  // encoded
  std::uint64_t dropped = 0;             // jobs dropped, the encoder being behind
  double encode_ms_mean = 0, encode_ms_max = 0;
  double handover_us_max = 0;            // the longest a caller spent handing over (thinning included)
};

class FoxgloveLive {
 public:
  enum class Kind { kCloud, kSlice };
  using Sink = std::function<void(Kind kind, double utc, std::string json)>;

  explicit FoxgloveLive(const FoxgloveConfig& config);
  ~FoxgloveLive();  // drops what waits, joins the encoder
  FoxgloveLive(const FoxgloveLive&) = delete;
  FoxgloveLive& operator=(const FoxgloveLive&) = delete;

  const FoxgloveConfig& config() const { return config_; }
  // Where results go (called on the encoder thread); an empty sink stops delivery.
  void setSink(Sink sink);
  // Whether anyone is subscribed (the network thread says so as subscriptions change).
  void want(bool clouds, bool slices);
  // The perception thread: a step's clouds (thinned and handed over when wanted and due).
  void clouds(double utc, const std::vector<perception::PointCloud>& scans);
  // Whether a slice is wanted and due at utc.
  bool sliceDue(double utc) const;
  void slice(double utc, std::shared_ptr<const perception::DistanceFieldSnapshot> field);
  FoxgloveLiveStats stats() const;

 private:
  void post(Kind kind, std::function<void()> job);
  void loop();
  void deliver(Kind kind, double utc, std::string json);

  const FoxgloveConfig config_;
  mutable std::mutex m_;  // everything below up to sink_m_
  std::condition_variable cv_;
  bool want_clouds_ = false, want_slices_ = false;
  double last_cloud_ = -1e300, last_slice_ = -1e300;
  std::deque<std::pair<Kind, std::function<void()>>> jobs_;
  bool stopping_ = false;
  FoxgloveLiveStats stats_;
  double encode_ms_total_ = 0;
  std::mutex sink_m_;  // held while the sink runs, so that setSink({}) waits for a delivery under way
  Sink sink_;
  std::thread encoder_;  // last
};

}  // namespace craneassist::server
