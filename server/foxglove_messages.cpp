#include "server/foxglove_messages.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <stdexcept>

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "control/crane/collision_spheres.hpp"
#include "control/crane/kinematics.hpp"
#include "control/crane/parameters.hpp"
#include "perception/point_cloud.hpp"

namespace craneassist::server::foxglove {

namespace {

using ojson = nlohmann::ordered_json;
using json = nlohmann::json;

// The schemas' shared parts (Foxglove's shapes).
constexpr const char* kTime =
    R"({"type":"object","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}},"required":["sec","nsec"]})";
constexpr const char* kDuration =
    R"({"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer","minimum":0,"maximum":999999999}},"required":["sec","nsec"]})";
constexpr const char* kVector3 =
    R"({"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}},"required":["x","y","z"]})";
constexpr const char* kQuaternion =
    R"({"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}},"required":["x","y","z","w"]})";
constexpr const char* kColor =
    R"({"type":"object","properties":{"r":{"type":"number"},"g":{"type":"number"},"b":{"type":"number"},"a":{"type":"number"}},"required":["r","g","b","a"]})";
constexpr const char* kField =
    R"({"type":"object","properties":{"name":{"type":"string"},"offset":{"type":"integer","minimum":0},"type":{"type":"integer","description":"1 UINT8, 2 INT8, 3 UINT16, 4 INT16, 5 UINT32, 6 INT32, 7 FLOAT32, 8 FLOAT64","minimum":0,"maximum":8}},"required":["name","offset","type"]})";

json part(const char* text) { return json::parse(text); }
json arrayOf(json items) { return {{"type", "array"}, {"items", std::move(items)}}; }
json pose() {
  return {{"type", "object"}, {"properties", {{"position", part(kVector3)}, {"orientation", part(kQuaternion)}}}, {"required", {"position", "orientation"}}};
}

double finite(double v, const char* what) {
  if (!std::isfinite(v)) throw std::invalid_argument(std::string("foxglove: ") + what + " is not finite");
  return v;
}

ojson stamp(double utc) {
  const double u = std::max(finite(utc, "timestamp"), 0.0);
  const double sec = std::floor(u);
  const auto nsec = std::min<std::int64_t>(std::llround((u - sec) * 1e9), 999999999);
  return ojson{{"sec", static_cast<std::int64_t>(sec)}, {"nsec", nsec}};
}

ojson vec3(const Eigen::Vector3d& v, const char* what) {
  return ojson{{"x", finite(v.x(), what)}, {"y", finite(v.y(), what)}, {"z", finite(v.z(), what)}};
}
ojson vec3(const protocol::Point& p) { return vec3(Eigen::Vector3d(p[0], p[1], p[2]), "point"); }

ojson quat(const Eigen::Matrix3d& r) {
  Eigen::Quaterniond q(r);
  q.normalize();
  return ojson{{"x", finite(q.x(), "rotation")}, {"y", finite(q.y(), "rotation")}, {"z", finite(q.z(), "rotation")},
               {"w", finite(q.w(), "rotation")}};
}

ojson identityPose(double x, double y, double z) {
  return ojson{{"position", {{"x", x}, {"y", y}, {"z", z}}}, {"orientation", {{"x", 0}, {"y", 0}, {"z", 0}, {"w", 1}}}};
}

ojson colour(const Rgba& c) { return ojson{{"r", c.r}, {"g", c.g}, {"b", c.b}, {"a", c.a}}; }

ojson transform(double utc, const std::string& parent, const std::string& child, const Eigen::Vector3d& t,
                const Eigen::Matrix3d& r) {
  return ojson{{"timestamp", stamp(utc)}, {"parent_frame_id", parent}, {"child_frame_id", child},
               {"translation", vec3(t, "translation")}, {"rotation", quat(r)}};
}

// An entity with every primitive list Foxglove requires, empty but for what the caller adds.
ojson entity(double utc, const std::string& id) {
  return ojson{{"timestamp", stamp(utc)}, {"frame_id", "world"}, {"id", id}, {"lifetime", {{"sec", 0}, {"nsec", 0}}},
               {"frame_locked", false}, {"metadata", ojson::array()}, {"arrows", ojson::array()},
               {"cubes", ojson::array()}, {"spheres", ojson::array()}, {"cylinders", ojson::array()},
               {"lines", ojson::array()}, {"triangles", ojson::array()}, {"texts", ojson::array()},
               {"models", ojson::array()}};
}

ojson lineStrip(const std::vector<protocol::Point>& points, const Rgba& c, double thickness_px) {
  ojson pts = ojson::array();
  for (const protocol::Point& p : points) pts.push_back(vec3(p));
  return ojson{{"type", 0}, {"pose", identityPose(0, 0, 0)}, {"thickness", thickness_px}, {"scale_invariant", true},
               {"points", std::move(pts)}, {"color", colour(c)}, {"colors", ojson::array()}, {"indices", ojson::array()}};
}

