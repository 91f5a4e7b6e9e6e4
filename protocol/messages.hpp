// The WebSocket protocol's messages as C++ values, and their (de)serialisation.
//
// Every message has a JSON Schema in protocol/schema/ (one file per message type); the
// schema files are compiled into the library, and parseClientMessage() validates each
// incoming text frame against its type's schema before turning it into a typed value, so
// the schema is the contract and this code never sees a shape the schema refuses.
// Server messages are built from plain structs; the tests validate every builder's output
// against its schema (here and with an independent validator, ajv).
//
// Units: SI and radians; times are seconds on the server's monotonic clock unless named.
// protocol/README.md documents each message, the streams and the binary edf_slice frame.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include <nlohmann/json_fwd.hpp>

namespace craneassist::protocol {

// Bumped on any change a client could notice; the server sends it in `welcome`, and a
// `hello` that names another major version is refused (`unsupported_protocol`).
inline constexpr int kVersion = 1;

// ---- client -> server -------------------------------------------------------------------

enum class Role { kOperator, kViewer };
const char* toString(Role r);

struct Pose {
  double x = 0, y = 0, z = 0, yaw = 0;  // grapple centre in the world frame (m), gripper yaw (rad)
};

// First message of every connection.
struct Hello {
  Role role = Role::kViewer;
  std::string token;
  std::string client;             // optional free text ("cab tablet 2"), shown to other operators
  std::optional<int> protocol;    // the client's protocol version, when it says
};
struct Heartbeat {};
// The simulated crane's joystick (no id, no ack: a stream like the heartbeat).
struct Joystick {
  std::array<double, 5> axes{};  // [-1, 1]
  bool enable = false;
};
// Commands: each carries an id (1..64 printable characters) and gets exactly one ack.
struct Goal {
  std::string id;
  Pose pose;
};
struct ModeRequest {
  std::string id;
  std::string mode;  // manual | assist | tip | auto (the schema's enum)
};
struct Stop {
  std::string id;
};
struct Resume {
  std::string id;
};
struct Claim {  // take command authority when nobody holds it
  std::string id;
};
struct Release {  // give command authority back
  std::string id;
};
// One stream of a subscription; rate_hz 0 ends it. Streams: status, reference, horizon,
// map, edf_slice (events are always sent).
struct StreamRequest {
  std::string name;
  double rate_hz = 0;
  std::optional<double> z;       // edf_slice: height of the slice, m
  std::optional<double> radius;  // map: voxels within this horizontal radius of the column, m
};
struct Subscribe {  // not a command: viewers may subscribe; it is acked like one
  std::string id;
  std::vector<StreamRequest> streams;
};
// The events recorded before this session's welcome (the black box); viewers may ask.
struct History {  // not a command; acked like one, answered by one event_history
  std::string id;
  int limit = 200;  // [1, 500]
};
// Simulated backend only.
struct Disturb {  // a pull on the gripper
  std::string id;
  std::array<double, 3> force{};  // N, world frame
  double duration = 0;            // s, (0, 5]
};
struct SceneBox {
  std::array<double, 3> center{}, size{};  // m, full edge lengths
  double yaw = 0;
};
struct SceneCylinder {
  std::array<double, 3> base{};  // centre of the bottom disc, m
  double radius = 0, height = 0;
};
struct SceneEdit {
  enum class Op { kAdd, kRemove, kClear };
  std::string id;
  Op op = Op::kAdd;
  std::variant<std::monostate, SceneBox, SceneCylinder> object;  // with kAdd
  std::string object_id;                                          // with kRemove
};

using ClientMessage = std::variant<Hello, Heartbeat, Joystick, Goal, ModeRequest, Stop, Resume, Claim, Release,
                                   Subscribe, Disturb, SceneEdit, History>;

// The type name as on the wire ("hello", "goal", ...).
const char* typeName(const ClientMessage& m);
// The command id, empty for hello, heartbeat and joystick.
std::string commandId(const ClientMessage& m);
// True for messages that need command authority (goal, mode, stop, resume, claim,
// release, disturb, scene): a viewer's are refused with `forbidden`.
bool isCommand(const ClientMessage& m);

// Why an incoming frame was refused. `code`: bad_json (not JSON), bad_message (JSON that
// does not follow the schema; `message` names the field path and the problem), unknown_type.
// `id` is the frame's command id when it had a readable one, so the refusal can be an ack.
struct ParseError {
  std::string code;
  std::string message;
  std::optional<std::string> id;
};
using ParseResult = std::variant<ClientMessage, ParseError>;
ParseResult parseClientMessage(std::string_view text);

// ---- server -> client -------------------------------------------------------------------

struct ErrorInfo {
  std::string code;     // refusal codes: protocol/README.md's table
  std::string message;  // a sentence for a person
};

struct JointDescription {
  std::string name;
  std::string unit;             // rad | m
  bool actuated = true;
  double min = 0, max = 0;      // limits (stops of the universal joint for the sway angles)
  double max_velocity = 0;      // 0 for the passive joints
};
struct CraneDescription {
  std::string name;
  std::vector<JointDescription> joints;          // joint-vector order
  std::vector<std::string> links;                // boom, arm, gripper (clearance order)
  std::vector<std::string> skeleton_points;      // names of the points in every `points` array
  // Geometry for drawing: lengths (m) and radii of the links' collision spheres.
  double boom_length = 0, arm_length = 0, rotator_offset = 0;
  std::array<double, 3> boom_pivot{};            // in the column frame
  double boom_radius = 0, arm_radius = 0, telescope_radius = 0;
  double reach = 0;                              // horizontal reach at full extension, m
};
struct Welcome {
  std::string session;
  Role role = Role::kViewer;
  std::string backend;                 // sim | crane
  std::string server;                  // "craneassist 0.1.0"
  bool authority = false;              // this session holds command authority
  std::string authority_holder;        // who does (empty: nobody)
  std::vector<std::string> modes;      // modes the server offers now
  std::vector<std::string> streams;    // streams one may subscribe to
  double heartbeat_period = 0.2;       // s, the operator's heartbeat at least this often
  double status_rate_hz = 10;
  CraneDescription crane;
};

struct StopReasonInfo {
  std::string code, text;
};
// One live LiDAR's link (crane backend), as the status tells it.
struct LidarLinkStatus {
  std::string name;             // its crane.json mount
  std::string state;            // searching | handshaking | connected | sampling
  std::optional<double> age;    // s since its last cloud; none: no cloud yet
  std::uint64_t packets = 0, lost = 0, corrupt = 0, foreign = 0, reordered = 0;
  std::string device_status;    // the device's word on itself; "" = all normal
};

struct Status {
  std::uint64_t seq = 0;
  double time = 0;
  std::string state;                   // idle | planning | moving | stopping | stopped | reached | fault
  std::string mode;                    // auto | ...
  std::optional<StopReasonInfo> stop_reason;
  std::array<double, 7> q{}, qd{};
  Pose gripper;
  std::array<double, 2> sway_angles{}, sway_rates{};  // rad, rad/s (relative to hanging at rest)
  std::array<double, 3> clearance{};   // boom, arm, gripper on the distance field now, m (capped at its range)
  // MPC of this cycle
  double solve_ms = 0;
  int iterations = 0;
  std::string solver_status;
  double progress = 0, eta = 0, progress_rate = 0;
  std::optional<double> gate;          // joystick modes while driving: [0, 1] let through
  std::string gate_link;               // boom | arm | gripper | "" (none known)
  std::string gate_reason;             // obstacle | unobserved | "" (with gate_link: what holds it back)
  bool plan_provisional = false;       // auto: the plan passes through space not yet seen
  int looks = 0;                       // auto: plans made again from the border of unobserved space
  std::optional<Pose> goal;
  std::string authority_holder;        // empty: nobody
  // The control loop's deadline monitor.
  double loop_period_ms = 0, loop_jitter_ms = 0;
  std::uint64_t loop_overruns = 0;
  double map_age = 0;                  // s since the field's data was taken
  std::uint64_t map_version = 0;
  std::vector<LidarLinkStatus> lidars;  // live LiDARs (none on the simulated crane)
};

using Point = std::array<double, 3>;
// A set of skeleton points (welcome's skeleton_points order) at one time.
struct Frame {
  double t = 0;            // s from the plan's (or horizon's) start
  std::vector<Point> points;
};
struct Reference {  // the global plan
  std::uint64_t plan_id = 0;
  double duration = 0;
  Pose goal;
  std::vector<Frame> frames;
};
struct Horizon {  // the MPC's prediction
  double time = 0;
  std::vector<Frame> frames;
  std::array<double, 3> min_clearance{};  // predicted, boom, arm, gripper, m
};
struct MapVoxels {  // occupied voxels near the crane
  std::uint64_t version = 0;
  double stamp = 0;
  double resolution = 0;
  std::vector<std::array<float, 3>> centres;
  bool truncated = false;  // more voxels than the message limit
};
struct Event {
  double time = 0;
  std::string kind;   // state | stop | mode | command | refusal | authority | connection | plan
  std::string text;   // a sentence for a person
  std::string code;   // a stop reason or refusal code, may be empty
  std::string session;  // who caused it, may be empty
};

// Each builder returns one compact text frame, keys in the order of protocol/README.md
// ("type" first). Non-finite numbers are never written: status.eta and status.map_age become
// null; a NaN or infinity anywhere else makes the builder throw std::invalid_argument naming
// the field ("protocol: status.q[3] is not finite").
std::string welcomeJson(const Welcome& w);
std::string ackJson(const std::string& id, const std::optional<ErrorInfo>& error = std::nullopt);
std::string errorJson(const ErrorInfo& e);  // a refusal without a command id (bad frame, hello)
std::string statusJson(const Status& s);
std::string referenceJson(const Reference& r);
std::string horizonJson(const Horizon& h);
std::string mapJson(const MapVoxels& m);
std::string eventJson(const Event& e);

// The answer to a history request (event_history): events from the black box.
struct HistoryEvent {
  double utc = 0;       // s since 1970 UTC
  double time = 0;      // that run's service clock, s
  bool this_run = false;
  std::string kind;     // an Event kind, or service (started, stopped)
  std::string text, code, session;
};
struct EventHistory {
  std::string id;
  std::vector<HistoryEvent> events;  // oldest first
  bool more = false;                 // older events were left out by the limit
  std::string error;                 // why it is incomplete, empty when it is not
};
std::string eventHistoryJson(const EventHistory& h);

// The binary edf_slice frame (protocol/README.md): a horizontal slice of the distance
// field, each cell quantised to one byte (0 = contact, 255 = max_distance or more).
struct EdfSlice {
  std::uint64_t version = 0;
  double stamp = 0;
  float z = 0;                 // m
  float x0 = 0, y0 = 0;        // centre of cell (0, 0), m
  float resolution = 0;        // m
  float max_distance = 0;      // m, the value of byte 255
  std::uint32_t nx = 0, ny = 0;
  std::vector<std::uint8_t> cells;  // nx * ny, x fastest
  // Empty, or nx * ny, x fastest: 1 where the cell is unobserved (not known free and not
  // occupied: never seen by a sensor nor swept by the crane), 0 elsewhere. Carried when the
  // server's map knows what has been seen (perception policy not_known_free).
  std::vector<std::uint8_t> unobserved;
};
std::string encodeEdfSlice(const EdfSlice& s);
// Throws std::invalid_argument naming the problem (short frame, wrong magic or version).
EdfSlice decodeEdfSlice(std::string_view bytes);

// For the tests and the README's tool: the schema text of a message type, empty if none.
std::string_view schemaText(std::string_view type);
// Validates a JSON value against a message type's schema; returns an empty string when it
// conforms, else "field path: problem".
std::string validate(const nlohmann::json& message, std::string_view type);

}  // namespace craneassist::protocol
