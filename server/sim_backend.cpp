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
    {
      std::lock_guard lock(state_mutex_);
      command = command_;
      neutral = neutral_;
      force = now < force_until_ ? force_ : Eigen::Vector3d::Zero();
    }
    if (neutral) {
      plant_.commandValves(ActuatedVectorD::Zero());
    } else {
      plant_.commandVelocities(command);
    }
    plant_.setForceOnGripper(force);
    // Catch up to real time (after a stall the plant runs the whole gap, in its own steps).
    const double lag = now - time_offset_ - plant_.time();
    if (lag > 0) plant_.advance(lag);
    const sim::JointMeasurement y = plant_.measure();
    std::lock_guard lock(state_mutex_);
    q_true_ = plant_.q();
    if (now >= joints_withheld_until_) {
      feedback_.stamp = time_offset_ + y.time;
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
  joystick_.stamp = serviceTime();
  joystick_.axes = axes;
  joystick_.enable = enable;
  joystick_.valid = true;
  joystick_.why.clear();
}

std::optional<std::vector<perception::PointCloud>> SimBackend::nextScans(double timeout_s) {
  const double deadline = serviceTime() + timeout_s;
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
    return perception::scanAll(lidars_, *scene, q, t);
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
