#include "server/recording.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <stdexcept>

#include <sys/resource.h>
#include <unistd.h>

#include <nlohmann/json.hpp>

#include "perception/point_cloud.hpp"
#include "perception/stopwatch.hpp"
#include "server/field_slice.hpp"

namespace craneassist::server {

namespace {

using ojson = nlohmann::ordered_json;

// The parts the schemas below share: a time, a pose, a packed field (Foxglove's shapes).
constexpr const char* kTimeSchema =
    R"({"type":"object","description":"UTC","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}},"required":["sec","nsec"]})";
constexpr const char* kVector3Schema =
    R"({"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}},"required":["x","y","z"]})";
constexpr const char* kQuaternionSchema =
    R"({"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}},"required":["x","y","z","w"]})";
constexpr const char* kFieldSchema =
    R"({"type":"object","properties":{"name":{"type":"string"},"offset":{"type":"integer","minimum":0},"type":{"type":"integer","description":"1 UINT8, 2 INT8, 3 UINT16, 4 INT16, 5 UINT32, 6 INT32, 7 FLOAT32, 8 FLOAT64","minimum":0,"maximum":8}},"required":["name","offset","type"]})";

nlohmann::json part(const char* text) { return nlohmann::json::parse(text); }

nlohmann::json poseSchema() {
  return {{"type", "object"},
          {"properties", {{"position", part(kVector3Schema)}, {"orientation", part(kQuaternionSchema)}}},
          {"required", {"position", "orientation"}}};
}

std::string jointStateSchema() {
  nlohmann::json s = {
      {"title", "craneassist.JointState"},
      {"description", "The crane's joints at one control cycle, in the welcome's joint order (rad; the telescope m)."},
      {"type", "object"},
      {"properties",
       {{"timestamp", part(kTimeSchema)},
        {"name", {{"type", "array"}, {"items", {{"type", "string"}}}}},
        {"position", {{"type", "array"}, {"items", {{"type", "number"}}}, {"description", "rad, m"}}},
        {"velocity", {{"type", "array"}, {"items", {{"type", "number"}}}, {"description", "rad/s, m/s"}}}}},
      {"required", {"timestamp", "name", "position", "velocity"}}};
  return s.dump();
}

std::string commandSchema() {
  nlohmann::json s = {
      {"title", "craneassist.Command"},
      {"description", "A command frame as the service received it, with who sent it and the answer it got."},
      {"type", "object"},
      {"properties",
       {{"timestamp", part(kTimeSchema)},
        {"session", {{"type", "string"}}},
        {"role", {{"type", "string"}, {"description", "operator | viewer | \"\" (before hello)"}}},
        {"id", {{"type", "string"}, {"description", "the command id, \"\" when it had none"}}},
        {"frame", {{"type", "string"}, {"description", "the text frame as received, at most 4 KiB"}}},
        {"ok", {{"type", "boolean"}}},
        {"code", {{"type", "string"}, {"description", "the refusal code, \"\" when accepted"}}},
        {"message", {{"type", "string"}}}}},
      {"required", {"timestamp", "session", "role", "id", "frame", "ok", "code", "message"}}};
  return s.dump();
}

std::string pointCloudSchema() {
  nlohmann::json s = {
      {"title", "foxglove.PointCloud"},
      {"description", "Every sensor's returns of one perception step, world frame, float32 x, y, z per point."},
      {"type", "object"},
      {"properties",
       {{"timestamp", part(kTimeSchema)},
        {"frame_id", {{"type", "string"}}},
        {"pose", poseSchema()},
        {"point_stride", {{"type", "integer"}, {"minimum", 0}}},
        {"fields", {{"type", "array"}, {"items", part(kFieldSchema)}}},
        {"data", {{"type", "string"}, {"contentEncoding", "base64"}}}}},
      {"required", {"timestamp", "frame_id", "pose", "point_stride", "fields", "data"}}};
  return s.dump();
}

