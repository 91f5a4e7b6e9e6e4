// The live Foxglove view (`/foxglove`, subprotocol foxglove.websocket.v1): Foxglove's 3D
// panel, plots and log open the crane without an extension. Read-only: the server has no
// clientPublish, parameters or services; a viewer's or operator's token opens it (in the
// upgrade's `Authorization: Bearer` header, or `?token=` where a client cannot set headers,
// as Foxglove's app cannot), and every connection takes a viewer slot (admission.hpp), so
// Foxglove clients can never lock the operator out. Network thread only, but for
// the results of FoxgloveLive, which reach it through a poster.
//
//   id  topic           schema                   when
//   1   /joint_states   foxglove.JointStates     every control cycle
//   2   /tf             foxglove.FrameTransforms every cycle: world, the bodies, the LiDARs
//   3   /status         craneassist.status       every cycle (the protocol's status)
//   4   /events         craneassist.event        every event (queued, never dropped)
//   5   /log            foxglove.Log             every event as a log line (queued)
//   6   /crane          foxglove.SceneUpdate     every cycle: the collision spheres
//   7   /horizon        foxglove.SceneUpdate     every cycle: the MPC's predicted skeleton
//   8   /reference      foxglove.SceneUpdate     each new plan, and at subscribe
//   9   /lidar/points   foxglove.PointCloud      cloud_hz, thinned (server.json foxglove)
//   10  /edf_slice      foxglove.Grid            edf_hz at edf_z
//
// A message is built once per cycle and channel, only while someone subscribes to it, and
// shared by every subscriber.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <boost/asio/io_context.hpp>

#include "server/foxglove_live.hpp"
#include "server/net/admission.hpp"
#include "server/net/foxglove_session.hpp"
#include "server/ws_server.hpp"

namespace craneassist::server::net {

class FoxgloveHub {
 public:
  enum Channel : std::uint32_t {
    kJointStates = 1, kTf, kStatus, kEvents, kLog, kCrane, kHorizon, kReference, kPoints, kEdfSlice, kChannelEnd
  };
  struct ChannelInfo {
    const char* topic;
    std::string schema_name, schema;
    bool queued;  // events: in order, never replaced
  };

  FoxgloveHub(const NetworkContext& ctx, boost::asio::io_context& ioc, NetworkStats& stats, Admission& admission);
  ~FoxgloveHub();

  const ServerConfig& config() const { return ctx_.config; }
  NetworkStats& stats() { return stats_; }
  // Whether another connection may open now (max_sessions).
  bool hasRoom() const { return sessions_.size() < static_cast<std::size_t>(ctx_.config.foxglove.max_sessions); }
  std::uint64_t nextId() { return next_id_++; }
  std::size_t count() const { return sessions_.size(); }

  void opened(const std::shared_ptr<FoxgloveSession>& s);
  void closed(FoxgloveSession& s);
  void message(FoxgloveSession& s, const std::string& text, bool binary);

  // One control cycle: `status_text` is the protocol status as the viewers get it.
  void snapshot(const ControlSnapshot& snap, const Text& status_text);
  void event(const protocol::Event& e, const Text& frame);
  void tick(double now);
  void closeAll();
  // The network thread's cost of the per-cycle channels (µs): wall time (preemption by the
  // other threads included) and this thread's CPU time.
  double cycleUsMean() const { return cycles_ ? cycle_us_total_ / static_cast<double>(cycles_) : 0; }
  double cycleUsMax() const { return cycle_us_max_; }
  double cycleCpuUsMean() const { return cycles_ ? cycle_cpu_us_total_ / static_cast<double>(cycles_) : 0; }
  double cycleCpuUsMax() const { return cycle_cpu_us_max_; }

  static const std::vector<ChannelInfo>& channels();

 private:
  void publish(Channel c, std::uint64_t ns, const Text& payload);
  bool wanted(Channel c) const { return subscribers_[c] > 0; }
  void subscribe(FoxgloveSession& s, const nlohmann::json& j);
  void unsubscribe(FoxgloveSession& s, const nlohmann::json& j);
  void status(FoxgloveSession& s, int level, const std::string& message);
  void recount();
  void live(FoxgloveLive::Kind kind, double utc, std::string json);

  NetworkContext ctx_;
  boost::asio::io_context& ioc_;
  NetworkStats& stats_;
  Admission& admission_;
  std::vector<std::string> joint_names_;
  std::map<std::uint64_t, std::weak_ptr<FoxgloveSession>> sessions_;
  std::uint64_t next_id_ = 1;
  std::array<std::size_t, kChannelEnd> subscribers_{};
  // The /reference message of the plan followed now (built once, when first wanted).
  Text referenceText();
  std::uint64_t reference_plan_ = 0;  // 0: none
  std::shared_ptr<const protocol::Reference> reference_src_;
  Text reference_;
  std::uint64_t reference_ns_ = 0;
  std::uint64_t cycles_ = 0;
  double cycle_us_total_ = 0, cycle_us_max_ = 0, cycle_cpu_us_total_ = 0, cycle_cpu_us_max_ = 0;
  // FoxgloveLive's way back to this thread: emptied when the hub ends.
  struct Poster {
    std::mutex m;
    boost::asio::io_context* ioc = nullptr;
    FoxgloveHub* hub = nullptr;
  };
  std::shared_ptr<Poster> poster_;
};

}  // namespace craneassist::server::net
