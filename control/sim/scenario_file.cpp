#include "control/sim/scenario_file.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <set>
#include <sstream>
#include <string_view>

namespace craneassist::sim {

using nlohmann::json;

const char* toString(OperatorMode mode) {
  switch (mode) {
    case OperatorMode::Manual: return "manual";
    case OperatorMode::Assist: return "assist";
    case OperatorMode::Tip: return "tip";
    case OperatorMode::Auto: return "auto";
  }
  return "unknown";
}

namespace {

const std::string kRoot = "scenario";
const std::string kScenePath = "scene";  // as perception::parseScene names scene fields
constexpr double kMaxDuration = 3600;

// ---------------------------------------------------------------------------------
// Field checks; each names the full path of the offending field.

[[noreturn]] void fail(const std::string& path, const std::string& problem) {
  throw ScenarioError(path + ": " + problem);
}

std::string index(const std::string& path, std::size_t i) {
  return path + "[" + std::to_string(i) + "]";
}

std::string seconds(double value) {
  std::ostringstream out;
  out << value << " s";
  return out.str();
}

std::string describe(const json& j) {
  if (j.is_array()) return "an array of " + std::to_string(j.size());
  return j.type_name();
}

void expectObject(const json& j, const std::string& path) {
  if (!j.is_object()) fail(path, std::string("expected an object, got ") + j.type_name());
}

void refuseUnknownKeys(const json& j, const std::string& path,
                       std::initializer_list<std::string_view> allowed) {
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (std::find(allowed.begin(), allowed.end(), it.key()) != allowed.end()) continue;
    std::string list;
    for (std::string_view a : allowed) list += (list.empty() ? "" : ", ") + std::string(a);
    throw ScenarioError("unknown field '" + it.key() + "' in " + path + " (allowed: " + list +
                        ")");
  }
}

const json* find(const json& object, const char* key) {
  const auto it = object.find(key);
  return it == object.end() ? nullptr : &*it;
}

const json& required(const json& object, const char* key, const std::string& path) {
  const json* value = find(object, key);
  if (!value) fail(path + "." + key, "required field is missing");
  return *value;
}

double finiteNumber(const json& j, const std::string& path) {
  if (!j.is_number()) fail(path, std::string("expected a number, got ") + j.type_name());
  const double v = j.get<double>();
  if (!std::isfinite(v)) fail(path, "must be a finite number");
  return v;
}

template <std::size_t N>
std::array<double, N> numbers(const json& j, const std::string& path) {
  if (!j.is_array() || j.size() != N)
    fail(path, "expected an array of " + std::to_string(N) + " numbers, got " + describe(j));
  std::array<double, N> values;
  for (std::size_t i = 0; i < N; ++i) values[i] = finiteNumber(j[i], index(path, i));
  return values;
}

bool boolean(const json& j, const std::string& path) {
  if (!j.is_boolean()) fail(path, std::string("expected a boolean, got ") + j.type_name());
  return j.get<bool>();
}

std::string nonEmptyString(const json& j, const std::string& path) {
  if (!j.is_string()) fail(path, std::string("expected a string, got ") + j.type_name());
  std::string s = j.get<std::string>();
  if (s.empty()) fail(path, "must not be empty");
  return s;
}

// A time in [0, duration].
double scenarioTime(const json& j, const std::string& path, double duration) {
  const double t = finiteNumber(j, path);
  if (t < 0) fail(path, "must be >= 0");
  if (t > duration) fail(path, "must be <= the scenario's duration (" + seconds(duration) + ")");
  return t;
}

// ---------------------------------------------------------------------------------
// Sections of the file.

StartState parseStart(const json& j, const std::string& path) {
  expectObject(j, path);
  refuseUnknownKeys(j, path, {"q", "ee"});
  const json* q = find(j, "q");
  const json* ee = find(j, "ee");
  if (q && ee) fail(path, "give exactly one of 'q' and 'ee', not both");
  if (!q && !ee) fail(path, "needs one of 'q' (7 joint positions) or 'ee' (x, y, z, yaw)");
  StartState start;
  if (q) start.q = numbers<7>(*q, path + ".q");
  if (ee) start.ee = numbers<4>(*ee, path + ".ee");
  return start;
}

std::array<double, 4> parseGoal(const json& j, const std::string& path) {
  expectObject(j, path);
  refuseUnknownKeys(j, path, {"ee"});
  return numbers<4>(required(j, "ee", path), path + ".ee");
}

std::vector<Disturbance> parseDisturbances(const json& j, const std::string& path,
                                           double duration) {
  if (!j.is_array()) fail(path, std::string("expected an array, got ") + j.type_name());
  std::vector<Disturbance> disturbances;
  for (std::size_t i = 0; i < j.size(); ++i) {
    const std::string p = index(path, i);
    expectObject(j[i], p);
    refuseUnknownKeys(j[i], p, {"t", "force", "duration"});
    Disturbance d;
    d.t = scenarioTime(required(j[i], "t", p), p + ".t", duration);
    const auto force = numbers<3>(required(j[i], "force", p), p + ".force");
    d.force = Eigen::Vector3d(force[0], force[1], force[2]);
    d.duration = finiteNumber(required(j[i], "duration", p), p + ".duration");
    if (!(d.duration > 0)) fail(p + ".duration", "must be > 0");
    // The end must lie within the run too: settling time is measured from it.
    if (d.t + d.duration > duration)
      fail(p + ".duration", "the disturbance ends at " + seconds(d.t + d.duration) +
                                ", after the scenario's duration (" + seconds(duration) + ")");
    disturbances.push_back(d);
  }
  return disturbances;
}

OperatorMode parseMode(const json& j, const std::string& path) {
  if (!j.is_string()) fail(path, std::string("expected a string, got ") + j.type_name());
  const std::string name = j.get<std::string>();
  for (OperatorMode mode : {OperatorMode::Manual, OperatorMode::Assist, OperatorMode::Tip,
                            OperatorMode::Auto})
    if (name == toString(mode)) return mode;
  fail(path, "unknown mode '" + name + "' (expected one of manual, assist, tip, auto)");
}

std::vector<OperatorEntry> parseOperator(const json& j, const std::string& path,
                                         double duration, bool has_goal) {
  if (!j.is_array()) fail(path, std::string("expected an array, got ") + j.type_name());
  if (j.empty()) fail(path, "must hold at least one entry (leave it out for auto mode)");
  std::vector<OperatorEntry> timeline;
  for (std::size_t i = 0; i < j.size(); ++i) {
    const std::string p = index(path, i);
    expectObject(j[i], p);
    refuseUnknownKeys(j[i], p, {"t", "mode", "axes", "enable", "heartbeat", "joystick", "joint_feedback", "resume"});
    OperatorEntry entry;
    entry.t = scenarioTime(required(j[i], "t", p), p + ".t", duration);
    // Invariant: timeline is sorted by t, so each entry holds until the next one.
    if (!timeline.empty() && entry.t < timeline.back().t)
      fail(p + ".t", "must not be earlier than " + index(path, i - 1) + ".t (" +
                         seconds(timeline.back().t) + ")");
    if (const json* mode = find(j[i], "mode")) {
      entry.mode = parseMode(*mode, p + ".mode");
      if (*entry.mode == OperatorMode::Auto && !has_goal)
        fail(p + ".mode", "'auto' drives to the goal, but " + kRoot + ".goal is missing");
    }
    if (const json* axes = find(j[i], "axes")) {
      entry.axes = numbers<5>(*axes, p + ".axes");
      for (std::size_t a = 0; a < 5; ++a)
        if (std::abs((*entry.axes)[a]) > 1) fail(index(p + ".axes", a), "must be in [-1, 1]");
    }
    if (const json* enable = find(j[i], "enable")) entry.enable = boolean(*enable, p + ".enable");
    if (const json* v = find(j[i], "heartbeat")) entry.heartbeat = boolean(*v, p + ".heartbeat");
    if (const json* v = find(j[i], "joystick")) entry.joystick = boolean(*v, p + ".joystick");
    if (const json* v = find(j[i], "joint_feedback")) entry.joint_feedback = boolean(*v, p + ".joint_feedback");
    if (const json* v = find(j[i], "resume")) {
      entry.resume = boolean(*v, p + ".resume");
      if (!entry.resume) fail(p + ".resume", "only true (the operator presses resume at t); leave it out otherwise");
    }
    timeline.push_back(entry);
  }
  return timeline;
}

// nlohmann::json keeps the last of repeated keys without a word; this parser callback
// refuses them instead. Invariant: frames_ are the containers enclosing the current
// token, outermost first; an object's `key` is the last key read in it, an array's
// `count` the number of its elements begun so far.
class DuplicateKeyCheck {
 public:
  void operator()(json::parse_event_t event, const json& parsed) {
    using Event = json::parse_event_t;
    switch (event) {
      case Event::object_start:
      case Event::array_start:
        beginElement();
        frames_.push_back({event == Event::object_start, {}, {}, 0});
        break;
      case Event::value: beginElement(); break;
      case Event::object_end:
      case Event::array_end: frames_.pop_back(); break;
      case Event::key: {
        Frame& frame = frames_.back();
        frame.key = parsed.get<std::string>();
        if (!frame.keys.insert(frame.key).second)
          throw ScenarioError("duplicate field '" + frame.key + "' in " + innermostPath());
        break;
      }
    }
  }

