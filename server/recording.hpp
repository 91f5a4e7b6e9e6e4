// Recordings in MCAP (`serve --record DIR`, `scenario --record FILE.mcap`): what the crane
// did, on the channels below, each message JSON with its JSON schema, so that Foxglove
// opens a recording without an extension (its 3D panel draws the point clouds and the
// distance-field slices, its plots any number of the status).
//
//   topic            schema                     what, when
//   /joint_states    craneassist.JointState     q and qd with the joints' names, every cycle
//   /status          craneassist.status         the protocol's status record, every cycle
//   /events          craneassist.event          the protocol's events, as they happen
//   /commands        craneassist.Command        every command frame as received, with its answer
//   /horizon         craneassist.horizon        the MPC's predicted skeleton, every cycle
//   /reference       craneassist.reference      the global plan, whenever a new one is followed
//   /lidar/points    foxglove.PointCloud        every sensor's returns of one step, at cloud_hz,
//                                               at most cloud_max_points (evenly thinned)
//   /edf_slice       foxglove.Grid              the distance field at edf_z, at edf_hz: distance_mm
//                                               (uint16) and unobserved (uint8, 1 = not known free)
//
// Log times are UTC in ns (a scenario: its start's UTC plus simulated time). Every method
// may be called from any thread. A small message is encoded on the caller's thread; a
// slice (40 000 cells) and a cloud (thousands of points) are encoded on the recording's
// own encoder thread, the caller handing over the immutable field snapshot or the thinned
// points (measured: a slice took 2.3 ms on average, 20 ms at worst, on the network thread
// before it moved). Both end in the recorder's writer (record/recorder.hpp), which never
// makes a caller wait on the disk; past a queue a message is dropped and counted.
#pragma once

#include <array>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <thread>
#include <string>
#include <string_view>
#include <vector>

#include "protocol/messages.hpp"
#include "record/recorder.hpp"
#include "server/recording_config.hpp"

namespace craneassist::perception {
class DistanceFieldSnapshot;
struct PointCloud;
}  // namespace craneassist::perception

namespace craneassist::server {

class Recording {
 public:
  enum Channel : std::size_t { kJointStates, kStatus, kEvents, kCommands, kHorizon, kReference, kPoints, kEdfSlice, kChannels };
  static const char* topic(Channel c);
  // Every channel with its schema, in Channel order.
  static std::vector<record::ChannelSpec> channels();

  // `file`: where (folder or file mode); `joint_names` in joint-vector order.
  // Throws std::runtime_error naming the path when the first file cannot be made.
  Recording(record::RecorderConfig file, RecordingConfig settings, std::vector<std::string> joint_names);

  void status(double utc, const protocol::Status& status, const std::string& status_json);  // and /joint_states
  void message(Channel channel, double utc, std::string json);  // events, horizon, reference
  void command(double utc, const std::string& session, const std::string& role, const std::string& id,
               std::string_view frame, const std::string& code, const std::string& message);
  // A perception step's clouds, recorded when cloud_hz allows (false: not this time).
  bool clouds(double utc, const std::vector<perception::PointCloud>& scans);
  bool sliceDue(double utc) const;
  void slice(double utc, std::shared_ptr<const perception::DistanceFieldSnapshot> field);  // at edf_z

  const RecordingConfig& settings() const { return settings_; }
  ~Recording();  // encodes what waits, then closes the file
  Recording(const Recording&) = delete;
  Recording& operator=(const Recording&) = delete;
  // Waits until everything handed over before the call is in the file.
  void flush();
  record::RecorderStats stats() const { return recorder_->stats(); }
  RecordingCosts costs() const;

 private:
  void post(Channel channel, double utc, std::string json);
  void count(RecordingCost RecordingCosts::*which, double us);
  // Queues a job for the encoder thread; false (the message dropped and counted) past kMaxJobs.
  bool encodeLater(std::function<void()> job);
  void encoderLoop();

  RecordingConfig settings_;
  std::vector<std::string> joint_names_;
  std::unique_ptr<record::Recorder> recorder_;
  mutable std::mutex due_m_;
  double last_cloud_ = -1e300, last_slice_ = -1e300;
  mutable std::mutex cost_m_;
  RecordingCosts costs_;
  std::uint64_t encode_dropped_ = 0;  // under cost_m_

  static constexpr std::size_t kMaxJobs = 8;  // slices and clouds waiting to be encoded
  std::mutex jobs_m_;
  std::condition_variable jobs_cv_, idle_cv_;
  std::deque<std::function<void()>> jobs_;
  bool encoding_ = false, stopping_ = false;
  std::thread encoder_;  // last: started once everything above exists
};

}  // namespace craneassist::server