Eigen::Matrix3d rpyRotation(const Eigen::Vector3d& rpy) {
  return (Eigen::AngleAxisd(rpy.z(), Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(rpy.y(), Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(rpy.x(), Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

crane::JointVectorD jointVector(const std::array<double, 7>& q) {
  crane::JointVectorD v;
  for (int i = 0; i < crane::kJoints; ++i) v[i] = finite(q[static_cast<std::size_t>(i)], "joint position");
  return v;
}

std::string dump(const ojson& j) { return j.dump(-1, ' ', false, ojson::error_handler_t::replace); }

}  // namespace

std::string frameTransformsSchema() {
  const json t = {{"type", "object"},
                  {"properties",
                   {{"timestamp", part(kTime)}, {"parent_frame_id", {{"type", "string"}}}, {"child_frame_id", {{"type", "string"}}},
                    {"translation", part(kVector3)}, {"rotation", part(kQuaternion)}}},
                  {"required", {"timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"}}};
  return json{{"title", "foxglove.FrameTransforms"},
              {"description", "world -> column -> boom -> arm -> telescope -> cross -> link -> gripper, and each fitted LiDAR on its body"},
              {"type", "object"},
              {"properties", {{"transforms", arrayOf(t)}}},
              {"required", {"transforms"}}}
      .dump();
}

std::string jointStatesSchema() {
  const json joint = {{"type", "object"},
                      {"properties", {{"name", {{"type", "string"}}}, {"position", {{"type", "number"}}}, {"velocity", {{"type", "number"}}}}},
                      {"required", {"name"}}};
  return json{{"title", "foxglove.JointStates"},
              {"description", "The crane's joints at one control cycle (rad, rad/s; the telescope m, m/s)"},
              {"type", "object"},
              {"properties", {{"timestamp", part(kTime)}, {"joints", arrayOf(joint)}}},
              {"required", {"timestamp", "joints"}}}
      .dump();
}

std::string sceneUpdateSchema() {
  const json sphere = {{"type", "object"},
                       {"properties", {{"pose", pose()}, {"size", part(kVector3)}, {"color", part(kColor)}}},
                       {"required", {"pose", "size", "color"}}};
  const json line = {{"type", "object"},
                     {"properties",
                      {{"type", {{"type", "integer"}, {"description", "0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST"}}},
                       {"pose", pose()},
                       {"thickness", {{"type", "number"}}},
                       {"scale_invariant", {{"type", "boolean"}}},
                       {"points", arrayOf(part(kVector3))},
                       {"color", part(kColor)},
                       {"colors", arrayOf(part(kColor))},
                       {"indices", arrayOf({{"type", "integer"}})}}},
                     {"required", {"type", "pose", "thickness", "scale_invariant", "points", "color", "colors", "indices"}}};
  const json any_array = {{"type", "array"}};
  const json ent = {{"type", "object"},
                    {"properties",
                     {{"timestamp", part(kTime)}, {"frame_id", {{"type", "string"}}}, {"id", {{"type", "string"}}},
                      {"lifetime", part(kDuration)}, {"frame_locked", {{"type", "boolean"}}}, {"metadata", any_array},
                      {"arrows", any_array}, {"cubes", any_array}, {"spheres", arrayOf(sphere)}, {"cylinders", any_array},
                      {"lines", arrayOf(line)}, {"triangles", any_array}, {"texts", any_array}, {"models", any_array}}},
                    {"required", {"timestamp", "frame_id", "id", "lifetime", "frame_locked", "metadata", "arrows", "cubes",
                                  "spheres", "cylinders", "lines", "triangles", "texts", "models"}}};
  const json deletion = {{"type", "object"},
                         {"properties", {{"timestamp", part(kTime)}, {"type", {{"type", "integer"}, {"description", "0 MATCHING_ID, 1 ALL"}}}, {"id", {{"type", "string"}}}}},
                         {"required", {"timestamp", "type", "id"}}};
  return json{{"title", "foxglove.SceneUpdate"},
              {"type", "object"},
              {"properties", {{"deletions", arrayOf(deletion)}, {"entities", arrayOf(ent)}}},
              {"required", {"deletions", "entities"}}}
      .dump();
}

std::string pointCloudSchema() {
  return json{{"title", "foxglove.PointCloud"},
              {"description", "Every sensor's returns of one perception step, world frame, float32 x, y, z per point."},
              {"type", "object"},
              {"properties",
               {{"timestamp", part(kTime)}, {"frame_id", {{"type", "string"}}}, {"pose", pose()},
                {"point_stride", {{"type", "integer"}, {"minimum", 0}}}, {"fields", arrayOf(part(kField))},
                {"data", {{"type", "string"}, {"contentEncoding", "base64"}}}}},
              {"required", {"timestamp", "frame_id", "pose", "point_stride", "fields", "data"}}}
      .dump();
}

std::string gridSchema() {
  return json{{"title", "foxglove.Grid"},
              {"description",
               "A horizontal slice of the distance field: per cell distance_mm (uint16, the distance to the nearest "
               "obstacle in mm, capped at the field's range) and unobserved (uint8: 1 where neither a sensor nor the "
               "crane's sweep has vouched for the space, else 0)."},
              {"type", "object"},
              {"properties",
               {{"timestamp", part(kTime)}, {"frame_id", {{"type", "string"}}}, {"pose", pose()},
                {"column_count", {{"type", "integer"}, {"minimum", 0}}},
                {"cell_size", {{"type", "object"}, {"properties", {{"x", {{"type", "number"}}}, {"y", {{"type", "number"}}}}}, {"required", {"x", "y"}}}},
                {"row_stride", {{"type", "integer"}, {"minimum", 0}}}, {"cell_stride", {{"type", "integer"}, {"minimum", 0}}},
                {"fields", arrayOf(part(kField))}, {"data", {{"type", "string"}, {"contentEncoding", "base64"}}}}},
              {"required", {"timestamp", "frame_id", "pose", "column_count", "cell_size", "row_stride", "cell_stride", "fields", "data"}}}
      .dump();
}

std::string logSchema() {
  return json{{"title", "foxglove.Log"},
              {"description", "The service's events as log lines (name: the event kind)"},
              {"type", "object"},
              {"properties",
               {{"timestamp", part(kTime)},
                {"level", {{"type", "integer"}, {"description", "1 DEBUG, 2 INFO, 3 WARNING, 4 ERROR, 5 FATAL"}}},
                {"message", {{"type", "string"}}}, {"name", {{"type", "string"}}}, {"file", {{"type", "string"}}},
                {"line", {{"type", "integer"}, {"minimum", 0}}}}},
              {"required", {"timestamp", "level", "message", "name", "file", "line"}}}
      .dump();
}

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

std::string frameTransformsJson(double utc, const crane::CraneModel& model, const std::array<double, 7>& q) {
  const crane::BodyFrames<double> f = crane::bodyFrames(model, jointVector(q));
  ojson transforms = ojson::array();
  transforms.push_back(transform(utc, "world", crane::kBodyNames[0], f.position[0], f.rotation[0]));
  for (int i = 1; i < crane::kBodies; ++i) {
    const Eigen::Matrix3d& rp = f.rotation[static_cast<std::size_t>(i - 1)];
    const Eigen::Vector3d t = rp.transpose() * (f.position[static_cast<std::size_t>(i)] - f.position[static_cast<std::size_t>(i - 1)]);
    const Eigen::Matrix3d r = rp.transpose() * f.rotation[static_cast<std::size_t>(i)];
    transforms.push_back(transform(utc, crane::kBodyNames[static_cast<std::size_t>(i - 1)], crane::kBodyNames[static_cast<std::size_t>(i)], t, r));
  }
  for (const crane::SensorMount& m : model.lidar_mounts) {
    if (!m.enabled) continue;
    transforms.push_back(transform(utc, crane::kBodyNames[static_cast<std::size_t>(m.body)], m.name, m.position, rpyRotation(m.rpy)));
  }
  return dump(ojson{{"transforms", std::move(transforms)}});
}

std::string jointStatesJson(double utc, const std::vector<std::string>& names, const std::array<double, 7>& q,
                            const std::array<double, 7>& qd) {
  ojson joints = ojson::array();
  for (std::size_t i = 0; i < q.size(); ++i) {
    joints.push_back(ojson{{"name", i < names.size() ? names[i] : "joint" + std::to_string(i)},
                           {"position", finite(q[i], "joint position")},
                           {"velocity", finite(qd[i], "joint velocity")}});
  }
  return dump(ojson{{"timestamp", stamp(utc)}, {"joints", std::move(joints)}});
}

std::string craneSpheresJson(double utc, const crane::CraneModel& model, const std::array<double, 7>& q) {
  const crane::SphereSet<double> s = crane::collisionSpheres(model, jointVector(q));
  static const Rgba kLinkColour[crane::kLinks] = {{0.95, 0.65, 0.10, 0.45}, {0.20, 0.60, 0.95, 0.45}, {0.30, 0.85, 0.35, 0.45}};
  ojson e = entity(utc, "crane");
  for (int link = 0; link < crane::kLinks; ++link) {
    for (int k = 0; k < s.count[static_cast<std::size_t>(link)]; ++k) {
      const Eigen::Vector3d& c = s.center[static_cast<std::size_t>(link)][static_cast<std::size_t>(k)];
      const double d = 2 * s.radius[static_cast<std::size_t>(link)][static_cast<std::size_t>(k)];
      ojson p{{"position", vec3(c, "sphere centre")}, {"orientation", {{"x", 0}, {"y", 0}, {"z", 0}, {"w", 1}}}};
      e["spheres"].push_back(ojson{{"pose", std::move(p)}, {"size", {{"x", d}, {"y", d}, {"z", d}}}, {"color", colour(kLinkColour[link])}});
    }
  }
  e["metadata"].push_back(ojson{{"key", "what"}, {"value", "collision spheres: boom (orange), arm (blue), gripper (green)"}});
  return dump(ojson{{"deletions", ojson::array()}, {"entities", ojson::array({std::move(e)})}});
}

std::string skeletonSceneJson(double utc, const std::string& id, const std::vector<protocol::Frame>& frames, Rgba c,
                              int every) {
  ojson e = entity(utc, id);
  std::vector<protocol::Point> path;
  for (const protocol::Frame& f : frames) {
    if (!f.points.empty()) path.push_back(f.points.back());
  }
  if (path.size() >= 2) e["lines"].push_back(lineStrip(path, c, 3.0));
  Rgba faint = c;
  faint.a = 0.35 * c.a;
  const std::size_t step = static_cast<std::size_t>(std::max(every, 1));
  for (std::size_t k = 0; k < frames.size(); ++k) {
    const bool last = k + 1 == frames.size();
    if (frames[k].points.size() < 2 || (k % step != 0 && !last)) continue;
    e["lines"].push_back(lineStrip(frames[k].points, last ? c : faint, last ? 2.0 : 1.0));
  }
  return dump(ojson{{"deletions", ojson::array()}, {"entities", ojson::array({std::move(e)})}});
}

std::string deletionSceneJson(double utc, const std::string& id) {
  return dump(ojson{{"deletions", ojson::array({ojson{{"timestamp", stamp(utc)}, {"type", 0}, {"id", id}}})},
                    {"entities", ojson::array()}});
}

std::string thinnedPoints(const std::vector<perception::PointCloud>& scans, int max_points) {
  std::size_t total = 0;
  for (const perception::PointCloud& c : scans) total += c.points.size();
  const std::size_t cap = static_cast<std::size_t>(std::max(max_points, 1));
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
  return data;
}

std::string pointCloudJson(double utc, std::string_view packed_xyz) {
  const ojson fields = ojson::array({ojson{{"name", "x"}, {"offset", 0}, {"type", 7}}, ojson{{"name", "y"}, {"offset", 4}, {"type", 7}},
                                     ojson{{"name", "z"}, {"offset", 8}, {"type", 7}}});
  return dump(ojson{{"timestamp", stamp(utc)}, {"frame_id", "world"}, {"pose", identityPose(0, 0, 0)}, {"point_stride", 12},
                    {"fields", fields}, {"data", base64(packed_xyz)}});
}

std::string gridJson(double utc, const protocol::EdfSlice& s) {
  // Per cell: the distance in mm (uint16, little-endian; the slice's byte scaled by its max
  // distance) and the unobserved flag (uint8).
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
  const ojson fields = ojson::array({ojson{{"name", "distance_mm"}, {"offset", 0}, {"type", 3}},
                                     ojson{{"name", "unobserved"}, {"offset", 2}, {"type", 1}}});
  return dump(ojson{{"timestamp", stamp(utc)}, {"frame_id", "world"}, {"pose", identityPose(s.x0 - half, s.y0 - half, s.z)},
                    {"column_count", s.nx}, {"cell_size", {{"x", s.resolution}, {"y", s.resolution}}}, {"row_stride", 3 * s.nx},
                    {"cell_stride", 3}, {"fields", fields}, {"data", base64(data)}});
}

std::string logJson(double utc, const protocol::Event& e) {
  int level = 2;  // INFO
  if (e.kind == "stop" || e.kind == "refusal") level = 3;
  if (e.kind == "fault" || e.code.find("fault") != std::string::npos) level = 4;
  std::string message = e.text;
  if (!e.code.empty()) message.append(" [").append(e.code).append("]");
  if (!e.session.empty()) message.append(" (").append(e.session).append(")");
  return dump(ojson{{"timestamp", stamp(utc)}, {"level", level}, {"message", message}, {"name", e.kind}, {"file", ""}, {"line", 0}});
}

}  // namespace craneassist::server::foxglove
