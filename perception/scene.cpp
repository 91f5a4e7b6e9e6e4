#include "perception/scene.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <limits>
#include <optional>
#include <string_view>

namespace craneassist::perception {

using nlohmann::json;

// ---------------------------------------------------------------------------------
// Parsing: every check names the full path of the offending field.
namespace {

[[noreturn]] void fail(const std::string& path, const std::string& problem) {
  throw SceneError(path + ": " + problem);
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
    throw SceneError("unknown field '" + it.key() + "' in " + path + " (allowed: " + list + ")");
  }
}

const json& required(const json& object, const char* key, const std::string& path) {
  const auto it = object.find(key);
  if (it == object.end()) fail(path + "." + key, "required field is missing");
  return *it;
}

double finiteNumber(const json& j, const std::string& path) {
  if (!j.is_number()) fail(path, std::string("expected a number, got ") + j.type_name());
  const double v = j.get<double>();
  if (!std::isfinite(v)) fail(path, "must be a finite number");
  return v;
}

double positive(const json& j, const std::string& path) {
  const double v = finiteNumber(j, path);
  if (!(v > 0)) fail(path, "must be > 0");
  return v;
}

// An optional number >= 0 (appear_at), 0 when absent.
double optionalNonNegative(const json& object, const char* key, const std::string& path) {
  const auto it = object.find(key);
  if (it == object.end()) return 0;
  const double v = finiteNumber(*it, path + "." + key);
  if (v < 0) fail(path + "." + key, "must be >= 0");
  return v;
}

Eigen::Vector3d vector3(const json& j, const std::string& path) {
  if (!j.is_array() || j.size() != 3)
    fail(path, "expected an array of 3 numbers, got " + describe(j));
  Eigen::Vector3d v;
  for (int i = 0; i < 3; ++i) v[i] = finiteNumber(j[i], path + "[" + std::to_string(i) + "]");
  return v;
}

Box parseBox(const json& j, const std::string& path) {
  expectObject(j, path);
  refuseUnknownKeys(j, path, {"center", "size", "yaw", "appear_at"});
  Box box;
  box.center = vector3(required(j, "center", path), path + ".center");
  box.size = vector3(required(j, "size", path), path + ".size");
  for (int i = 0; i < 3; ++i)
    if (!(box.size[i] > 0)) fail(path + ".size[" + std::to_string(i) + "]", "must be > 0");
  if (const auto it = j.find("yaw"); it != j.end()) box.yaw = finiteNumber(*it, path + ".yaw");
  box.appear_at = optionalNonNegative(j, "appear_at", path);
  return box;
}

Cylinder parseCylinder(const json& j, const std::string& path) {
  expectObject(j, path);
  refuseUnknownKeys(j, path, {"base", "radius", "height", "appear_at"});
  Cylinder cylinder;
  cylinder.base = vector3(required(j, "base", path), path + ".base");
  cylinder.radius = positive(required(j, "radius", path), path + ".radius");
  cylinder.height = positive(required(j, "height", path), path + ".height");
  cylinder.appear_at = optionalNonNegative(j, "appear_at", path);
  return cylinder;
}

// Parses the optional array object[key] element by element.
template <class T, class ParseElement>
std::vector<T> parseList(const json& object, const char* key, const std::string& path,
                         ParseElement parseElement) {
  std::vector<T> list;
  const auto it = object.find(key);
  if (it == object.end()) return list;
  const std::string list_path = path + "." + key;
  if (!it->is_array()) fail(list_path, std::string("expected an array, got ") + it->type_name());
  for (std::size_t i = 0; i < it->size(); ++i)
    list.push_back(parseElement((*it)[i], list_path + "[" + std::to_string(i) + "]"));
  return list;
}

json toJson(const Eigen::Vector3d& v) { return json::array({v.x(), v.y(), v.z()}); }

}  // namespace

