#include "server/crane_backend.hpp"

#include <algorithm>
#include <thread>

#include "perception/point_cloud_io.hpp"
#include "server/log.hpp"

namespace craneassist::server {

namespace fs = std::filesystem;

CraneBackend::CraneBackend(const crane::CraneModel& model, const std::string& replay_dir, double replay_hz,
                           double ground_z)
    : model_(model), period_(1.0 / replay_hz), ground_z_(ground_z) {
  std::error_code ec;
  if (!fs::is_directory(replay_dir, ec)) {
    throw crane::ConfigError("server.backend.crane_io.replay_dir: '" + replay_dir + "' is not a directory");
  }
  for (const auto& entry : fs::directory_iterator(replay_dir)) {
    if (entry.is_regular_file() && entry.path().extension() == ".pcd") files_.push_back(entry.path());
  }
  std::sort(files_.begin(), files_.end());
  log::write(log::kInfo, "crane", "replaying %zu point clouds from %s at %.1f Hz", files_.size(), replay_dir.c_str(),
             replay_hz);
  log::write(log::kWarning, "crane",
             "joint feedback and valve output need the CAN layer, which is not built yet: the crane will not move");
}

void CraneBackend::start() {
  std::lock_guard lock(mutex_);
  running_ = true;
  next_scan_ = serviceTime();
}

void CraneBackend::stop() {
  std::lock_guard lock(mutex_);
  running_ = false;
}

JointFeedback CraneBackend::joints() { return JointFeedback{}; }  // stamp < 0: never received

void CraneBackend::command(const crane::ActuatedVectorD& velocities) {
  std::lock_guard lock(mutex_);
  last_command_ = velocities;
}

void CraneBackend::neutral() {
  std::lock_guard lock(mutex_);
  last_command_.setZero();
}

JoystickState CraneBackend::joystick() {
  JoystickState none;  // the CAN joysticks are not wired in yet: never a reading
  none.why = "the CAN layer is not connected to this backend";
  return none;
}

std::optional<perception::PointCloud> CraneBackend::nextScan(double timeout_s) {
  double due = 0;
  fs::path file;
  bool wait_only = false;
  {
    // Never sleep under the lock: the control loop takes it to command the valves.
    std::lock_guard lock(mutex_);
    if (!running_ || files_.empty()) {
      wait_only = true;
    } else {
      due = next_scan_;
      if (due > serviceTime() + timeout_s) {
        wait_only = true;
      } else {
        file = files_[next_file_];
        next_file_ = (next_file_ + 1) % files_.size();
        next_scan_ = std::max(due + period_, serviceTime());
      }
    }
  }
  if (wait_only) {
    std::this_thread::sleep_for(std::chrono::duration<double>(timeout_s));
    return std::nullopt;
  }
  std::this_thread::sleep_until(toSteady(due));
  try {
    perception::PointCloud cloud = perception::readPointCloud(file.string());
    cloud.stamp = serviceTime();
    return cloud;
  } catch (const std::exception& e) {
    log::write(log::kWarning, "crane", "skipping %s: %s", file.c_str(), e.what());
    return std::nullopt;
  }
}

}  // namespace craneassist::server
