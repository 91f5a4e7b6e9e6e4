#include "server/bench/valve_peer.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>

#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include "control/crane/actuator.hpp"
#include "perception/stopwatch.hpp"
#include "server/can/codec.hpp"
#include "server/realtime.hpp"

namespace craneassist::bench {

namespace {
double now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }
}  // namespace

ValvePeer::ValvePeer(const crane::CraneModel& model, const can::FrameMap& map, int fd, const crane::JointVectorD& q0,
                     int priority)
    : model_(model), map_(map), fd_(fd), q_(q0) {
  arrivals_.reserve(1 << 16);
  thread_ = std::thread([this] { run(); });
  realtime_ = server::setRealtimePriority(thread_, priority, "bench");
}

ValvePeer::~ValvePeer() {
  stop();
  ::close(fd_);
}

void ValvePeer::stop() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
}

std::vector<double> ValvePeer::valveArrivals(double t0, double t1) const {
  std::lock_guard lock(mutex_);
  std::vector<double> out;
  for (double t : arrivals_) {
    if (t >= t0 && t <= t1) out.push_back(t);
  }
  return out;
}

ValvePeer::Timing ValvePeer::timing(double t0, double t1, double valve_period_s) const {
  const std::vector<double> t = valveArrivals(t0, t1);
  std::vector<double> periods, jitter;
  for (std::size_t i = 1; i < t.size(); ++i) {
    periods.push_back(1e3 * (t[i] - t[i - 1]));
    jitter.push_back(std::abs(periods.back() - 1e3 * valve_period_s));
  }
  Timing v;
  v.frames = t.size();
  v.period_ms_p50 = perception::percentile(periods, 0.5);
  v.jitter_ms_p99 = perception::percentile(jitter, 0.99);
  v.jitter_ms_max = perception::percentile(jitter, 1.0);
  return v;
}

void ValvePeer::run() {
  can::ValveCommand spools;
  can::JoystickCommand stick;
  const std::vector<can_frame> released_frames = can::encodeJoystickCommand(map_, stick);
  stick.enable = true;
  const std::vector<can_frame> stick_frames = can::encodeJoystickCommand(map_, stick);
  double last = now(), next_sensor = last, next_stick = last;
  const auto send = [this](const can_frame& f) { (void)::send(fd_, &f, sizeof f, MSG_DONTWAIT | MSG_NOSIGNAL); };
  while (!stop_.load()) {
    const double t = now();
    // The crane: each actuated joint at the valve's velocity since the last turn.
    // (The actuated joints lead the joint vector, in the valve functions' order.)
    for (int i = 0; i < crane::kActuated; ++i) {
      q_[i] = std::clamp(q_[i] + crane::valveToVelocity(model_.actuators[i].valve, spools.spool[i]) * (t - last),
                         model_.limits[i].min, model_.limits[i].max);
    }
    last = t;
    if (t >= next_sensor) {
      std::array<double, can::kJointSlots> joints{};
      for (int j = 0; j < crane::kJoints && j < can::kJointSlots; ++j) joints[j] = q_[j];
      for (std::size_t k = 0; k < map_.sensors.size(); ++k) send(can::encodeSensor(map_, static_cast<int>(k), joints));
      next_sensor += sensor_period_s_;
      if (next_sensor < t) next_sensor = t + sensor_period_s_;
    }
    if (t >= next_stick) {
      for (const can_frame& f : enable_.load() ? stick_frames : released_frames) send(f);
      next_stick += joystick_period_s_;
      if (next_stick < t) next_stick = t + joystick_period_s_;
    }
    pollfd p{fd_, POLLIN, 0};
    const double wait_s = std::max(0.0, std::min(next_sensor, next_stick) - now());
    if (::poll(&p, 1, static_cast<int>(std::ceil(wait_s * 1000.0))) <= 0) continue;
    can_frame f{};
    while (::recv(fd_, &f, sizeof f, MSG_DONTWAIT) == static_cast<ssize_t>(sizeof f)) {
      const double arrived = now();
      ++received_;
      const int index = can::decodeValves(map_, f, spools);
      if (index < 0) continue;
      bool open = false;
      for (int i = 0; i < f.can_dlc; ++i) open = open || f.data[i] != 0;
      if (open) ++moving_;
      if (index == 0) {
        std::lock_guard lock(mutex_);
        arrivals_.push_back(arrived);
      }
    }
  }
}

}  // namespace craneassist::bench