 private:
  struct Frame {
    bool is_object;
    std::set<std::string> keys;
    std::string key;
    std::size_t count;
  };

  void beginElement() {
    if (!frames_.empty() && !frames_.back().is_object) ++frames_.back().count;
  }

  // The path of the innermost container, named as parseScenario names it.
  std::string innermostPath() const {
    std::string path = kRoot;
    for (std::size_t i = 0; i + 1 < frames_.size(); ++i) {
      const Frame& f = frames_[i];
      if (!f.is_object) path = index(path, f.count - 1);
      else if (i == 0 && f.key == kScenePath) path = kScenePath;
      else path += "." + f.key;
    }
    return path;
  }

  std::vector<Frame> frames_;
};

// nlohmann's messages start with "[json.exception.parse_error.101] "; drop that tag.
std::string withoutExceptionTag(const char* what) {
  const std::string_view text(what);
  const auto end = text.find("] ");
  return std::string(text.rfind("[json.exception.", 0) == 0 && end != text.npos
                         ? text.substr(end + 2)
                         : text);
}

}  // namespace

Scenario parseScenario(const json& j) {
  expectObject(j, kRoot);
  refuseUnknownKeys(j, kRoot, {"name", "crane", "duration", "start", "goal", "scene",
                               "disturbances", "controller", "operator", "perception", "faults"});
  Scenario s;
  s.name = nonEmptyString(required(j, "name", kRoot), kRoot + ".name");
  s.crane_path = nonEmptyString(required(j, "crane", kRoot), kRoot + ".crane");
  s.duration = finiteNumber(required(j, "duration", kRoot), kRoot + ".duration");
  if (!(s.duration > 0)) fail(kRoot + ".duration", "must be > 0");
  if (s.duration > kMaxDuration)
    fail(kRoot + ".duration", "must be <= " + seconds(kMaxDuration));
  s.start = parseStart(required(j, "start", kRoot), kRoot + ".start");
  if (const json* goal = find(j, "goal")) s.goal_ee = parseGoal(*goal, kRoot + ".goal");
  if (const json* scene = find(j, "scene")) {
    try {
      s.scene = perception::parseScene(*scene, kScenePath);
    } catch (const perception::SceneError& e) {
      throw ScenarioError(e.what());
    }
  }
  if (const json* d = find(j, "disturbances"))
    s.disturbances = parseDisturbances(*d, kRoot + ".disturbances", s.duration);
  if (const json* controller = find(j, "controller")) {
    const std::string p = kRoot + ".controller";
    expectObject(*controller, p);
    refuseUnknownKeys(*controller, p, {"mpc", "collision"});
    if (const json* mpc = find(*controller, "mpc")) s.mpc = boolean(*mpc, p + ".mpc");
    if (const json* c = find(*controller, "collision")) s.collision = boolean(*c, p + ".collision");
  }
  if (const json* perception = find(j, "perception")) {
    const std::string p = kRoot + ".perception";
    expectObject(*perception, p);
    refuseUnknownKeys(*perception, p, {"unknown_policy"});
    if (const json* u = find(*perception, "unknown_policy")) {
      const std::string policy = nonEmptyString(*u, p + ".unknown_policy");
      if (policy == "free") s.unknown_policy = perception::UnknownPolicy::kFree;
      else if (policy == "occupied_within_reach") s.unknown_policy = perception::UnknownPolicy::kOccupiedWithinReach;
      else if (policy == "not_known_free") s.unknown_policy = perception::UnknownPolicy::kNotKnownFree;
      else fail(p + ".unknown_policy", "must be \"free\", \"occupied_within_reach\" or \"not_known_free\", got \"" + policy + "\"");
    }
  }
  if (const json* faults = find(j, "faults")) {
    try {
      s.faults = parseFaults(*faults, kRoot + ".faults", -1);  // sensor indices: checked against the crane's mounts
    } catch (const FaultError& e) {
      throw ScenarioError(e.what());
    }
    for (std::size_t i = 0; i < s.faults.size(); ++i) {
      if (s.faults[i].t > s.duration) fail(index(kRoot + ".faults", i) + ".t", "after the scenario's end (" + seconds(s.duration) + ")");
    }
  }
  if (const json* op = find(j, "operator")) {
    s.operator_timeline =
        parseOperator(*op, kRoot + ".operator", s.duration, s.goal_ee.has_value());
    s.has_operator = true;
  }
  return s;
}

Scenario loadScenarioFile(const std::string& file) {
  std::error_code ec;
  if (!std::filesystem::exists(file, ec)) throw ScenarioError(file + ": no such file");
  if (std::filesystem::is_directory(file, ec))
    throw ScenarioError(file + ": is a directory, not a scenario file");
  std::ifstream in(file, std::ios::binary);
  if (!in.is_open()) throw ScenarioError(file + ": cannot be opened for reading");
  std::ostringstream text;
  text << in.rdbuf();  // an empty file leaves text empty: reported as invalid JSON below
  if (in.bad()) throw ScenarioError(file + ": cannot be read");

  json j;
  try {
    DuplicateKeyCheck check;
    j = json::parse(text.str(), [&check](int, json::parse_event_t event, json& parsed) {
      check(event, parsed);
      return true;
    });
  } catch (const ScenarioError& e) {
    throw ScenarioError(file + ": " + e.what());
  } catch (const json::exception& e) {
    throw ScenarioError(file + ": invalid JSON: " + withoutExceptionTag(e.what()));
  }
  try {
    return parseScenario(j);
  } catch (const ScenarioError& e) {
    throw ScenarioError(file + ": " + e.what());
  }
}

}  // namespace craneassist::sim