std::string gridSchema() {
  nlohmann::json s = {
      {"title", "foxglove.Grid"},
      {"description",
       "A horizontal slice of the distance field: per cell distance_mm (uint16, the distance to the nearest "
       "obstacle in mm, capped at the field's range) and unobserved (uint8: 1 where neither a sensor nor the "
       "crane's sweep has vouched for the space, else 0)."},
      {"type", "object"},
      {"properties",
       {{"timestamp", part(kTimeSchema)},
        {"frame_id", {{"type", "string"}}},
        {"pose", poseSchema()},
        {"column_count", {{"type", "integer"}, {"minimum", 0}}},
        {"cell_size", {{"type", "object"}, {"properties", {{"x", {{"type", "number"}}}, {"y", {{"type", "number"}}}}}, {"required", {"x", "y"}}}},
        {"row_stride", {{"type", "integer"}, {"minimum", 0}}},
        {"cell_stride", {{"type", "integer"}, {"minimum", 0}}},
        {"fields", {{"type", "array"}, {"items", part(kFieldSchema)}}},
        {"data", {{"type", "string"}, {"contentEncoding", "base64"}}}}},
      {"required", {"timestamp", "frame_id", "pose", "column_count", "cell_size", "row_stride", "cell_stride", "fields", "data"}}};
  return s.dump();
}

record::ChannelSpec protocolChannel(const char* topic, const char* type) {
  const std::string_view text = protocol::schemaText(type);
  if (text.empty()) throw std::logic_error(std::string("recording: no protocol schema for ") + type);
  return {topic, std::string("craneassist.").append(type), std::string(text), "json", "jsonschema", {}};
}

ojson stampOf(double utc) {
  const double sec = std::floor(std::max(utc, 0.0));
  const auto nsec = std::min<std::int64_t>(std::llround((std::max(utc, 0.0) - sec) * 1e9), 999999999);
  return ojson{{"sec", static_cast<std::int64_t>(sec)}, {"nsec", nsec}};
}

ojson identityPose(double x, double y, double z) {
  return ojson{{"position", {{"x", x}, {"y", y}, {"z", z}}}, {"orientation", {{"x", 0}, {"y", 0}, {"z", 0}, {"w", 1}}}};
}

// A recording yields to everything else of the service: its encoder and writer threads run
// at nice 10 (the network, perception and control threads at 0 or real-time).
constexpr int kNice = 10;
record::RecorderConfig withNice(record::RecorderConfig c) {
  c.nice = kNice;
  return c;
}

std::uint64_t toNs(double utc) { return static_cast<std::uint64_t>(std::llround(std::max(utc, 0.0) * 1e9)); }

}  // namespace

std::string base64(std::string_view bytes) {
  static constexpr char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  std::size_t i = 0;
  for (; i + 2 < bytes.size(); i += 3) {
    const std::uint32_t v = (std::uint32_t{static_cast<unsigned char>(bytes[i])} << 16) |
                            (std::uint32_t{static_cast<unsigned char>(bytes[i + 1])} << 8) |
                            static_cast<unsigned char>(bytes[i + 2]);
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += kAlphabet[(v >> 6) & 63];
    out += kAlphabet[v & 63];
  }
  if (const std::size_t rest = bytes.size() - i; rest > 0) {
    std::uint32_t v = std::uint32_t{static_cast<unsigned char>(bytes[i])} << 16;
    if (rest == 2) v |= std::uint32_t{static_cast<unsigned char>(bytes[i + 1])} << 8;
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += rest == 2 ? kAlphabet[(v >> 6) & 63] : '=';
    out += '=';
  }
  return out;
}

const char* Recording::topic(Channel c) {
  static const char* const kTopics[] = {"/joint_states", "/status",    "/events",       "/commands",
                                        "/horizon",      "/reference", "/lidar/points", "/edf_slice"};
  return kTopics[c];
}

std::vector<record::ChannelSpec> Recording::channels() {
  std::vector<record::ChannelSpec> c(kChannels);
  c[kJointStates] = {topic(kJointStates), "craneassist.JointState", jointStateSchema(), "json", "jsonschema", {}};
  c[kStatus] = protocolChannel(topic(kStatus), "status");
  c[kEvents] = protocolChannel(topic(kEvents), "event");
  c[kCommands] = {topic(kCommands), "craneassist.Command", commandSchema(), "json", "jsonschema", {}};
  c[kHorizon] = protocolChannel(topic(kHorizon), "horizon");
  c[kReference] = protocolChannel(topic(kReference), "reference");
  c[kPoints] = {topic(kPoints), "foxglove.PointCloud", pointCloudSchema(), "json", "jsonschema", {}};
  c[kEdfSlice] = {topic(kEdfSlice), "foxglove.Grid", gridSchema(), "json", "jsonschema", {}};
  return c;
}

