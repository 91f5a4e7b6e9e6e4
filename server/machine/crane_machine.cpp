#include "server/machine/crane_machine.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>

#include <poll.h>

#include "control/sim/plant.hpp"
#include "perception/perception_pipeline.hpp"
#include "perception/simulated_lidar.hpp"
#include "server/io_thread.hpp"
#include "server/lidar/simulated_firings.hpp"
#include "server/realtime.hpp"

namespace craneassist::machine {

namespace {
constexpr double kPhysicsPeriod = 0.002;  // s between physics turns at most (the plant integrates its own steps)

double now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }
}  // namespace

CraneMachine::CraneMachine(const crane::CraneModel& model, const can::FrameMap& map, can::CanSocket bus,
                           const crane::JointVectorD& q0, perception::Scene scene, MachineSettings settings)
    : model_(model), map_(map), bus_(std::move(bus)), settings_(settings),
      plant_(std::make_unique<sim::Plant>(model_, q0, settings.seed)), q_true_(q0),
      scene_(std::make_shared<const perception::Scene>(std::move(scene))) {
  joystick_.enable = true;
  if (settings_.valve_timeout_s < 0) settings_.valve_timeout_s = map_.valve_controller_timeout_s;
}

CraneMachine::~CraneMachine() { stop(); }

lidar::FiringSource CraneMachine::firings(const std::string& mount, const perception::PerceptionConfig& perception,
                                          crane::LidarModel model, double* point_interval_s) {
  std::size_t index = 0;
  const crane::SensorMount* found = nullptr;
  for (std::size_t i = 0; i < model_.lidar_mounts.size(); ++i) {
    if (model_.lidar_mounts[i].name == mount) {
      found = &model_.lidar_mounts[i];
      index = i;
    }
  }
  if (!found) throw std::invalid_argument("CraneMachine::addLidar: the crane has no LiDAR mount '" + mount + "'");
  if (found->model != model) {
    throw std::invalid_argument("CraneMachine::addLidar: mount '" + mount + "' carries a " + crane::toString(found->model) +
                                ", not a " + crane::toString(model));
  }
  auto f = std::make_shared<lidar::SimulatedFirings>(
      model_, perception::lidarMount(*found), perception::lidarConfig(perception, *found, index),
      [this] { return scene(); }, [this](double) { return trueJoints(); });
  *point_interval_s = 1.0 / perception::lidarModelSpec(found->model).points_per_second;
  return [f](double t0, std::size_t n) { return (*f)(t0, n); };
}

void CraneMachine::addLidar(const std::string& mount, const perception::PerceptionConfig& perception,
                            lidar::DeviceSimSettings device) {
  lidar::FiringSource source = firings(mount, perception, crane::LidarModel::kAvia, &device.point_interval_s);
  devices_.push_back(std::make_unique<lidar::LivoxDeviceSim>(std::move(device), std::move(source)));
}

void CraneMachine::addLidar(const std::string& mount, const perception::PerceptionConfig& perception,
                            lidar::Device2SimSettings device) {
  lidar::FiringSource source = firings(mount, perception, crane::LidarModel::kMid360, &device.point_interval_s);
  devices_.push_back(std::make_unique<lidar::Livox2DeviceSim>(std::move(device), std::move(source)));
}

void CraneMachine::start() {
  if (started_) return;
  started_ = true;
  if (!devices_.empty()) {
    device_io_ = std::make_unique<server::IoThread>("machine-lidar", 0);
    for (auto& d : devices_) device_io_->attach(*d);
    device_io_->start();
  }
  thread_ = std::thread([this] { run(); });
  server::setRealtimePriority(thread_, settings_.realtime_priority, "machine");
}

void CraneMachine::stop() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  if (device_io_) device_io_->stop();
}

void CraneMachine::setJoystick(const can::JoystickCommand& command) {
  std::lock_guard lock(mutex_);
  joystick_ = command;
}

void CraneMachine::pressEnable(double released_s) {
  setJoystick(can::JoystickCommand{});
  std::this_thread::sleep_for(std::chrono::duration<double>(released_s));
  can::JoystickCommand held;
  held.enable = true;
  setJoystick(held);
}

void CraneMachine::addBox(perception::Box box) {
  box.appear_at = 0;
  std::lock_guard lock(mutex_);
  auto next = std::make_shared<perception::Scene>(*scene_);
  next->boxes.push_back(box);
  scene_ = std::move(next);
}

void CraneMachine::addCylinder(perception::Cylinder cylinder) {
  cylinder.appear_at = 0;
  std::lock_guard lock(mutex_);
  auto next = std::make_shared<perception::Scene>(*scene_);
  next->cylinders.push_back(cylinder);
  scene_ = std::move(next);
}

std::shared_ptr<const perception::Scene> CraneMachine::scene() const {
  std::lock_guard lock(mutex_);
  return scene_;
}