Scene parseScene(const json& j, const std::string& path) {
  expectObject(j, path);
  refuseUnknownKeys(j, path, {"ground_z", "boxes", "cylinders"});
  Scene scene;
  if (const auto it = j.find("ground_z"); it != j.end())
    scene.ground_z = finiteNumber(*it, path + ".ground_z");
  scene.boxes = parseList<Box>(j, "boxes", path, parseBox);
  scene.cylinders = parseList<Cylinder>(j, "cylinders", path, parseCylinder);
  return scene;
}

json toJson(const Scene& scene) {
  json boxes = json::array();
  for (const Box& b : scene.boxes)
    boxes.push_back({{"center", toJson(b.center)}, {"size", toJson(b.size)},
                     {"yaw", b.yaw}, {"appear_at", b.appear_at}});
  json cylinders = json::array();
  for (const Cylinder& c : scene.cylinders)
    cylinders.push_back({{"base", toJson(c.base)}, {"radius", c.radius},
                         {"height", c.height}, {"appear_at", c.appear_at}});
  return {{"ground_z", scene.ground_z}, {"boxes", boxes}, {"cylinders", cylinders}};
}

// ---------------------------------------------------------------------------------
// Distances.
namespace {

// The world vector v in axes turned by `yaw` about z (rotation by -yaw).
Eigen::Vector3d unturn(double yaw, const Eigen::Vector3d& v) {
  const double c = std::cos(yaw), s = std::sin(yaw);
  return {c * v.x() + s * v.y(), -s * v.x() + c * v.y(), v.z()};
}

// p expressed in the box's own frame (origin at its centre, axes turned by yaw).
Eigen::Vector3d toBoxFrame(const Box& box, const Eigen::Vector3d& p) {
  return unturn(box.yaw, p - box.center);
}

}  // namespace

double distanceToGround(const Scene& scene, const Eigen::Vector3d& p) {
  return p.z() - scene.ground_z;
}

double distanceToBox(const Box& box, const Eigen::Vector3d& p) {
  // q[i] > 0: p lies beyond the face pair i by q[i]. Outside, the nearest surface point
  // is p clamped to the box (distance |max(q, 0)|); inside, it is on the nearest face.
  const Eigen::Vector3d q = toBoxFrame(box, p).cwiseAbs() - 0.5 * box.size;
  return q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0);
}

double distanceToCylinder(const Cylinder& cylinder, const Eigen::Vector3d& p) {
  // The same construction as for the box, in the (radial, axial) half-plane.
  const double half_height = 0.5 * cylinder.height;
  const double radial = std::hypot(p.x() - cylinder.base.x(), p.y() - cylinder.base.y()) -
                        cylinder.radius;
  const double axial = std::abs(p.z() - (cylinder.base.z() + half_height)) - half_height;
  return std::hypot(std::max(radial, 0.0), std::max(axial, 0.0)) +
         std::min(std::max(radial, axial), 0.0);
}

ObstacleDistance distanceToScene(const Scene& scene, const Eigen::Vector3d& p, double t) {
  ObstacleDistance nearest{distanceToGround(scene, p), obstacle_kind::ground, -1};
  for (std::size_t i = 0; i < scene.boxes.size(); ++i) {
    if (scene.boxes[i].appear_at > t) continue;
    const double d = distanceToBox(scene.boxes[i], p);
    if (d < nearest.distance) nearest = {d, obstacle_kind::box, static_cast<int>(i)};
  }
  for (std::size_t i = 0; i < scene.cylinders.size(); ++i) {
    if (scene.cylinders[i].appear_at > t) continue;
    const double d = distanceToCylinder(scene.cylinders[i], p);
    if (d < nearest.distance) nearest = {d, obstacle_kind::cylinder, static_cast<int>(i)};
  }
  return nearest;
}

