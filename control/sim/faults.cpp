#include "control/sim/faults.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>

#include <nlohmann/json.hpp>

#include "control/crane/parameters.hpp"

namespace craneassist::sim {

using nlohmann::json;

namespace {

struct KindInfo {
  FaultKind kind;
  const char* name;
  bool joint;    // takes "joint"
  bool sensor;   // takes "sensor" (optional)
  bool offset;   // takes "offset" (required)
};

constexpr KindInfo kKinds[] = {
    {FaultKind::kPerceptionStall, "perception_stall", false, false, false},
    {FaultKind::kPlannerThrows, "planner_throws", false, false, false},
    {FaultKind::kJointNan, "joint_nan", true, false, false},
    {FaultKind::kJointInf, "joint_inf", true, false, false},
    {FaultKind::kJointFrozen, "joint_frozen", true, false, false},
    {FaultKind::kJointJump, "joint_jump", true, false, true},
    {FaultKind::kLidarDropout, "lidar_dropout", false, true, false},
    {FaultKind::kCanBusOff, "can_bus_off", false, false, false},
    {FaultKind::kClockStep, "clock_step", false, false, true},
};

[[noreturn]] void refuse(const std::string& path, const std::string& problem) { throw FaultError(path + ": " + problem); }

double finiteNumber(const json& e, const std::string& key, const std::string& path) {
  const json& v = e.at(key);
  if (!v.is_number() || !std::isfinite(v.get<double>())) refuse(path + "." + key, "must be a finite number");
  return v.get<double>();
}

}  // namespace

const char* toString(FaultKind kind) {
  for (const KindInfo& k : kKinds) {
    if (k.kind == kind) return k.name;
  }
  return "unknown";
}

std::vector<Fault> parseFaults(const json& j, const std::string& path, int sensor_count) {
  if (!j.is_array()) refuse(path, std::string("expected an array of faults, got ") + j.type_name());
  std::vector<Fault> out;
  for (std::size_t i = 0; i < j.size(); ++i) {
    const std::string p = path + "[" + std::to_string(i) + "]";
    const json& e = j[i];
    if (!e.is_object()) refuse(p, std::string("expected an object, got ") + e.type_name());
    if (!e.contains("kind") || !e["kind"].is_string()) refuse(p + ".kind", "missing (a string)");
    const std::string name = e["kind"].get<std::string>();
    const KindInfo* info = nullptr;
    std::string names;
    for (const KindInfo& k : kKinds) {
      names += (names.empty() ? "" : ", ") + std::string(k.name);
      if (name == k.name) info = &k;
    }
    if (!info) refuse(p + ".kind", "unknown fault '" + name + "' (known: " + names + ")");
    std::set<std::string> allowed = {"kind", "t", "duration"};
    if (info->joint) allowed.insert("joint");
    if (info->sensor) allowed.insert("sensor");
    if (info->offset) allowed.insert("offset");
    for (auto it = e.begin(); it != e.end(); ++it) {
      if (!allowed.count(it.key())) refuse(p + "." + it.key(), "unknown field for a " + name + " fault");
    }
    Fault f;
    f.kind = info->kind;
    if (!e.contains("t")) refuse(p + ".t", "missing (the onset, s)");
    f.t = finiteNumber(e, "t", p);
    if (f.t < 0) refuse(p + ".t", "must be >= 0 s");
    if (e.contains("duration")) {
      f.duration = finiteNumber(e, "duration", p);
      if (f.duration < 0) refuse(p + ".duration", "must be >= 0 s (0: until the end)");
    }
    if (info->joint) {
      if (!e.contains("joint") || !e["joint"].is_string()) refuse(p + ".joint", "missing (a joint name: slew, boom, ...)");
      const std::string joint = e["joint"].get<std::string>();
      for (int k = 0; k < crane::kJoints; ++k) {
        if (joint == crane::kJointNames[k]) f.joint = k;
      }
      if (f.joint < 0) {
        std::string known;
        for (const char* n : crane::kJointNames) known += (known.empty() ? "" : ", ") + std::string(n);
        refuse(p + ".joint", "unknown joint '" + joint + "' (known: " + known + ")");
      }
    }
    if (info->sensor && e.contains("sensor")) {
      const json& s = e["sensor"];
      if (!s.is_number_integer() || s.get<long long>() < 0 || (sensor_count >= 0 && s.get<long long>() >= sensor_count)) {
        refuse(p + ".sensor", sensor_count >= 0 ? "must be the index of a lidar_mounts entry, 0 to " + std::to_string(sensor_count - 1)
                                              : "must be the index of a lidar_mounts entry (a whole number >= 0)");
      }
      f.sensor = static_cast<int>(s.get<long long>());
    }
    if (info->offset) {
      if (!e.contains("offset")) refuse(p + ".offset", f.kind == FaultKind::kClockStep ? "missing (s)" : "missing (rad or m)");
      f.offset = finiteNumber(e, "offset", p);
      if (f.offset == 0) refuse(p + ".offset", "must not be 0 (no fault)");
    }
    out.push_back(f);
  }
  return out;
}

void FaultInjector::corruptJoints(double time, crane::JointVectorD& q, crane::JointVectorD& qd) {
  for (std::size_t i = 0; i < faults_.size(); ++i) {
    const Fault& f = faults_[i];
    if (f.joint < 0) continue;
    if (!f.activeAt(time)) continue;
    switch (f.kind) {
      case FaultKind::kJointNan:
        q[f.joint] = std::numeric_limits<double>::quiet_NaN();
        qd[f.joint] = std::numeric_limits<double>::quiet_NaN();
        break;
      case FaultKind::kJointInf:
        q[f.joint] = std::numeric_limits<double>::infinity();
        break;
      case FaultKind::kJointFrozen:
        if (!frozen_[i]) frozen_[i] = q[f.joint];
        q[f.joint] = *frozen_[i];
        qd[f.joint] = 0;
        break;
      case FaultKind::kJointJump:
        q[f.joint] += f.offset;
        break;
      default:
        break;
    }
  }
}

double FaultInjector::clockOffset(double time) const {
  double offset = 0;
  for (const Fault& f : faults_) {
    if (f.kind == FaultKind::kClockStep && f.activeAt(time)) offset += f.offset;
  }
  return offset;
}

std::optional<double> FaultInjector::dropoutSince(double time, int sensor) const {
  std::optional<double> since;
  for (const Fault& f : faults_) {
    if (f.kind != FaultKind::kLidarDropout || (f.sensor >= 0 && f.sensor != sensor) || !f.activeAt(time)) continue;
    since = std::min(since.value_or(f.t), f.t);
  }
  return since;
}

bool FaultInjector::any(FaultKind kind, double time) const {
  for (const Fault& f : faults_) {
    if (f.kind == kind && f.activeAt(time)) return true;
  }
  return false;
}

std::optional<double> FaultInjector::activeUntil(FaultKind kind, double time) const {
  std::optional<double> until;
  for (const Fault& f : faults_) {
    if (f.kind != kind || !f.activeAt(time)) continue;
    const double end = f.duration <= 0 ? std::numeric_limits<double>::infinity() : f.t + f.duration;
    until = std::max(until.value_or(end), end);
  }
  return until;
}

}  // namespace craneassist::sim