Recording::Recording(record::RecorderConfig file, RecordingConfig settings, std::vector<std::string> joint_names)
    : settings_(settings),
      joint_names_(std::move(joint_names)),
      recorder_(std::make_unique<record::Recorder>(withNice(std::move(file)), channels())),
      encoder_([this] { encoderLoop(); }) {}

Recording::~Recording() {
  {
    std::lock_guard lock(jobs_m_);
    stopping_ = true;
  }
  jobs_cv_.notify_all();
  encoder_.join();  // it empties the queue first
}

bool Recording::encodeLater(std::function<void()> job) {
  {
    std::lock_guard lock(jobs_m_);
    if (jobs_.size() < kMaxJobs) {
      jobs_.push_back(std::move(job));
      jobs_cv_.notify_one();
      return true;
    }
  }
  std::lock_guard lock(cost_m_);
  ++encode_dropped_;
  return false;
}

void Recording::encoderLoop() {
  ::setpriority(PRIO_PROCESS, static_cast<id_t>(::gettid()), kNice);
  std::unique_lock lock(jobs_m_);
  for (;;) {
    jobs_cv_.wait(lock, [&] { return stopping_ || !jobs_.empty(); });
    if (jobs_.empty()) return;  // stopping, nothing left
    std::function<void()> job = std::move(jobs_.front());
    jobs_.pop_front();
    encoding_ = true;
    lock.unlock();
    const auto started = std::chrono::steady_clock::now();
    job();
    count(&RecordingCosts::encode, 1e3 * perception::msSince(started));
    lock.lock();
    encoding_ = false;
    if (jobs_.empty()) idle_cv_.notify_all();
  }
}

void Recording::flush() {
  {
    std::unique_lock lock(jobs_m_);
    idle_cv_.wait(lock, [&] { return jobs_.empty() && !encoding_; });
  }
  recorder_->flush();
}

void Recording::post(Channel channel, double utc, std::string json) { recorder_->post(channel, toNs(utc), std::move(json)); }

void Recording::count(RecordingCost RecordingCosts::*which, double us) {
  std::lock_guard lock(cost_m_);
  RecordingCost& c = costs_.*which;
  ++c.calls;
  c.us_total += us;
  c.us_max = std::max(c.us_max, us);
}

RecordingCosts Recording::costs() const {
  std::lock_guard lock(cost_m_);
  RecordingCosts c = costs_;
  c.encode_dropped = encode_dropped_;
  return c;
}

void Recording::status(double utc, const protocol::Status& status, const std::string& status_json) {
  const auto started = std::chrono::steady_clock::now();
  post(kStatus, utc, status_json);
  ojson j{{"timestamp", stampOf(utc)},
          {"name", joint_names_},
          {"position", status.q},
          {"velocity", status.qd}};
  post(kJointStates, utc, j.dump());
  count(&RecordingCosts::status, 1e3 * perception::msSince(started));
}

void Recording::message(Channel channel, double utc, std::string json) {
  const auto started = std::chrono::steady_clock::now();
  post(channel, utc, std::move(json));
  count(&RecordingCosts::message, 1e3 * perception::msSince(started));
}

