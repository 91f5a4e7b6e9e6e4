#include "control/assist/joint_check.hpp"

#include <cmath>
#include <cstdio>

#include "control/crane/json_reader.hpp"

namespace craneassist::assist {

using namespace craneassist::crane;

namespace {

std::string formatted(const char* format, const char* name, double a, double b = 0, double c = 0) {
  char buffer[200];
  std::snprintf(buffer, sizeof buffer, format, name, a, b, c);
  return buffer;
}

}  // namespace

JointCheckConfig parseJointCheckConfig(const nlohmann::json& j, const std::string& path) {
  config::Reader r(j, path);
  JointCheckConfig k;
  k.frozen_s = r.positive("frozen_s");
  k.frozen_command_fraction = r.positive("frozen_command_fraction");
  if (k.frozen_command_fraction > 1) config::fail(r.pathOf("frozen_command_fraction"), "must be at most 1 (of max_velocity)");
  k.jump_rate_factor = r.positive("jump_rate_factor");
  if (k.jump_rate_factor < 1) {
    config::fail(r.pathOf("jump_rate_factor"), "must be at least 1 (a joint at max_velocity makes no jump)");
  }
  k.jump_margin = r.positive("jump_margin");
  k.sway_max_rate = r.positive("sway_max_rate");
  k.range_margin = r.positive("range_margin");
  r.finish();
  return k;
}

const std::string& JointCheck::check(double stamp, const JointVectorD& q, const ActuatedVectorD& commanded,
                                     bool sway_measured) {
  std::string found = assess(stamp, q, commanded, sway_measured);
  if (fault_.empty() && !found.empty()) fault_ = std::move(found);
  return fault_;
}

void JointCheck::acknowledge() {
  fault_.clear();
  // The motion history starts anew: a reading judged against one from before the fault
  // would be a jump again.
  have_last_ = false;
  for (double& c : commanded_since_) c = -1;
}

std::string JointCheck::assess(double stamp, const JointVectorD& q, const ActuatedVectorD& commanded,
                               bool sway_measured) {
  const int read = sway_measured ? kJoints : kActuated;
  for (int j = 0; j < read; ++j) {
    if (std::isnan(q[j])) return std::string(kJointNames[j]) + " reads NaN";
    if (!std::isfinite(q[j])) return std::string(kJointNames[j]) + " reads " + (q[j] > 0 ? "+inf" : "-inf");
  }
  for (int j = 0; j < read; ++j) {
    const double lo = j < kActuated ? model_.limits[j].min : model_.passive[j - kActuated].min;
    const double hi = j < kActuated ? model_.limits[j].max : model_.passive[j - kActuated].max;
    if (q[j] < lo - config_.range_margin || q[j] > hi + config_.range_margin) {
      return formatted("%s reads %.3f, outside its range [%.3f, %.3f]", kJointNames[j], q[j], lo, hi);
    }
  }
  if (have_last_ && stamp == last_stamp_) return {};  // the same reading again
  if (have_last_ && stamp > last_stamp_) {
    const double dt = stamp - last_stamp_;
    for (int j = 0; j < read; ++j) {
      const double rate = j < kActuated ? model_.limits[j].max_velocity : config_.sway_max_rate;
      const double bound = config_.jump_rate_factor * rate * dt + config_.jump_margin;
      const double step = std::abs(q[j] - last_q_[j]);
      if (step > bound) {
        return formatted("%s jumped by %.3f in %.0f ms (at most %.3f is possible)", kJointNames[j], step, 1e3 * dt, bound);
      }
    }
    for (int j = 0; j < kActuated; ++j) {
      if (q[j] != last_q_[j]) changed_at_[j] = stamp;
      const bool moving = std::abs(commanded[j]) >= config_.frozen_command_fraction * model_.limits[j].max_velocity;
      if (!moving) {
        commanded_since_[j] = -1;
        continue;
      }
      if (commanded_since_[j] < 0) commanded_since_[j] = last_stamp_;
      const double still_for = stamp - std::max(changed_at_[j], commanded_since_[j]);
      if (still_for >= config_.frozen_s - 1e-9) {
        return formatted("%s reading frozen at %.3f for %.2f s while commanded at %.3f/s", kJointNames[j], q[j], still_for,
                       commanded[j]);
      }
    }
  } else {
    for (int j = 0; j < kActuated; ++j) changed_at_[j] = stamp;
  }
  have_last_ = true;
  last_stamp_ = stamp;
  last_q_ = q;
  return {};
}

bool PerceptionJointGate::admit(double stamp, const JointVectorD& q, bool sway_measured, bool loop_trusts,
                                std::string* why) {
  if (why) why->clear();
  if (!loop_trusts) {
    trusted_before_ = false;
    return false;
  }
  if (!trusted_before_) {
    check_.acknowledge();
    trusted_before_ = true;
  }
  std::string fault = check_.assess(stamp, q, ActuatedVectorD::Zero(), sway_measured);
  if (fault.empty()) return true;
  if (why) *why = std::move(fault);
  return false;
}

}  // namespace craneassist::assist