// ---------------------------------------------------------------------------------
// Ray casts. Each solid is intersected as an interval [enter, leave] of ray parameters;
// the ray hits it at max(enter, 0) if that interval reaches s >= 0.
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Narrows [enter, leave] to the parameters where lo <= o + s d <= hi. Returns false
// when the interval becomes empty. A ray parallel to the slab (d == 0) stays inside it
// or misses it entirely; this avoids 0 * inf when o lies on a slab plane.
bool clipToSlab(double o, double d, double lo, double hi, double& enter, double& leave) {
  if (d == 0) return o >= lo && o <= hi;
  double s0 = (lo - o) / d, s1 = (hi - o) / d;
  if (s0 > s1) std::swap(s0, s1);
  enter = std::max(enter, s0);
  leave = std::min(leave, s1);
  return enter <= leave;
}

std::optional<double> entryFromInterval(double enter, double leave) {
  if (leave < 0) return std::nullopt;  // the solid lies behind the origin
  return std::max(enter, 0.0);
}

std::optional<double> rayBox(const Box& box, const Eigen::Vector3d& origin,
                             const Eigen::Vector3d& dir) {
  const Eigen::Vector3d o = toBoxFrame(box, origin);
  const Eigen::Vector3d d = unturn(box.yaw, dir);
  double enter = -kInf, leave = kInf;
  for (int i = 0; i < 3; ++i) {
    const double half = 0.5 * box.size[i];
    if (!clipToSlab(o[i], d[i], -half, half, enter, leave)) return std::nullopt;
  }
  return entryFromInterval(enter, leave);
}

std::optional<double> rayCylinder(const Cylinder& cylinder, const Eigen::Vector3d& origin,
                                  const Eigen::Vector3d& dir) {
  const Eigen::Vector3d o = origin - cylinder.base;
  double enter = -kInf, leave = kInf;
  // Radial part: |o_xy + s d_xy|^2 <= r^2, i.e. a s^2 + 2 b s + c <= 0.
  const double a = dir.x() * dir.x() + dir.y() * dir.y();
  const double b = o.x() * dir.x() + o.y() * dir.y();
  const double c = o.x() * o.x() + o.y() * o.y() - cylinder.radius * cylinder.radius;
  if (a == 0) {
    if (c > 0) return std::nullopt;  // vertical ray outside the disc
  } else {
    const double discriminant = b * b - a * c;
    if (discriminant < 0) return std::nullopt;
    const double root = std::sqrt(discriminant);
    enter = (-b - root) / a;
    leave = (-b + root) / a;
  }
  if (!clipToSlab(o.z(), dir.z(), 0.0, cylinder.height, enter, leave)) return std::nullopt;
  return entryFromInterval(enter, leave);
}

std::optional<double> rayGround(const Scene& scene, const Eigen::Vector3d& origin,
                                const Eigen::Vector3d& dir) {
  if (origin.z() <= scene.ground_z) return 0.0;  // the origin is in the ground
  if (dir.z() >= 0) return std::nullopt;
  return (scene.ground_z - origin.z()) / dir.z();
}

}  // namespace

bool rayCast(const Scene& scene, const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
             double max_range, double t, double& hit_range) {
  const double length = dir.norm();
  if (!(length > 0)) return false;
  const Eigen::Vector3d unit = dir / length;

  // Invariant: `nearest` is the smallest hit found so far, or max_range if none.
  bool found = false;
  double nearest = max_range;
  const auto consider = [&](std::optional<double> range) {
    if (range && *range <= nearest) {
      nearest = *range;
      found = true;
    }
  };
  consider(rayGround(scene, origin, unit));
  for (const Box& box : scene.boxes)
    if (box.appear_at <= t) consider(rayBox(box, origin, unit));
  for (const Cylinder& cylinder : scene.cylinders)
    if (cylinder.appear_at <= t) consider(rayCylinder(cylinder, origin, unit));

  if (found) hit_range = nearest;
  return found;
}

}  // namespace craneassist::perception
