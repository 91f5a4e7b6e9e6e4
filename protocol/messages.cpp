#include "protocol/messages.hpp"

#include <charconv>
#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "protocol/embedded_schemas.hpp"
#include "protocol/schema_validator.hpp"

namespace craneassist::protocol {

using nlohmann::json;
using ojson = nlohmann::ordered_json;  // what the builders write: keys in the order of the schema

namespace {

template <class... F>
struct Overloaded : F... {
  using F::operator()...;
};
template <class... F>
Overloaded(F...) -> Overloaded<F...>;

constexpr std::string_view kClientTypes[] = {"hello",   "heartbeat", "joystick",  "goal",    "mode",  "stop",
                                             "resume",  "claim",     "release",   "subscribe", "disturb", "scene", "history"};
constexpr std::size_t kMaxNesting = 32;  // deeper than any message needs: refused before the schema

// ---- schemas ----------------------------------------------------------------------------

class Registry {
 public:
  Registry() {
    for (const auto& embedded : detail::embeddedSchemas()) {
      const std::string file = std::string(embedded.type) + ".schema.json";
      json document;
      try {
        document = json::parse(embedded.text);
      } catch (const json::parse_error& e) {
        throw std::invalid_argument("protocol/schema/" + file + ": not JSON: " + e.what());
      }
      schemas_.emplace(std::string(embedded.type), detail::CompiledSchema::compile(document, file));
    }
  }

  const detail::CompiledSchema* find(std::string_view type) const {
    const auto it = schemas_.find(type);
    return it == schemas_.end() ? nullptr : &it->second;
  }

