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
#include "server/foxglove_messages.hpp"

namespace craneassist::server {

namespace {

using ojson = nlohmann::ordered_json;

// The time the schemas below share (Foxglove's shape).
constexpr const char* kTimeSchema =
    R"({"type":"object","description":"UTC","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}},"required":["sec","nsec"]})";
nlohmann::json part(const char* text) { return nlohmann::json::parse(text); }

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

// A recording yields to everything else of the service: its encoder and writer threads run
// at nice 10 (the network, perception and control threads at 0 or real-time).
constexpr int kNice = 10;
record::RecorderConfig withNice(record::RecorderConfig c) {
  c.nice = kNice;
  return c;
}

std::uint64_t toNs(double utc) { return static_cast<std::uint64_t>(std::llround(std::max(utc, 0.0) * 1e9)); }

}  // namespace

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
  c[kPoints] = {topic(kPoints), "foxglove.PointCloud", foxglove::pointCloudSchema(), "json", "jsonschema", {}};
  c[kEdfSlice] = {topic(kEdfSlice), "foxglove.Grid", foxglove::gridSchema(), "json", "jsonschema", {}};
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
  std::string data = foxglove::thinnedPoints(scans, settings_.cloud_max_points);
  encodeLater([this, utc, data = std::move(data)] { post(kPoints, utc, foxglove::pointCloudJson(utc, data)); });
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
    post(kEdfSlice, utc, foxglove::gridJson(utc, edfSliceOf(*field, settings_.edf_z)));
  });
  count(&RecordingCosts::slice, 1e3 * perception::msSince(started));
}

}  // namespace craneassist::server
