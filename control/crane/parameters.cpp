#include "control/crane/parameters.hpp"

#include <algorithm>
#include <cmath>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

#include "control/crane/collision_spheres.hpp"
#include "control/crane/hydraulics.hpp"
#include "control/crane/json_reader.hpp"

namespace craneassist::crane {

const std::array<const char*, kJoints> kJointNames = {
    "slew", "boom", "arm", "telescope", "rotator", "sway_pitch", "sway_roll"};
const char* toString(LidarModel model) {
  switch (model) {
    case LidarModel::kAvia: return "avia";
    case LidarModel::kMid360: return "mid360";
  }
  return "?";
}

const std::array<const char*, kBodies> kBodyNames = {
    "column", "boom", "arm", "telescope", "cross", "link", "gripper"};

namespace {

using nlohmann::json;

using config::fail;
using config::Reader;

RigidBody readBody(Reader& parent, const std::string& name) {
  Reader r(parent.at(name), parent.pathOf(name));
  RigidBody b;
  b.mass = r.positive("mass");
  b.com = r.vector<3>("com");
  b.inertia = r.vector<3>("inertia");
  for (int i = 0; i < 3; ++i) {
    if (!(b.inertia[i] > 0)) fail(r.pathOf("inertia") + "[" + std::to_string(i) + "]", "must be > 0");
  }
  // Principal moments of a real body satisfy the triangle inequality.
  const auto& I = b.inertia;
  if (I[0] > I[1] + I[2] + 1e-9 || I[1] > I[0] + I[2] + 1e-9 || I[2] > I[0] + I[1] + 1e-9) {
    fail(r.pathOf("inertia"), "violates the triangle inequality (no physical body has these moments)");
  }
  return b;
}

void requireOrdered(const std::string& path, double min, double max) {
  if (!(min < max)) fail(path, "min (" + Reader::fmt(min) + ") must be below max (" + Reader::fmt(max) + ")");
}

JointLimits readLimits(Reader& parent, const std::string& name) {
  Reader r(parent.at(name), parent.pathOf(name));
  JointLimits l;
  l.min = r.number("min");
  l.max = r.number("max");
  requireOrdered(parent.pathOf(name), l.min, l.max);
  l.max_velocity = r.positive("max_velocity");
  l.max_acceleration = r.positive("max_acceleration");
  return l;
}

PassiveJoint readPassive(Reader& parent, const std::string& name) {
  Reader r(parent.at(name), parent.pathOf(name));
  PassiveJoint p;
  p.min = r.number("min");
  p.max = r.number("max");
  requireOrdered(parent.pathOf(name), p.min, p.max);
  if (p.min >= 0 || p.max <= 0) fail(parent.pathOf(name), "the range must contain 0 (hanging straight down)");
  p.friction = r.nonNegative("friction");
  return p;
}

ValveCurve readValve(Reader& parent, const std::string& name) {
  const std::string path = parent.pathOf(name);
  Reader r(parent.at(name), path);
  ValveCurve v;
  v.deadband = r.nonNegative("deadband");
  if (v.deadband >= 0.9) fail(r.pathOf("deadband"), "must be below 0.9 of the stroke");
  v.full_velocity_positive = r.positive("full_velocity_positive");
  v.full_velocity_negative = r.positive("full_velocity_negative");
  const json& c = r.at("curve");
  const std::string cpath = r.pathOf("curve");
  if (!c.is_array() || c.size() < 2) fail(cpath, "must be an array of at least 2 [stroke, velocity] pairs");
  for (size_t i = 0; i < c.size(); ++i) {
    const std::string ip = cpath + "[" + std::to_string(i) + "]";
    if (!c[i].is_array() || c[i].size() != 2) fail(ip, "must be a [stroke, velocity] pair");
    v.curve.push_back({Reader::toNumber(c[i][0], ip + "[0]"), Reader::toNumber(c[i][1], ip + "[1]")});
    if (i > 0 && !(v.curve[i][0] > v.curve[i - 1][0] && v.curve[i][1] > v.curve[i - 1][1])) {
      fail(ip, "must be strictly increasing in both stroke and velocity (the map must be invertible)");
    }
  }
  if (v.curve.front()[0] != 0 || v.curve.front()[1] != 0) fail(cpath + "[0]", "must be [0, 0]");
  if (v.curve.back()[0] != 1 || v.curve.back()[1] != 1) fail(cpath + "[" + std::to_string(c.size() - 1) + "]", "must be [1, 1]");
  return v;
}

Actuator readActuator(Reader& parent, const std::string& name) {
  Reader r(parent.at(name), parent.pathOf(name));
  Actuator a;
  a.omega = r.positive("omega");
  // The controller's RK4 step (0.1 s) must stay inside RK4's stability region for this pole.
  if (a.omega * 0.1 > 2.5) fail(r.pathOf("omega"), "must be at most 25 rad/s (RK4 at the 0.1 s control step)");
  a.damping = r.positive("damping");
  a.valve = readValve(r, "valve");
  return a;
}

Cylinder readCylinder(Reader& parent, const std::string& name) {
  Reader r(parent.at(name), parent.pathOf(name));
  Cylinder c;
  const std::string kind = r.string("kind");
  if (kind == "linear") {
    c.kind = Cylinder::Kind::kLinear;
    c.ratio = r.number("ratio");
    if (c.ratio == 0) fail(r.pathOf("ratio"), "must not be 0");
  } else if (kind == "hinge") {
    c.kind = Cylinder::Kind::kHinge;
    c.base_pin = r.vector<2>("base_pin");
    c.rod_pin = r.vector<2>("rod_pin");
  } else {
    fail(r.pathOf("kind"), "must be \"linear\" or \"hinge\" (got \"" + kind + "\")");
  }
  c.area_extend = r.positive("area_extend");
  c.area_retract = r.positive("area_retract");
  return c;
}

CollisionModel readCollision(Reader& parent) {
  Reader r(parent.at("collision"), parent.pathOf("collision"));
  CollisionModel m;
  m.boom_radius = r.positive("boom_radius");
  m.boom_spacing = r.positive("boom_spacing");
  m.arm_radius = r.positive("arm_radius");
  m.arm_spacing = r.positive("arm_spacing");
  m.telescope_radius = r.positive("telescope_radius");
  m.telescope_spacing = r.positive("telescope_spacing");
  m.column_radius = r.positive("column_radius");
  m.column_top_z = r.positive("column_top_z");
  if (m.column_radius > 2.0) fail(r.pathOf("column_radius"), "must be at most 2 m");
  const json& g = r.at("gripper");
  const std::string gpath = r.pathOf("gripper");
  if (!g.is_array() || g.empty()) fail(gpath, "must be a non-empty array of spheres");
  for (size_t i = 0; i < g.size(); ++i) {
    const std::string ip = gpath + "[" + std::to_string(i) + "]";
    Reader s(g[i], ip);
    CollisionSphere sphere;
    const std::string body = s.string("body");
    if (body == "link") sphere.body = kLinkBody;
    else if (body == "gripper") sphere.body = kGripperBody;
    else fail(s.pathOf("body"), "must be \"link\" or \"gripper\" (got \"" + body + "\")");
    sphere.center = s.vector<3>("center");
    sphere.radius = s.positive("radius");
    m.gripper.push_back(sphere);
  }
  return m;
}

SensorMount readMount(const nlohmann::json& j, const std::string& path) {
  Reader r(j, path);
  SensorMount mount;
  mount.name = r.string("name");
  mount.enabled = r.boolean("enabled");
  if (mount.name.empty() || mount.name.size() > 64) fail(r.pathOf("name"), "must be 1 to 64 characters");
  const std::string model = r.string("model");
  if (model == "avia") mount.model = LidarModel::kAvia;
  else if (model == "mid360") mount.model = LidarModel::kMid360;
  else fail(r.pathOf("model"), "must be \"avia\" or \"mid360\", got \"" + model + "\"");
  const std::string body = r.string("body");
  mount.body = -1;
  for (int i = 0; i < kBodies; ++i) {
    if (body == kBodyNames[i]) mount.body = i;
  }
  if (mount.body < 0) fail(r.pathOf("body"), "must name a body (column, boom, ...), got \"" + body + "\"");
  mount.position = r.vector<3>("position");
  mount.rpy = r.vector<3>("rpy");
  return mount;
}

PlantMismatch readPlant(Reader& parent) {
  Reader r(parent.at("plant"), parent.pathOf("plant"));
  PlantMismatch p;
  p.omega_scale = r.positive("omega_scale");
  p.damping_scale = r.positive("damping_scale");
  p.valve_gain_scale = r.positive("valve_gain_scale");
  p.extra_deadband = r.nonNegative("extra_deadband");
  p.command_latency = r.nonNegative("command_latency");
  if (p.command_latency > 1.0) fail(r.pathOf("command_latency"), "must be at most 1 s");
  p.pump_saturation = r.boolean("pump_saturation");
  p.position_noise = r.nonNegative("position_noise");
  p.velocity_noise = r.nonNegative("velocity_noise");
  p.step = r.positive("step");
  if (p.step > 0.005) fail(r.pathOf("step"), "must be at most 0.005 s (got " + Reader::fmt(p.step) + ")");
  return p;
}

}  // namespace

CraneModel parseCraneModel(const nlohmann::json& j) {
  Reader root(j, "crane");
  CraneModel m;
  m.name = root.string("name");
  m.gravity = root.positive("gravity");
  {
    Reader g(root.at("geometry"), root.pathOf("geometry"));
    m.boom_pivot = g.vector<3>("boom_pivot");
    m.boom_length = g.positive("boom_length");
    m.arm_length = g.positive("arm_length");
    m.rotator_offset = g.nonNegative("rotator_offset");
    m.tcp = g.vector<3>("tcp");
  }
  {
    Reader b(root.at("bodies"), root.pathOf("bodies"));
    for (int i = 0; i < kBodies; ++i) m.bodies[i] = readBody(b, kBodyNames[i]);
  }
  {
    Reader jr(root.at("joints"), root.pathOf("joints"));
    for (int i = 0; i < kActuated; ++i) m.limits[i] = readLimits(jr, kJointNames[i]);
    for (int i = 0; i < kPassive; ++i) m.passive[i] = readPassive(jr, kJointNames[kActuated + i]);
    if (m.limits[kTelescope].min < 0) fail("crane.joints.telescope.min", "extension must be >= 0");
  }
  {
    Reader a(root.at("actuators"), root.pathOf("actuators"));
    for (int i = 0; i < kActuated; ++i) m.actuators[i] = readActuator(a, kJointNames[i]);
  }
  {
    Reader h(root.at("hydraulics"), root.pathOf("hydraulics"));
    m.pump_max_flow = h.positive("pump_max_flow");
    Reader c(h.at("cylinders"), h.pathOf("cylinders"));
    for (int i = 0; i < kActuated; ++i) m.cylinders[i] = readCylinder(c, kJointNames[i]);
    for (int i : {kSlew, kTelescope, kRotator}) {
      if (m.cylinders[i].kind != Cylinder::Kind::kLinear) {
        fail(c.pathOf(kJointNames[i]) + ".kind", "only \"linear\" is supported for this joint");
      }
    }
  }
  m.collision = readCollision(root);
  if (root.has("lidar_mount"))
    fail(root.pathOf("lidar_mount"), "was replaced by lidar_mounts, a list of mounts each with a name and a model");
  {
    const nlohmann::json& mounts = root.at("lidar_mounts");
    if (!mounts.is_array() || mounts.empty() || mounts.size() > kMaxLidarMounts)
      fail(root.pathOf("lidar_mounts"), "must be a list of 1 to " + std::to_string(kMaxLidarMounts) + " mounts");
    for (std::size_t i = 0; i < mounts.size(); ++i) {
      std::string path = root.pathOf("lidar_mounts");
      path.append("[").append(std::to_string(i)).append("]");
      SensorMount mount = readMount(mounts[i], path);
      for (const SensorMount& other : m.lidar_mounts) {
        if (other.name == mount.name) fail(path + ".name", "\"" + mount.name + "\" names another mount too");
      }
      m.lidar_mounts.push_back(std::move(mount));
    }
    if (std::none_of(m.lidar_mounts.begin(), m.lidar_mounts.end(), [](const SensorMount& s) { return s.enabled; }))
      fail(root.pathOf("lidar_mounts"), "must enable at least one mount");
  }
  m.plant = readPlant(root);
  validateSphereCapacity(m);
  // A hinge cylinder must move one way over the whole joint range (its stroke is then a
  // function of the joint and the flow direction is well defined).
  for (int l : {kBoom, kArm}) {
    if (m.cylinders[l].kind != Cylinder::Kind::kHinge) continue;
    const JointLimits& lim = m.limits[l];
    const double first = cylinderLever(m, l, lim.min);
    for (int k = 0; k <= 200; ++k) {
      const double lever = cylinderLever(m, l, lim.min + (lim.max - lim.min) * k / 200.0);
      if (!std::isfinite(lever) || std::abs(lever) < 1e-3 || lever * first < 0) {
        fail(std::string("crane.hydraulics.cylinders.") + kJointNames[l],
             "the pins give a stroke that is not monotone over the joint range (lever " + Reader::fmt(lever) +
                 " m/rad)");
      }
    }
  }
  root.finish();
  return m;
}

CraneModel loadCraneModel(const std::string& path) {
  const nlohmann::json j = config::readJsonFile(path, "crane");
  try {
    return parseCraneModel(j);
  } catch (const ConfigError& e) {
    throw ConfigError(path + ": " + e.what());
  }
}

}  // namespace craneassist::crane