 private:
  std::map<std::string, detail::CompiledSchema, std::less<>> schemas_;
};

// Built on first use; a schema that does not load throws here, on every call.
const Registry& registry() {
  static const Registry instance;
  return instance;
}

// ---- parsing ----------------------------------------------------------------------------

// What the parser noticed that JSON itself allows but a message must not have.
struct ParseFindings {
  std::optional<std::string> duplicate_key;
  bool too_deep = false;
};

// Parses with two checks on the way. Anything nested deeper than kMaxNesting is
// discarded as it is read (nlohmann's callback: a discarded subtree is lexed but never
// built), so a frame of deep brackets costs a linear scan, not a tree of its size.
json parseJson(std::string_view text, ParseFindings& findings) {
  std::vector<std::set<std::string, std::less<>>> open_objects;  // keys seen, per kept open object
  const json::parser_callback_t watch = [&](int depth, json::parse_event_t event, json& parsed) {
    const bool deep = static_cast<std::size_t>(depth) >= kMaxNesting;
    switch (event) {
      case json::parse_event_t::object_start:
      case json::parse_event_t::array_start:
        if (deep) {
          findings.too_deep = true;
          return false;  // its end is then never reported
        }
        if (event == json::parse_event_t::object_start) open_objects.emplace_back();
        break;
      case json::parse_event_t::object_end:
        open_objects.pop_back();
        break;
      case json::parse_event_t::key:
        // A key's depth counts its own object: keys of a discarded object lie deeper still.
        if (static_cast<std::size_t>(depth) <= kMaxNesting && !open_objects.empty() && !open_objects.back().insert(parsed.get<std::string>()).second &&
            !findings.duplicate_key)
          findings.duplicate_key = parsed.get<std::string>();
        break;
      default:
        break;
    }
    return true;
  };
  return json::parse(text.begin(), text.end(), watch);
}

// The frame's command id when it has one of valid form (as the schemas' command_id).
std::optional<std::string> readableId(const json& message) {
  const auto it = message.find("id");
  if (it == message.end() || !it->is_string()) return std::nullopt;
  const auto& id = it->get_ref<const std::string&>();
  if (id.empty() || id.size() > 64) return std::nullopt;
  for (const char c : id)
    if (c < 0x20 || c > 0x7E) return std::nullopt;
  return id;
}

std::string knownTypesText() {
  std::string text;
  for (const auto type : kClientTypes) text += (text.empty() ? "" : ", ") + std::string(type);
  return text;
}

Pose toPose(const json& j) {
  return Pose{j.at("x").get<double>(), j.at("y").get<double>(), j.at("z").get<double>(), j.at("yaw").get<double>()};
}

std::array<double, 3> toVector3(const json& j) { return {j.at(0).get<double>(), j.at(1).get<double>(), j.at(2).get<double>()}; }

// The typed value of a message that conforms to its schema.
ClientMessage toClientMessage(const std::string& type, const json& j) {
  const auto id = [&] { return j.at("id").get<std::string>(); };
  if (type == "hello") {
    Hello hello;
    hello.role = j.at("role") == "operator" ? Role::kOperator : Role::kViewer;
    hello.token = j.at("token").get<std::string>();
    hello.client = j.value("client", std::string());
    if (j.contains("protocol")) hello.protocol = static_cast<int>(j.at("protocol").get<double>());
    return hello;
  }
  if (type == "heartbeat") return Heartbeat{};
  if (type == "joystick") {
    Joystick js;
    for (std::size_t i = 0; i < js.axes.size(); ++i) js.axes[i] = j.at("axes").at(i).get<double>();
    js.enable = j.at("enable").get<bool>();
    return js;
  }
  if (type == "goal") return Goal{id(), toPose(j.at("pose"))};
  if (type == "mode") return ModeRequest{id(), j.at("mode").get<std::string>()};
  if (type == "stop") return Stop{id()};
  if (type == "resume") return Resume{id()};
  if (type == "claim") return Claim{id()};
  if (type == "release") return Release{id()};
  if (type == "subscribe") {
    Subscribe subscribe{id(), {}};
    for (const auto& [name, settings] : j.at("streams").items()) {
      StreamRequest stream;
      stream.name = name;
      stream.rate_hz = settings.at("rate_hz").get<double>();
      if (settings.contains("z")) stream.z = settings.at("z").get<double>();
      if (settings.contains("radius")) stream.radius = settings.at("radius").get<double>();
      subscribe.streams.push_back(std::move(stream));
    }
    return subscribe;
  }
  if (type == "history") return History{id(), j.contains("limit") ? j.at("limit").get<int>() : 200};
  if (type == "disturb") return Disturb{id(), toVector3(j.at("force")), j.at("duration").get<double>()};
  if (type == "scene") {
    SceneEdit edit;
    edit.id = id();
    const std::string op = j.at("op").get<std::string>();
    if (op == "add") {
      edit.op = SceneEdit::Op::kAdd;
      if (j.contains("box")) {
        const json& b = j.at("box");
        edit.object = SceneBox{toVector3(b.at("center")), toVector3(b.at("size")), b.value("yaw", 0.0)};
      } else {
        const json& c = j.at("cylinder");
        edit.object = SceneCylinder{toVector3(c.at("base")), c.at("radius").get<double>(), c.at("height").get<double>()};
      }
    } else if (op == "remove") {
      edit.op = SceneEdit::Op::kRemove;
      edit.object_id = j.at("object_id").get<std::string>();
    } else {
      edit.op = SceneEdit::Op::kClear;
    }
    return edit;
  }
  // Unreachable: only the types of kClientTypes get here.
  throw std::logic_error("protocol: no conversion for message type " + type);
}

// ---- serialising ------------------------------------------------------------------------

// Non-finite numbers are never sent: null where the schema allows it (nullable()), else the
// builder refuses with std::invalid_argument naming the field (finite()).
double finite(double x, const char* field) {
  if (!std::isfinite(x)) throw std::invalid_argument(std::string("protocol: ") + field + " is not finite");
  return x;
}
double finite(double x, const char* field, std::size_t index) {
  if (!std::isfinite(x))
    throw std::invalid_argument(std::string("protocol: ") + field + "[" + std::to_string(index) + "] is not finite");
  return x;
}
ojson nullable(double x) { return std::isfinite(x) ? ojson(x) : ojson(nullptr); }

// The double that prints as the float's shortest decimal form (0.1f as 0.1, not 0.100000001).
double shortestDouble(float f) {
  char buffer[32];
  const auto printed = std::to_chars(buffer, buffer + sizeof buffer, f);
  double d = f;
  std::from_chars(buffer, printed.ptr, d);
  return d;
}

template <std::size_t N>
ojson numbers(const std::array<double, N>& values, const char* field) {
  ojson out = ojson::array();
  for (std::size_t i = 0; i < N; ++i) out.push_back(finite(values[i], field, i));
  return out;
}

ojson poseJson(const Pose& p, const char* field) {
  const std::string f(field);
  return ojson{{"x", finite(p.x, (f + ".x").c_str())},
              {"y", finite(p.y, (f + ".y").c_str())},
              {"z", finite(p.z, (f + ".z").c_str())},
              {"yaw", finite(p.yaw, (f + ".yaw").c_str())}};
}

ojson framesJson(const std::vector<Frame>& frames, const char* field) {
  ojson out = ojson::array();
  for (const Frame& frame : frames) {
    ojson points = ojson::array();
    for (const Point& p : frame.points) points.push_back(numbers(p, field));
    out.push_back(ojson{{"t", finite(frame.t, field)}, {"points", std::move(points)}});
  }
  return out;
}

// Compact, keys in the order written ("type" first); invalid UTF-8 in a string (a name from a config file) becomes U+FFFD instead of
// an exception.
std::string dump(const ojson& j) { return j.dump(-1, ' ', false, ojson::error_handler_t::replace); }

}  // namespace

// ---- client -> server -------------------------------------------------------------------

const char* toString(Role r) { return r == Role::kOperator ? "operator" : "viewer"; }

const char* typeName(const ClientMessage& m) {
  return std::visit(Overloaded{
                        [](const Hello&) { return "hello"; },
                        [](const Heartbeat&) { return "heartbeat"; },
                        [](const Joystick&) { return "joystick"; },
                        [](const Goal&) { return "goal"; },
                        [](const ModeRequest&) { return "mode"; },
                        [](const Stop&) { return "stop"; },
                        [](const Resume&) { return "resume"; },
                        [](const Claim&) { return "claim"; },
                        [](const Release&) { return "release"; },
                        [](const Subscribe&) { return "subscribe"; },
                        [](const History&) { return "history"; },
                        [](const Disturb&) { return "disturb"; },
                        [](const SceneEdit&) { return "scene"; },
                    },
                    m);
}

std::string commandId(const ClientMessage& m) {
  return std::visit(Overloaded{
                        [](const Hello&) { return std::string(); },
                        [](const Heartbeat&) { return std::string(); },
                        [](const Joystick&) { return std::string(); },
                        [](const auto& command) { return command.id; },
                    },
                    m);
}

bool isCommand(const ClientMessage& m) {
  return !std::holds_alternative<Hello>(m) && !std::holds_alternative<Heartbeat>(m) &&
         !std::holds_alternative<Joystick>(m) && !std::holds_alternative<Subscribe>(m) &&
         !std::holds_alternative<History>(m);
}

ParseResult parseClientMessage(std::string_view text) {
  if (text.empty()) return ParseError{"bad_json", "not JSON: the frame is empty", std::nullopt};
  ParseFindings findings;
  json message;
  try {
    message = parseJson(text, findings);
  } catch (const json::exception& e) {
    // parse_error: "[json.exception.parse_error.101] parse error at line 1, column 5: ...";
    // out_of_range.406: "[json.exception.out_of_range.406] number overflow parsing '1e400'".
    std::string what = e.what();
    if (const auto end = what.find("] "); end != std::string::npos) what.erase(0, end + 2);
    return ParseError{"bad_json", "not JSON: " + what, std::nullopt};
  }
  if (!message.is_object()) {
    return ParseError{"bad_message", std::string("message: must be a JSON object, not ") +
                                         (message.is_array() ? "an array" : message.type_name()),
                      std::nullopt};
  }
  const auto id = readableId(message);
  const auto refuse = [&](std::string code, std::string text) -> ParseResult {
    return ParseError{std::move(code), std::move(text), id};
  };
  if (findings.too_deep) return refuse("bad_message", "message: nested deeper than " + std::to_string(kMaxNesting) + " levels");
  if (findings.duplicate_key)
    return refuse("bad_message", *findings.duplicate_key + ": appears twice in one object (duplicate key)");

  const auto type_it = message.find("type");
  if (type_it == message.end()) return refuse("bad_message", "type: is required");
  if (!type_it->is_string()) return refuse("bad_message", "type: must be a string");
  const std::string type = type_it->get<std::string>();
  bool known = false;
  for (const auto client_type : kClientTypes) known = known || type == client_type;
  if (!known) {
    return refuse("unknown_type", "type: unknown message type \"" + std::string(type.substr(0, 64)) +
                                      "\"; a client sends one of " + knownTypesText());
  }
  const detail::CompiledSchema* schema = registry().find(type);
  if (!schema) throw std::logic_error("protocol: no schema for client message type " + type);
  if (std::string problem = schema->validate(message); !problem.empty()) return refuse("bad_message", problem);
  try {
    return toClientMessage(type, message);
  } catch (const json::exception& e) {  // a schema that lets through what the conversion cannot read: a bug here
    return refuse("bad_message", std::string("message: conforms to the schema but could not be read: ") + e.what());
  }
}

// ---- server -> client -------------------------------------------------------------------

std::string welcomeJson(const Welcome& w) {
  const CraneDescription& c = w.crane;
  ojson joints = ojson::array();
  for (const JointDescription& joint : c.joints) {
    joints.push_back(ojson{{"name", joint.name},
                          {"unit", joint.unit},
                          {"actuated", joint.actuated},
                          {"min", finite(joint.min, "welcome.crane.joints.min")},
                          {"max", finite(joint.max, "welcome.crane.joints.max")},
                          {"max_velocity", finite(joint.max_velocity, "welcome.crane.joints.max_velocity")}});
  }
  ojson crane{{"name", c.name},
             {"joints", std::move(joints)},
             {"links", c.links},
             {"skeleton_points", c.skeleton_points},
             {"boom_length", finite(c.boom_length, "welcome.crane.boom_length")},
             {"arm_length", finite(c.arm_length, "welcome.crane.arm_length")},
             {"rotator_offset", finite(c.rotator_offset, "welcome.crane.rotator_offset")},
             {"boom_pivot", numbers(c.boom_pivot, "welcome.crane.boom_pivot")},
             {"boom_radius", finite(c.boom_radius, "welcome.crane.boom_radius")},
             {"arm_radius", finite(c.arm_radius, "welcome.crane.arm_radius")},
             {"telescope_radius", finite(c.telescope_radius, "welcome.crane.telescope_radius")},
             {"reach", finite(c.reach, "welcome.crane.reach")}};
  return dump(ojson{{"type", "welcome"},
                   {"protocol", kVersion},
                   {"session", w.session},
                   {"role", toString(w.role)},
                   {"backend", w.backend},
                   {"server", w.server},
                   {"authority", w.authority},
                   {"authority_holder", w.authority_holder},
                   {"modes", w.modes},
                   {"streams", w.streams},
                   {"heartbeat_period", finite(w.heartbeat_period, "welcome.heartbeat_period")},
                   {"status_rate_hz", finite(w.status_rate_hz, "welcome.status_rate_hz")},
                   {"crane", std::move(crane)}});
}

std::string ackJson(const std::string& id, const std::optional<ErrorInfo>& error) {
  ojson ack{{"type", "ack"}, {"id", id}, {"ok", !error.has_value()}};
  if (error) ack["error"] = ojson{{"code", error->code}, {"message", error->message}};
  return dump(ack);
}

std::string errorJson(const ErrorInfo& e) { return dump(ojson{{"type", "error"}, {"code", e.code}, {"message", e.message}}); }

std::string statusJson(const Status& s) {
  ojson stop_reason = nullptr;
  if (s.stop_reason) stop_reason = ojson{{"code", s.stop_reason->code}, {"text", s.stop_reason->text}};
  ojson lidars = ojson::array();
  for (const LidarLinkStatus& l : s.lidars) {
    lidars.push_back(ojson{{"name", l.name},
                           {"state", l.state},
                           {"age", l.age ? ojson(finite(std::max(0.0, *l.age), "status.lidars.age")) : ojson(nullptr)},
                           {"packets", l.packets},
                           {"lost", l.lost},
                           {"corrupt", l.corrupt},
                           {"foreign", l.foreign},
                           {"reordered", l.reordered},
                           {"device_status", l.device_status}});
  }
  return dump(ojson{{"type", "status"},
                   {"seq", s.seq},
                   {"time", finite(s.time, "status.time")},
                   {"state", s.state},
                   {"mode", s.mode},
                   {"stop_reason", std::move(stop_reason)},
                   {"q", numbers(s.q, "status.q")},
                   {"qd", numbers(s.qd, "status.qd")},
                   {"gripper", poseJson(s.gripper, "status.gripper")},
                   {"sway_angles", numbers(s.sway_angles, "status.sway_angles")},
                   {"sway_rates", numbers(s.sway_rates, "status.sway_rates")},
                   {"clearance", numbers(s.clearance, "status.clearance")},
                   {"solve_ms", finite(s.solve_ms, "status.solve_ms")},
                   {"iterations", s.iterations},
                   {"solver_status", s.solver_status},
                   {"progress", finite(s.progress, "status.progress")},
                   {"eta", nullable(s.eta)},
                   {"progress_rate", finite(s.progress_rate, "status.progress_rate")},
                   {"gate", s.gate ? ojson(finite(std::clamp(*s.gate, 0.0, 1.0), "status.gate")) : ojson(nullptr)},
                   {"gate_link", s.gate_link.empty() ? ojson(nullptr) : ojson(s.gate_link)},
                   {"gate_reason", s.gate_reason.empty() ? ojson(nullptr) : ojson(s.gate_reason)},
                   {"plan_provisional", s.plan_provisional},
                   {"looks", s.looks},
                   {"goal", s.goal ? poseJson(*s.goal, "status.goal") : ojson(nullptr)},
                   {"authority_holder", s.authority_holder},
                   {"loop_period_ms", finite(s.loop_period_ms, "status.loop_period_ms")},
                   {"loop_jitter_ms", finite(s.loop_jitter_ms, "status.loop_jitter_ms")},
                   {"loop_overruns", s.loop_overruns},
                   {"map_age", nullable(s.map_age)},
                   {"map_version", s.map_version},
                   {"lidars", std::move(lidars)}});
}

std::string referenceJson(const Reference& r) {
  return dump(ojson{{"type", "reference"},
                   {"plan_id", r.plan_id},
                   {"duration", finite(r.duration, "reference.duration")},
                   {"goal", poseJson(r.goal, "reference.goal")},
                   {"frames", framesJson(r.frames, "reference.frames")}});
}

std::string horizonJson(const Horizon& h) {
  return dump(ojson{{"type", "horizon"},
                   {"time", finite(h.time, "horizon.time")},
                   {"frames", framesJson(h.frames, "horizon.frames")},
                   {"min_clearance", numbers(h.min_clearance, "horizon.min_clearance")}});
}

std::string mapJson(const MapVoxels& m) {
  ojson voxels = ojson::array();
  for (const auto& centre : m.centres) {
    ojson v = ojson::array();
    for (std::size_t i = 0; i < 3; ++i) v.push_back(finite(shortestDouble(centre[i]), "map.voxels", i));
    voxels.push_back(std::move(v));
  }
  return dump(ojson{{"type", "map"},
                   {"version", m.version},
                   {"stamp", finite(m.stamp, "map.stamp")},
                   {"resolution", finite(m.resolution, "map.resolution")},
                   {"voxels", std::move(voxels)},
                   {"truncated", m.truncated}});
}

std::string eventJson(const Event& e) {
  return dump(ojson{{"type", "event"},
                   {"time", finite(e.time, "event.time")},
                   {"kind", e.kind},
                   {"text", e.text},
                   {"code", e.code},
                   {"session", e.session}});
}

std::string eventHistoryJson(const EventHistory& h) {
  ojson events = ojson::array();
  for (const HistoryEvent& e : h.events) {
    events.push_back(ojson{{"utc", finite(e.utc, "event_history.events.utc")},
                           {"time", finite(e.time, "event_history.events.time")},
                           {"this_run", e.this_run},
                           {"kind", e.kind},
                           {"text", e.text},
                           {"code", e.code},
                           {"session", e.session}});
  }
  return dump(ojson{{"type", "event_history"}, {"id", h.id}, {"events", std::move(events)}, {"more", h.more}, {"error", h.error}});
}

// ---- schemas ----------------------------------------------------------------------------

std::string_view schemaText(std::string_view type) {
  for (const auto& embedded : detail::embeddedSchemas())
    if (embedded.type == type) return embedded.text;
  return {};
}

std::string validate(const nlohmann::json& message, std::string_view type) {
  const detail::CompiledSchema* schema = registry().find(type);
  if (!schema) return "type: no schema for message type \"" + std::string(type) + "\"";
  return schema->validate(message);
}

}  // namespace craneassist::protocol