void Recording::command(double utc, const std::string& session, const std::string& role, const std::string& id,
                        std::string_view frame, const std::string& code, const std::string& message) {
  const auto started = std::chrono::steady_clock::now();
  ojson j{{"timestamp", stampOf(utc)},
          {"session", session},
          {"role", role},
          {"id", id},
          {"frame", std::string(frame.substr(0, 4096))},
          {"ok", code.empty()},
          {"code", code},
          {"message", message}};
  // A frame is untrusted bytes: invalid UTF-8 becomes U+FFFD rather than an exception.
  post(kCommands, utc, j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
  count(&RecordingCosts::command, 1e3 * perception::msSince(started));
}

bool Recording::clouds(double utc, const std::vector<perception::PointCloud>& scans) {
  {
    std::lock_guard lock(due_m_);
    if (settings_.cloud_hz <= 0 || utc - last_cloud_ < 1.0 / settings_.cloud_hz - 1e-3) return false;
    last_cloud_ = utc;
  }
  const auto started = std::chrono::steady_clock::now();
  std::size_t total = 0;
  for (const perception::PointCloud& c : scans) total += c.points.size();
  const std::size_t cap = static_cast<std::size_t>(std::max(settings_.cloud_max_points, 1));
  // Every k-th point of the step's clouds, so that all sensors and the whole field of view
  // stay in the picture at the reduced count.
  const std::size_t step = total > cap ? (total + cap - 1) / cap : 1;
  std::string data;
  data.reserve(12 * (total / step + 1));
  std::size_t k = 0;
  for (const perception::PointCloud& c : scans) {
    for (const Eigen::Vector3f& p : c.points) {
      if (k++ % step != 0) continue;
      char bytes[12];
      std::memcpy(bytes, p.data(), 12);
      data.append(bytes, 12);
    }
  }
  encodeLater([this, utc, data = std::move(data)] {
    ojson j{{"timestamp", stampOf(utc)},
            {"frame_id", "world"},
            {"pose", identityPose(0, 0, 0)},
            {"point_stride", 12},
            {"fields", ojson::array({ojson{{"name", "x"}, {"offset", 0}, {"type", 7}}, ojson{{"name", "y"}, {"offset", 4}, {"type", 7}},
                                     ojson{{"name", "z"}, {"offset", 8}, {"type", 7}}})},
            {"data", base64(data)}};
    post(kPoints, utc, j.dump());
  });
  count(&RecordingCosts::clouds, 1e3 * perception::msSince(started));
  return true;
}

bool Recording::sliceDue(double utc) const {
  std::lock_guard lock(due_m_);
  return settings_.edf_hz > 0 && utc - last_slice_ >= 1.0 / settings_.edf_hz - 1e-3;
}

void Recording::slice(double utc, std::shared_ptr<const perception::DistanceFieldSnapshot> field) {
  const auto started = std::chrono::steady_clock::now();
  {
    std::lock_guard lock(due_m_);
    last_slice_ = utc;
  }
  encodeLater([this, utc, field = std::move(field)] {
    const protocol::EdfSlice s = edfSliceOf(*field, settings_.edf_z);
    // Per cell: the distance in mm (uint16, little-endian; the slice's byte scaled by its
    // max distance) and the unobserved flag (uint8).
    const std::size_t n = static_cast<std::size_t>(s.nx) * s.ny;
    std::string data(3 * n, '\0');
    const double mm_per_step = 1e3 * s.max_distance / 255.0;
    for (std::size_t i = 0; i < n && i < s.cells.size(); ++i) {
      const auto mm = static_cast<std::uint16_t>(std::min(65535L, std::lround(s.cells[i] * mm_per_step)));
      data[3 * i] = static_cast<char>(mm & 0xff);
      data[3 * i + 1] = static_cast<char>(mm >> 8);
      data[3 * i + 2] = static_cast<char>(i < s.unobserved.size() ? s.unobserved[i] : 0);
    }
    // The grid's pose is its corner; the slice names the centre of cell (0, 0).
    const double half = 0.5 * s.resolution;
    ojson j{{"timestamp", stampOf(utc)},
            {"frame_id", "world"},
            {"pose", identityPose(s.x0 - half, s.y0 - half, s.z)},
            {"column_count", s.nx},
            {"cell_size", {{"x", s.resolution}, {"y", s.resolution}}},
            {"row_stride", 3 * s.nx},
            {"cell_stride", 3},
            {"fields", ojson::array({ojson{{"name", "distance_mm"}, {"offset", 0}, {"type", 3}},
                                     ojson{{"name", "unobserved"}, {"offset", 2}, {"type", 1}}})},
            {"data", base64(data)}};
    post(kEdfSlice, utc, j.dump());
  });
  count(&RecordingCosts::slice, 1e3 * perception::msSince(started));
}

}  // namespace craneassist::server
