// The real machine. Point clouds come from a replay directory of .pcd files (world
// frame, the sensor position in the VIEWPOINT header, as `craneassist` records them),
// played in name order at a fixed rate and looped, until a LiDAR driver exists. Joint
// feedback and valve commands travel on CAN, which arrives with the CAN issue: until then
// this backend reports no joint feedback at all, so the control loop stops on
// joint_feedback_stale and keeps the valves neutral. It never invents a reading.
#pragma once

#include <filesystem>
#include <mutex>
#include <string>
#include <vector>

#include "server/backend.hpp"

namespace craneassist::server {

class CraneBackend final : public Backend {
 public:
  // Throws crane::ConfigError when replay_dir is not a directory (an empty one is allowed:
  // no scans, so the map goes stale).
  CraneBackend(const crane::CraneModel& model, const std::string& replay_dir, double replay_hz, double ground_z);

  std::string kind() const override { return "crane"; }
  const crane::CraneModel& model() const override { return model_; }
  void start() override;
  void stop() override;
  JointFeedback joints() override;
  void command(const crane::ActuatedVectorD& velocities) override;
  void neutral() override;
  JoystickState joystick() override;
  std::optional<perception::PointCloud> nextScan(double timeout_s) override;
  double groundZ() const override { return ground_z_; }

 private:
  crane::CraneModel model_;
  std::vector<std::filesystem::path> files_;
  double period_;
  double ground_z_;
  std::size_t next_file_ = 0;
  double next_scan_ = 0;
  bool running_ = false;
  std::mutex mutex_;
  crane::ActuatedVectorD last_command_ = crane::ActuatedVectorD::Zero();
};

}  // namespace craneassist::server
