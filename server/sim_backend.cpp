#include "server/sim_backend.hpp"

#include <chrono>
#include <cmath>

#include "perception/perception_pipeline.hpp"
#include "server/realtime.hpp"

namespace craneassist::server {

using namespace craneassist::crane;

namespace {
constexpr double kPhysicsPeriod = 0.002;  // s between physics ticks (the plant integrates its own fine steps)
}  // namespace

SimBackend::SimBackend(const CraneModel& model, const perception::PerceptionConfig& perception,
                       const perception::Scene& scene, const JointVectorD& q0, std::uint64_t seed)
    : model_(model),
      ground_z_(scene.ground_z),
      scan_period_(perception.lidar_frame_period),
      plant_(model_, q0, seed),
      lidars_(perception::simulatedLidars(model_, perception)) {
  for (const perception::SimulatedLidar& l : lidars_) {
    lidar_names_.push_back(l.mount().name);
    for (std::size_t i = 0; i < model_.lidar_mounts.size(); ++i) {
      if (model_.lidar_mounts[i].name == l.mount().name) lidar_mounts_.push_back(static_cast<int>(i));
    }
  }
  q_true_ = q0;
  feedback_.q = q0;
  int box = 1, cylinder = 1;
  for (const perception::Box& b : scene.boxes) objects_.push_back({"box" + std::to_string(box++), b});
  for (const perception::Cylinder& c : scene.cylinders) objects_.push_back({"cylinder" + std::to_string(cylinder++), c});
  std::lock_guard lock(scene_mutex_);
  publishScene();
}

SimBackend::~SimBackend() { stop(); }

void SimBackend::publishScene() {
  auto scene = std::make_shared<perception::Scene>();
  scene->ground_z = ground_z_;
  for (const SceneObject& o : objects_) {
    if (const auto* b = std::get_if<perception::Box>(&o.shape)) {
      scene->boxes.push_back(*b);
      scene->boxes.back().appear_at = 0;
    } else {
      scene->cylinders.push_back(std::get<perception::Cylinder>(o.shape));
      scene->cylinders.back().appear_at = 0;
    }
  }
  scene_ = std::move(scene);
}

void SimBackend::start() {
  if (running_.exchange(true)) return;
  time_offset_ = serviceTime();
  next_scan_ = std::ceil(time_offset_ / scan_period_) * scan_period_;
  physics_ = std::thread([this] { physicsLoop(); });
  server::setRealtimePriority(physics_, realtime_priority_, "sim");
}

void SimBackend::stop() {
  if (!running_.exchange(false)) return;
  if (physics_.joinable()) physics_.join();
}

void SimBackend::physicsLoop() {
  auto next = toSteady(time_offset_);
  while (running_.load()) {
    next += std::chrono::duration_cast<SteadyClock::duration>(std::chrono::duration<double>(kPhysicsPeriod));
    std::this_thread::sleep_until(next);
    const double now = serviceTime();
    ActuatedVectorD command;
    bool neutral;
    Eigen::Vector3d force;
    bool bus_off;
    {
      std::lock_guard lock(state_mutex_);
      command = command_;
      neutral = neutral_;
      force = now < force_until_ ? force_ : Eigen::Vector3d::Zero();
      bus_off = faults_.busOff(now - time_offset_);
    }
    // On a dead bus no valve frame reaches the valve controller: its own timeout closes the
    // spools (taken here as at once).
    if (bus_off) neutral = true;
    if (neutral) {
      plant_.commandValves(ActuatedVectorD::Zero());
    } else {
      plant_.commandVelocities(command);
    }
    plant_.setForceOnGripper(force);
    // Catch up to real time (after a stall the plant runs the whole gap, in its own steps).
    const double lag = now - time_offset_ - plant_.time();
    if (lag > 0) plant_.advance(lag);
    sim::JointMeasurement y = plant_.measure();
    std::lock_guard lock(state_mutex_);
    q_true_ = plant_.q();
    if (now >= joints_withheld_until_ && !bus_off) {
      faults_.corruptJoints(y.time, y.q, y.qd);
      feedback_.stamp = time_offset_ + y.time + faults_.clockOffset(y.time);
      feedback_.q = y.q;
      feedback_.qd = y.qd;
    }
  }
}

JointFeedback SimBackend::joints() {
  std::lock_guard lock(state_mutex_);
  return feedback_;
}

JointVectorD SimBackend::trueJoints() const {
  std::lock_guard lock(state_mutex_);
  return q_true_;
}

void SimBackend::command(const ActuatedVectorD& velocities) {
  std::lock_guard lock(state_mutex_);
  command_ = velocities;
  neutral_ = false;
}

void SimBackend::neutral() {
  std::lock_guard lock(state_mutex_);
  command_.setZero();
  neutral_ = true;
}

JoystickState SimBackend::joystick() {
  std::lock_guard lock(state_mutex_);
  return joystick_;
}

void SimBackend::setJoystick(const crane::ActuatedVectorD& axes, bool enable) {
  std::lock_guard lock(state_mutex_);
  // The joystick's frames cross the bus: none arrive while it is off.
  if (running_.load() && faults_.busOff(serviceTime() - time_offset_)) return;
  joystick_.stamp = serviceTime();
  joystick_.axes = axes;
  joystick_.enable = enable;
  joystick_.valid = true;
  joystick_.why.clear();
}

std::optional<std::vector<perception::PointCloud>> SimBackend::nextScans(double timeout_s) {
  const double deadline = serviceTime() + timeout_s;
  // perception_stall: the perception thread is held here and gets no frame until the
  // stall ends (it comes back at each timeout, so that it can still be stopped).
  for (;;) {
    std::optional<double> stalled_until;
    {
      std::lock_guard lock(state_mutex_);
      stalled_until = faults_.activeUntil(sim::FaultKind::kPerceptionStall, serviceTime() - time_offset_);
    }
    if (!stalled_until) break;
    if (!running_.load() || serviceTime() >= deadline) return std::nullopt;
    std::this_thread::sleep_until(toSteady(std::min(deadline, time_offset_ + std::min(*stalled_until, 1e9))));
  }
  for (;;) {
    if (!running_.load()) return std::nullopt;
    const double now = serviceTime();
    if (next_scan_ > deadline) {
      std::this_thread::sleep_until(toSteady(deadline));
      return std::nullopt;
    }
    if (now < next_scan_) std::this_thread::sleep_until(toSteady(next_scan_));
    const double t = next_scan_;
    // A perception thread that fell behind skips the frames it missed, as a real driver
    // hands over only the latest.
    next_scan_ = std::max(next_scan_ + scan_period_, std::floor(serviceTime() / scan_period_) * scan_period_ + scan_period_);
    JointVectorD q;
    bool withheld;
    {
      std::lock_guard lock(state_mutex_);
      q = q_true_;
      withheld = t < scans_withheld_until_;
    }
    if (withheld) continue;
    std::shared_ptr<const perception::Scene> scene;
    {
      std::lock_guard lock(scene_mutex_);
      scene = scene_;
    }
    std::vector<perception::PointCloud> scans = perception::scanAll(lidars_, *scene, q, t);
    std::vector<perception::PointCloud> arrived;
    {
      std::lock_guard lock(state_mutex_);
      for (std::size_t i = 0; i < scans.size(); ++i) {
        if (!faults_.lidarDropped(t - time_offset_, lidar_mounts_[i])) arrived.push_back(std::move(scans[i]));
      }
    }
    if (arrived.empty()) continue;  // every sensor dropped out: no frame
    return arrived;
  }
}

std::vector<assist::LidarStamp> SimBackend::lidarStamps() {
  if (!running_.load()) return {};
  const double now = serviceTime();
  const double last_tick = std::floor(now / scan_period_) * scan_period_;
  std::vector<assist::LidarStamp> out;
  std::lock_guard lock(state_mutex_);
  for (std::size_t i = 0; i < lidar_names_.size(); ++i) {
    double stamp = last_tick;
    // Silent: the last frame before the dropout began.
    if (const std::optional<double> since = faults_.dropoutSince(now - time_offset_, lidar_mounts_[i])) {
      stamp = std::floor((time_offset_ + *since) / scan_period_ - 1e-9) * scan_period_;
    }
    out.push_back({lidar_names_[i], stamp});
  }
  return out;
}

void SimBackend::setFaults(sim::FaultInjector faults) {
  std::lock_guard lock(state_mutex_);
  faults_ = std::move(faults);
}

void SimBackend::inject(sim::Fault fault) {
  std::lock_guard lock(state_mutex_);
  fault.t = serviceTime() - time_offset_;
  faults_.add(fault);
}

bool SimBackend::valvesNeutral() const {
  std::lock_guard lock(state_mutex_);
  return neutral_ || (running_.load() && faults_.busOff(serviceTime() - time_offset_));
}

std::function<void()> SimBackend::plannerFaultHook() {
  return [this] {
    bool throws;
    {
      std::lock_guard lock(state_mutex_);
      throws = faults_.plannerThrows(serviceTime() - time_offset_);
    }
    if (throws) throw sim::InjectedPlannerFault();
  };
}

void checkFaults(const crane::CraneModel& model, const std::vector<sim::Fault>& faults, const std::string& path) {
  for (std::size_t i = 0; i < faults.size(); ++i) {
    const sim::Fault& f = faults[i];
    if (f.kind != sim::FaultKind::kLidarDropout || f.sensor < 0) continue;
    const std::string p = path + "[" + std::to_string(i) + "].sensor";
    if (f.sensor >= static_cast<int>(model.lidar_mounts.size())) {
      throw crane::ConfigError(p + ": the crane has " + std::to_string(model.lidar_mounts.size()) + " lidar_mounts");
    }
    if (!model.lidar_mounts[f.sensor].enabled) {
      throw crane::ConfigError(p + ": lidar_mounts[" + std::to_string(f.sensor) + "] ('" + model.lidar_mounts[f.sensor].name +
                               "') is not fitted (enabled: false)");
    }
  }
}

bool SimBackend::idFree(const std::string& id) const {
  for (const SceneObject& o : objects_) {
    if (o.id == id) return false;
  }
  return true;
}

std::string SimBackend::addObject(const std::string& requested_id,
                                  std::variant<perception::Box, perception::Cylinder> shape) {
  std::lock_guard lock(scene_mutex_);
  std::string id = requested_id;
  if (id.empty()) {
    do id = "obj" + std::to_string(next_object_++);
    while (!idFree(id));
  } else if (!idFree(id)) {
    return {};
  }
  objects_.push_back({id, std::move(shape)});
  publishScene();
  return id;
}

std::string SimBackend::add(const std::string& requested_id, const perception::Box& box) {
  return addObject(requested_id, box);
}

std::string SimBackend::add(const std::string& requested_id, const perception::Cylinder& cylinder) {
  return addObject(requested_id, cylinder);
}

bool SimBackend::remove(const std::string& id) {
  std::lock_guard lock(scene_mutex_);
  for (auto it = objects_.begin(); it != objects_.end(); ++it) {
    if (it->id == id) {
      objects_.erase(it);
      publishScene();
      return true;
    }
  }
  return false;
}

void SimBackend::clear() {
  std::lock_guard lock(scene_mutex_);
  objects_.clear();
  publishScene();
}

std::vector<SceneObject> SimBackend::objects() const {
  std::lock_guard lock(scene_mutex_);
  return objects_;
}

void SimBackend::disturb(const Eigen::Vector3d& force, double duration_s) {
  std::lock_guard lock(state_mutex_);
  force_ = force;
  force_until_ = serviceTime() + duration_s;
}

void SimBackend::withholdJoints(double duration_s) {
  std::lock_guard lock(state_mutex_);
  joints_withheld_until_ = serviceTime() + duration_s;
}

void SimBackend::withholdScans(double duration_s) {
  std::lock_guard lock(state_mutex_);
  scans_withheld_until_ = serviceTime() + duration_s;
}

}  // namespace craneassist::server
