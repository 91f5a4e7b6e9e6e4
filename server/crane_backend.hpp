// The real machine. Joint feedback, the joysticks and the valves travel on CAN (the frame
// map deploy/config/can.json, server/can/): the CAN socket is driven by an Asio loop it is
// attached to (IoAttachment; in the service the CAN I/O thread of its own, IoThread), which
// drains it whenever frames are pending and at the map's valve period (staleness, the
// periodic valve frames). The control thread never
// touches the socket: joints(), joystick(), command() and neutral() exchange plain values
// with the loop under a mutex held for a copy, and command()/neutral() post a wake-up.
//
// Point clouds come from the live LiDARs (Livox, server/lidar, each frame deskewed with the
// joint readings recorded here), or from a replay directory of .pcd files (world frame, the
// sensor position in the VIEWPOINT header), played in name order at a fixed rate and looped.
//
// It never invents a reading: a stale or missing sensor leaves the joint stamp where it
// was (the control loop's joint_feedback_stale watchdog fires), a lost joystick reads
// invalid with the CAN layer's reason, and a bus-off drops any held valve command.
#pragma once

#include <filesystem>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "server/backend.hpp"
#include "server/io_attachment.hpp"
#include "server/lidar_scans.hpp"
#include "server/replay_scans.hpp"

namespace craneassist::can {
struct FrameMap;
class CanSocket;
}  // namespace craneassist::can

namespace craneassist::server {

struct CraneBackendSettings {
  std::string replay_dir;          // .pcd files (may be empty of files: no scans); unused with lidars
  double replay_hz = 10;
  std::vector<LidarSource> lidars; // live LiDARs (server/lidar_scans.hpp); empty: the replay
  double no_return_range = 15;     // m: a live no-return's free end (perception.json's)
  double ground_z = 0;
  double velocity_filter_s = 0.05; // time constant of the joint-rate low-pass, 0 = raw difference
};

class CraneBackend final : public Backend, public IoAttachment {
 public:
  // Opens the map's interface (PF_CAN raw, the map's receive filters). Throws
  // crane::ConfigError when replay_dir is not a directory or the map lacks a sensor field
  // for an actuated joint, and std::runtime_error naming the interface and the errno when
  // the interface cannot be opened.
  CraneBackend(const crane::CraneModel& model, const CraneBackendSettings& settings, const can::FrameMap& map);
  // The seam for tests: an already open socket (CanSocket::fromFd on one end of a
  // socketpair(AF_UNIX, SOCK_SEQPACKET) carrying can_frame datagrams).
  CraneBackend(const crane::CraneModel& model, const CraneBackendSettings& settings, const can::FrameMap& map,
               can::CanSocket socket);
  ~CraneBackend() override;

  std::string kind() const override { return "crane"; }
  const crane::CraneModel& model() const override { return model_; }
  void start() override;
  void stop() override;  // valves neutral (through the loop while attached, else at once)
  JointFeedback joints() override;
  std::vector<assist::LidarStamp> lidarStamps() override;
  std::vector<LidarHealth> lidarHealth() override;
  void command(const crane::ActuatedVectorD& velocities) override;
  void neutral() override;
  JoystickState joystick() override;
  std::optional<std::vector<perception::PointCloud>> nextScans(double timeout_s) override;
  double groundZ() const override { return ground_z_; }

  void attach(boost::asio::io_context& io) override;
  void detach() override;

  // One line for an operator or a log: "CAN can0: ok", or what is wrong ("CAN can0: bus-off;
  // joint_feedback_stale: sensor frame 0 silent for 0.412 s; ..."), then the LiDARs'.
  std::string health();
  // The live LiDARs' drivers, for the service's LiDAR I/O thread (empty with the replay).
  std::vector<IoAttachment*> lidarAttachments();

 private:
  struct Can;  // the CanLink, the Asio objects and what the loop publishes (crane_backend.cpp)

  crane::CraneModel model_;
  double ground_z_;
  bool running_ = false;
  std::mutex mutex_;  // running_
  std::unique_ptr<ReplayScans> replay_;           // null: the live LiDARs
  std::unique_ptr<lidar::JointHistory> history_;  // the joint readings, for deskewing
  std::unique_ptr<LidarScans> lidars_;            // null: the replay
  std::unique_ptr<Can> can_;
};

}  // namespace craneassist::server