crane::JointVectorD CraneMachine::trueJoints() const {
  std::lock_guard lock(mutex_);
  return q_true_;
}

MachineCounters CraneMachine::counters() const {
  std::lock_guard lock(mutex_);
  return counters_;
}

std::vector<lidar::DeviceSimStats> CraneMachine::lidarStats() const {
  std::vector<lidar::DeviceSimStats> out;
  for (const auto& d : devices_) out.push_back(d->stats());
  return out;
}

void CraneMachine::run() {
  const double t0 = now();  // the plant's time 0
  double next_sensor = t0, next_stick = t0;
  double last_valve = t0;
  bool any_valve = false, timed_out = false, bus_open = true;
  double service_appeared = -1;  // the first valve frame after a silence
  can::ValveCommand spools;
  std::uint64_t sensors_sent = 0, sticks_sent = 0, write_failures = 0;
  const auto send = [&](const can_frame& f) {
    if (bus_.writeFrame(f).empty()) return true;
    ++write_failures;
    return false;
  };
  while (!stop_.load()) {
    const double wait_s = std::clamp(std::min(next_sensor, next_stick) - now(), 0.0, kPhysicsPeriod);
    // A bus whose other end is gone (the seam's peer closed) is no longer polled: the
    // crane stands on, its spools closed by the valve timeout.
    pollfd p{bus_open ? bus_.fd() : -1, POLLIN, 0};
    const int ready = ::poll(&p, 1, static_cast<int>(std::ceil(wait_s * 1000.0)));
    if (ready > 0 && (p.revents & (POLLHUP | POLLERR | POLLNVAL))) bus_open = false;
    std::uint64_t valve = 0, moving = 0, foreign = 0, errors = 0, read_failures = 0;
    if (ready > 0) {
      // At most a burst's worth per turn, so that a babbling bus cannot stall the physics.
      for (int k = 0; k < 256; ++k) {
        const std::optional<can::Received> got = bus_.readFrame();
        if (!got) break;
        if (got->kind == can::Received::Kind::kError) {
          ++errors;
          continue;
        }
        if (got->kind == can::Received::Kind::kFailure) {
          ++read_failures;
          break;
        }
        const can_frame& f = got->frame;
        if (can::decodeValves(map_, f, spools) < 0) {
          ++foreign;
          continue;
        }
        ++valve;
        const double arrived = now();
        if (!any_valve || arrived - last_valve > settings_.valve_timeout_s) service_appeared = arrived;
        last_valve = arrived;
        any_valve = true;
        bool open = false;
        for (int i = 0; i < f.can_dlc; ++i) open = open || f.data[i] != 0;
        moving += open;
      }
    }
    const double t = now();
    // The valve controller's own timeout: a silent bus closes every spool.
    const bool fresh = any_valve && t - last_valve <= settings_.valve_timeout_s;
    const bool timeout_now = any_valve && !fresh && !timed_out;
    timed_out = any_valve && !fresh;
    crane::ActuatedVectorD u = crane::ActuatedVectorD::Zero();
    if (fresh) {
      for (int i = 0; i < crane::kActuated && i < can::kFunctions; ++i) u[i] = spools.spool[static_cast<std::size_t>(i)];
    }
    plant_->commandValves(u);
    const double lag = t - t0 - plant_->time();
    if (lag > 0) plant_->advance(lag);
    can::JoystickCommand stick;
    {
      std::lock_guard lock(mutex_);
      q_true_ = plant_->q();
      stick = joystick_;
      counters_.valve_frames += valve;
      counters_.valve_frames_moving += moving;
      counters_.foreign_frames += foreign;
      counters_.valve_timeouts += timeout_now;
      counters_.error_frames += errors;
      counters_.read_failures += read_failures;
    }
    if (t >= next_sensor) {
      const sim::JointMeasurement y = plant_->measure();
      std::array<double, can::kJointSlots> joints{};
      for (int j = 0; j < crane::kJoints && j < can::kJointSlots; ++j) joints[static_cast<std::size_t>(j)] = y.q[j];
      for (std::size_t k = 0; k < map_.sensors.size(); ++k) sensors_sent += send(can::encodeSensor(map_, static_cast<int>(k), joints));
      next_sensor += settings_.sensor_period_s;
      if (next_sensor < t) next_sensor = t + settings_.sensor_period_s;
    }
    if (settings_.press_enable_when_the_service_appears && (!fresh || t - service_appeared < 0.3)) stick.enable = false;
    if (t >= next_stick) {
      for (const can_frame& f : can::encodeJoystickCommand(map_, stick)) sticks_sent += send(f);
      next_stick += settings_.joystick_period_s;
      if (next_stick < t) next_stick = t + settings_.joystick_period_s;
    }
    std::lock_guard lock(mutex_);
    counters_.sensor_frames = sensors_sent;
    counters_.joystick_frames = sticks_sent;
    counters_.write_failures = write_failures;
  }
}

}  // namespace craneassist::machine
