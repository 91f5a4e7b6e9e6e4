#include "control/sim/plant.hpp"

#include <algorithm>
#include <cmath>

#include "control/crane/actuator.hpp"
#include "control/crane/hydraulics.hpp"

namespace craneassist::sim {

using namespace craneassist::crane;

Plant::Plant(const CraneModel& model, const JointVectorD& q, std::uint64_t seed)
    : model_(model), step_(model.plant.step), rng_(seed) {
  x_.head<kJoints>() = q;
  // Enough slots for the latency at one command per step, plus slack.
  queue_.resize(static_cast<std::size_t>(std::ceil(model.plant.command_latency / step_)) + 64);
}

void Plant::commandValves(const ActuatedVectorD& valves) {
  ActuatedVectorD clean;
  for (int i = 0; i < kActuated; ++i) clean[i] = std::isfinite(valves[i]) ? std::clamp(valves[i], -1.0, 1.0) : 0.0;
  if (size_ == queue_.size()) {  // more commands than steps in the latency: keep the newest
    head_ = (head_ + 1) % queue_.size();
    --size_;
  }
  queue_[(head_ + size_) % queue_.size()] = {time_ + model_.plant.command_latency, clean};
  ++size_;
}

void Plant::commandVelocities(const ActuatedVectorD& velocities) {
  ActuatedVectorD valves;
  for (int i = 0; i < kActuated; ++i) valves[i] = velocityToValve(model_.actuators[i].valve, velocities[i]);
  commandValves(valves);
}

void Plant::advance(double dt) {
  pending_ += dt;
  while (pending_ >= step_ * (1 - 1e-9)) {
    integrateStep();
    pending_ -= step_;
  }
}

void Plant::integrateStep() {
  // Commands that are due reach the valves.
  while (size_ > 0 && queue_[head_].due <= time_ + 1e-12) {
    valves_now_ = queue_[head_].valves;
    head_ = (head_ + 1) % queue_.size();
    --size_;
  }
  const PlantMismatch& p = model_.plant;
  ActuatedVectorD u;
  for (int i = 0; i < kActuated; ++i) {
    u[i] = valveToVelocity(model_.actuators[i].valve, valves_now_[i], p.valve_gain_scale, p.extra_deadband);
  }
  const ActuatedVectorD q_a = x_.head<kActuated>();
  demanded_flow_ = crane::pumpFlow<double>(model_, q_a, u);
  if (p.pump_saturation && demanded_flow_ > model_.pump_max_flow) u *= model_.pump_max_flow / demanded_flow_;

  const ModelVariant variant{p.omega_scale, p.damping_scale};
  x_ = rk4Step<double>(model_, x_, u, step_, force_, variant);
  applyEndStops();
  time_ = static_cast<double>(++steps_) * step_;
  flow_ = crane::pumpFlow<double>(model_, x_.head<kActuated>(), x_.segment<kActuated>(kJoints));
}

void Plant::applyEndStops() {
  // Cylinders at the end of their stroke and the universal joint's stops: the motion into
  // the stop ends there (inelastic).
  const auto stop = [&](int i, double lo, double hi, bool actuated) {
    double& q = x_[i];
    double& v = x_[kJoints + i];
    if (q < lo || q > hi) {
      q = std::clamp(q, lo, hi);
      const bool into_low = q <= lo && v < 0, into_high = q >= hi && v > 0;
      if (into_low || into_high) {
        v = 0;
        if (actuated) x_[2 * kJoints + i] = 0;
      }
    }
  };
  for (int i = 0; i < kActuated; ++i) stop(i, model_.limits[i].min, model_.limits[i].max, true);
  for (int k = 0; k < kPassive; ++k) stop(kActuated + k, model_.passive[k].min, model_.passive[k].max, false);
}

JointMeasurement Plant::measure() {
  JointMeasurement m;
  m.time = time_;
  std::normal_distribution<double> position(0.0, 1.0), velocity(0.0, 1.0);
  for (int i = 0; i < kJoints; ++i) {
    m.q[i] = x_[i] + model_.plant.position_noise * position(rng_);
    m.qd[i] = x_[kJoints + i] + model_.plant.velocity_noise * velocity(rng_);
  }
  return m;
}

}  // namespace craneassist::sim
