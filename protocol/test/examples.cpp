#include "protocol/test/examples.hpp"

#include <cmath>
#include <limits>

namespace craneassist::protocol::examples {

Welcome welcome() {
  Welcome w;
  w.session = "s3";
  w.role = Role::kOperator;
  w.backend = "sim";
  w.server = "craneassist 0.1.0";
  w.authority = true;
  w.authority_holder = "s3";
  w.modes = {"manual", "assist", "tip", "auto"};
  w.streams = {"status", "reference", "horizon", "map", "edf_slice"};
  w.heartbeat_period = 0.2;
  w.status_rate_hz = 10;
  CraneDescription& c = w.crane;
  c.name = "generic medium forwarder crane, 9.55 m reach";
  c.joints = {{"slew", "rad", true, -3.316, 3.316, 0.5},      {"boom", "rad", true, -0.35, 1.35, 0.2},
              {"arm", "rad", true, -2.7, -0.2, 0.4},          {"telescope", "m", true, 0.0, 2.0, 0.4},
              {"rotator", "rad", true, -6.283, 6.283, 1.2},   {"sway_pitch", "rad", false, -1.2, 1.2, 0.0},
              {"sway_roll", "rad", false, -1.2, 1.2, 0.0}};
  c.links = {"boom", "arm", "gripper"};
  c.skeleton_points = {"column_base", "boom_pivot", "arm_pivot", "telescope_tip", "rotator", "gripper"};
  c.boom_length = 4.2;
  c.arm_length = 3.1;
  c.rotator_offset = 0.5;
  c.boom_pivot = {0.25, 0.0, 2.45};
  c.boom_radius = 0.22;
  c.arm_radius = 0.18;
  c.telescope_radius = 0.14;
  c.reach = 9.55;
  return w;
}

Status movingStatus() {
  Status s;
  s.seq = 1234;
  s.time = 123.4;
  s.state = "moving";
  s.mode = "auto";
  s.q = {0.1, 0.6, -1.6, 0.5, 0.0, 0.01, -0.02};
  s.qd = {0.05, 0.02, -0.03, 0.0, 0.0, 0.001, 0.0};
  s.gripper = {5.2, 0.6, 1.8, 0.1};
  s.sway_angles = {0.01, -0.02};
  s.sway_rates = {0.001, 0.0};
  s.clearance = {1.9, 0.8, 0.45};
  s.solve_ms = 12.5;
  s.iterations = 14;
  s.solver_status = "Solve_Succeeded";
  s.progress = 0.42;
  s.eta = 6.3;
  s.progress_rate = 0.97;
  s.goal = Pose{5.5, 1.5, 1.5, 0.0};
  s.authority_holder = "s3";
  s.loop_period_ms = 100.1;
  s.loop_jitter_ms = 0.4;
  s.loop_overruns = 0;
  s.map_age = 0.12;
  s.map_version = 88;
  return s;
}

Status stoppedStatus() {
  Status s = movingStatus();
  s.state = "stopped";
  s.stop_reason = StopReasonInfo{"operator_link_lost", "The operator's heartbeat lapsed for 0.5 s."};
  s.progress_rate = 0.0;
  return s;
}

Status idleStatus() {
  Status s = movingStatus();
  s.state = "idle";
  s.mode = "assist";
  s.goal.reset();
  s.stop_reason.reset();
  s.progress = 0;
  s.eta = std::numeric_limits<double>::quiet_NaN();
  s.map_age = std::numeric_limits<double>::infinity();
  s.authority_holder.clear();
  return s;
}

namespace {
std::vector<Frame> skeletonFrames(int count, double dt) {
  std::vector<Frame> frames;
  for (int k = 0; k < count; ++k) {
    const double a = 0.05 * k;
    Frame f;
    f.t = dt * k;
    f.points = {{0, 0, 0},
                {0.25 * std::cos(a), 0.25 * std::sin(a), 2.45},
                {4.0 * std::cos(a), 4.0 * std::sin(a), 3.6},
                {6.0 * std::cos(a), 6.0 * std::sin(a), 2.9},
                {6.0 * std::cos(a), 6.0 * std::sin(a), 2.4},
                {6.0 * std::cos(a), 6.0 * std::sin(a), 1.5}};
    frames.push_back(std::move(f));
  }
  return frames;
}
}  // namespace

Reference reference() {
  Reference r;
  r.plan_id = 7;
  r.duration = 11.2;
  r.goal = {5.5, 1.5, 1.5, 0.0};
  r.frames = skeletonFrames(5, 2.8);
  return r;
}

Horizon horizon() {
  Horizon h;
  h.time = 123.4;
  h.frames = skeletonFrames(4, 1.0);
  h.min_clearance = {1.7, 0.6, 0.31};
  return h;
}

MapVoxels map() {
  MapVoxels m;
  m.version = 88;
  m.stamp = 123.3;
  m.resolution = 0.1;
  m.centres = {{4.05f, 1.05f, 0.05f}, {4.05f, 1.15f, 0.05f}, {-2.95f, 3.05f, 1.95f}};
  m.truncated = false;
  return m;
}

Event event() {
  return Event{123.4, "stop", "Stopped: the operator's heartbeat lapsed.", "operator_link_lost", "s3"};
}

EdfSlice edfSlice() {
  EdfSlice s;
  s.version = 88;
  s.stamp = 123.3;
  s.z = 1.0f;
  s.x0 = -9.95f;
  s.y0 = -9.95f;
  s.resolution = 0.1f;
  s.max_distance = 3.0f;
  s.nx = 5;
  s.ny = 3;
  for (std::uint32_t i = 0; i < s.nx * s.ny; ++i) s.cells.push_back(static_cast<std::uint8_t>(17 * i));
  return s;
}

std::vector<Sample> serverSamples() {
  Event quiet = event();
  quiet.kind = "connection";
  quiet.text = "Viewer s4 connected.";
  quiet.code.clear();
  quiet.session = "s4";
  Welcome viewer = welcome();
  viewer.role = Role::kViewer;
  viewer.authority = false;
  viewer.modes.clear();
  MapVoxels empty_map;
  empty_map.resolution = 0.1;
  empty_map.truncated = true;
  EventHistory history;
  history.id = "h1";
  history.more = true;
  history.events.push_back({1797000000.25, 0.1, false, "service", "craneassist 0.1.0 started on the sim backend", "", ""});
  history.events.push_back({1797000012.5, 12.4, true, "stop", "Stopped by the operator.", "operator_stop", "s1"});
  EventHistory unreadable;
  unreadable.id = "h2";
  unreadable.error = "'/var/lib/craneassist/blackbox.db.1': cannot open: unable to open database file";
  return {
      {"welcome", welcomeJson(welcome())},
      {"welcome", welcomeJson(viewer)},
      {"ack", ackJson("g1")},
      {"ack", ackJson("g2", ErrorInfo{"forbidden", "A viewer cannot command."})},
      {"error", errorJson(ErrorInfo{"bad_json", "not JSON: parse error at line 1, column 2"})},
      {"status", statusJson(movingStatus())},
      {"status", statusJson(stoppedStatus())},
      {"status", statusJson(idleStatus())},
      {"reference", referenceJson(reference())},
      {"horizon", horizonJson(horizon())},
      {"map", mapJson(map())},
      {"map", mapJson(empty_map)},
      {"event", eventJson(event())},
      {"event", eventJson(quiet)},
      {"event_history", eventHistoryJson(history)},
      {"event_history", eventHistoryJson(unreadable)},
  };
}

std::vector<Sample> clientSamples() {
  return {
      {"hello", R"({"type":"hello","role":"operator","token":"cab-secret"})"},
      {"hello", R"({"type":"hello","role":"viewer","token":"","client":"Büro Süd, dashboard 2","protocol":1})"},
      {"heartbeat", R"({"type":"heartbeat"})"},
      {"joystick", R"({"type":"joystick","axes":[0,0.5,-1,1,0.25],"enable":true})"},
      {"goal", R"({"type":"goal","id":"g1","pose":{"x":5.5,"y":1.5,"z":1.5,"yaw":0.0}})"},
      {"goal", R"({"type":"goal","id":"g 2 ~!","pose":{"x":-50,"y":50,"z":30,"yaw":-6.3}})"},
      {"mode", R"({"type":"mode","id":"m1","mode":"assist"})"},
      {"stop", R"({"type":"stop","id":"s1"})"},
      {"resume", R"({"type":"resume","id":"r1"})"},
      {"claim", R"({"type":"claim","id":"c1"})"},
      {"release", R"({"type":"release","id":"l1"})"},
      {"subscribe",
       R"({"type":"subscribe","id":"s1","streams":{"status":{"rate_hz":10},"edf_slice":{"rate_hz":1,"z":1.0},"map":{"rate_hz":1,"radius":12}}})"},
      {"subscribe", R"({"type":"subscribe","id":"s2","streams":{"reference":{"rate_hz":1},"horizon":{"rate_hz":0}}})"},
      {"disturb", R"({"type":"disturb","id":"d1","force":[300,0,-5000],"duration":0.3})"},
      {"scene", R"({"type":"scene","id":"e1","op":"add","box":{"center":[4,1,1],"size":[0.6,0.6,2.0],"yaw":0}})"},
      {"scene", R"({"type":"scene","id":"e2","op":"add","cylinder":{"base":[3,-2,0],"radius":0.2,"height":6.0}})"},
      {"scene", R"({"type":"scene","id":"e3","op":"remove","object_id":"obj3"})"},
      {"scene", R"({"type":"scene","id":"e4","op":"clear"})"},
      {"history", R"({"type":"history","id":"h1"})"},
      {"history", R"({"type":"history","id":"h2","limit":500})"},
  };
}

std::vector<Sample> invalidSamples() {
  return {
      {"hello", R"({"type":"hello","role":"admin","token":"x"})"},
      {"hello", R"({"type":"hello","role":"viewer"})"},
      {"hello", R"({"type":"hello","role":"viewer","token":"x","protocol":0})"},
      {"hello", R"({"type":"hello","role":"viewer","token":"x","protocol":1.5})"},
      {"hello", R"({"type":"hello","role":"viewer","token":"x","client":"tab\there"})"},
      {"heartbeat", R"({"type":"heartbeat","id":"h1"})"},
      {"joystick", R"({"type":"joystick","axes":[0,0,0,0],"enable":true})"},
      {"joystick", R"({"type":"joystick","axes":[0,0,0,0,1.01],"enable":true})"},
      {"joystick", R"({"type":"joystick","axes":[0,0,0,0,0]})"},
      {"joystick", R"({"type":"joystick","axes":[0,0,0,0,0],"enable":1})"},
      {"goal", R"({"type":"goal","id":"g1","pose":{"x":50.5,"y":1.5,"z":1.5,"yaw":0.0}})"},
      {"goal", R"({"type":"goal","id":"g1","pose":{"x":5,"y":1.5,"z":1.5}})"},
      {"goal", R"({"type":"goal","id":"g1","pose":{"x":"NaN","y":1.5,"z":1.5,"yaw":0}})"},
      {"goal", R"({"type":"goal","id":"","pose":{"x":5,"y":1.5,"z":1.5,"yaw":0}})"},
      {"goal", R"({"type":"goal","id":"g\u00e91","pose":{"x":5,"y":1.5,"z":1.5,"yaw":0}})"},
      {"mode", R"({"type":"mode","id":"m1","mode":"fast"})"},
      {"stop", R"({"type":"stop"})"},
      {"subscribe", R"({"type":"subscribe","id":"s1","streams":{}})"},
      {"subscribe", R"({"type":"subscribe","id":"s1","streams":{"events":{"rate_hz":1}}})"},
      {"subscribe", R"({"type":"subscribe","id":"s1","streams":{"status":{"rate_hz":51}}})"},
      {"subscribe", R"({"type":"subscribe","id":"s1","streams":{"status":{"rate_hz":1,"z":1}}})"},
      {"subscribe", R"({"type":"subscribe","id":"s1","streams":{"map":{"rate_hz":1,"radius":0}}})"},
      {"disturb", R"({"type":"disturb","id":"d1","force":[300,0],"duration":0.3})"},
      {"disturb", R"({"type":"disturb","id":"d1","force":[300,0,0,0],"duration":0.3})"},
      {"disturb", R"({"type":"disturb","id":"d1","force":[300,0,5001],"duration":0.3})"},
      {"disturb", R"({"type":"disturb","id":"d1","force":[300,0,0],"duration":0})"},
      {"scene", R"({"type":"scene","id":"e1","op":"add"})"},
      {"scene", R"({"type":"scene","id":"e1","op":"add","box":{"center":[4,1,1],"size":[1,1,1]},"cylinder":{"base":[3,-2,0],"radius":0.2,"height":6}})"},
      {"scene", R"({"type":"scene","id":"e1","op":"add","box":{"center":[4,1,1],"size":[1,0,1]}})"},
      {"scene", R"({"type":"scene","id":"e1","op":"remove"})"},
      {"scene", R"({"type":"scene","id":"e1","op":"remove","object_id":"obj3","box":{"center":[4,1,1],"size":[1,1,1]}})"},
      {"scene", R"({"type":"scene","id":"e1","op":"clear","object_id":"obj3"})"},
      {"scene", R"({"type":"scene","id":"e1","op":"add","cylinder":{"base":[3,-2,0],"radius":6,"height":6}})"},
      {"history", R"({"type":"history","id":"h1","limit":0})"},
      {"history", R"({"type":"history","id":"h1","limit":501})"},
      {"history", R"({"type":"history","id":"h1","limit":2.5})"},
      {"history", R"({"type":"history","limit":10})"},
      {"event_history", R"({"type":"event_history","id":"h1","events":[],"more":false})"},
      {"ack", R"({"type":"ack","id":"g1","ok":false})"},
      {"ack", R"({"type":"ack","id":"g1","ok":true,"error":{"code":"forbidden","message":"no"}})"},
      {"error", R"({"type":"error","code":"Bad Code","message":"x"})"},
      {"event", R"({"type":"event","time":1,"kind":"gossip","text":"x","code":"","session":""})"},
      {"map", R"({"type":"map","version":1,"stamp":1,"resolution":0,"voxels":[],"truncated":false})"},
      {"status", R"({"type":"status"})"},
  };
}

}  // namespace craneassist::protocol::examples
