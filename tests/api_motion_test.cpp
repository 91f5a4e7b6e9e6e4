// API tests, the crane moving: a goal end to end, out of reach, the operator-link watchdog,
// scene edits, stops, watchdogs by fault injection, the real-crane backend on replayed clouds,
// the joystick; against the service on the simulated crane through real sockets on
// 127.0.0.1 (tests/api_test_support.hpp). The crane moves in real time, so these take their seconds.
#include <gtest/gtest.h>

#include "tests/api_test_support.hpp"

namespace craneassist::tests {
namespace {

// ---- 4. a goal, end to end -------------------------------------------------------------

TEST_F(Api, OperatorGoalIsAckedPlannedFollowedAndReachedWithin5Centimetres) {
  start();
  json welcome;
  auto op = join("operator", &welcome);
  EXPECT_EQ(welcome.at("role"), "operator");
  EXPECT_EQ(welcome.at("authority"), true) << "the only operator should hold command authority";
  ASSERT_NO_FATAL_FAILURE(waitForMap(*op));

  ASSERT_TRUE(op->send(msg::goal("g1", kGoalX, kGoalY, kGoalZ, 0)));
  const std::optional<json> a = op->ack("g1", 3.0);
  ASSERT_TRUE(a.has_value());
  EXPECT_EQ(a->at("id"), "g1");
  EXPECT_EQ(a->at("ok"), true) << a->dump();
  EXPECT_FALSE(a->contains("error"));

  const StatusRun run = readStatusesUntil(*op, stateIs("reached"), 45.0);
  const std::vector<std::string> states = stateSequence(run.seen);
  ASSERT_TRUE(run.matched) << "not reached in 45 s; states " << joined(states) << "; last "
                           << (run.seen.empty() ? "-" : run.seen.back().dump());
  EXPECT_TRUE(inOrder(states, {"planning", "moving", "reached"})) << joined(states);
  for (const std::string& s : states) {
    EXPECT_TRUE(s == "idle" || s == "planning" || s == "moving" || s == "reached") << "unexpected state " << s;
  }
  const json& goal = run.seen.back().at("goal");
  ASSERT_FALSE(goal.is_null());
  EXPECT_NEAR(goal.at("x").get<double>(), kGoalX, 1e-9);
  EXPECT_NEAR(goal.at("y").get<double>(), kGoalY, 1e-9);
  EXPECT_NEAR(goal.at("z").get<double>(), kGoalZ, 1e-9);

  // Held for 5 s (2.5 pendulum periods): the gripper then within 5 cm of the goal. While
  // the state says "reached" the gripper is at the goal (status.schema.json), so within
  // navigator.json's reached_tolerance (+2 cm for the sim's noise and the residual sway).
  const json navigator = readJson(config_.navigator_file);
  const double reached_tolerance = navigator.at("reached_tolerance").get<double>();
  const Clock::time_point reached_at = Clock::now();
  const StatusRun settle = readStatusesUntil(*op, [&](const json&) { return secondsSince(reached_at) >= 5.0; }, 6.0);
  std::ostringstream track;  // distance to the goal, sway and speed since "reached", for failure messages
  double worst_reached = distanceToGoal(run.seen.back(), kGoalX, kGoalY, kGoalZ);
  for (const json& s : settle.seen) {
    if (s.at("state") == "reached") worst_reached = std::max(worst_reached, distanceToGoal(s, kGoalX, kGoalY, kGoalZ));
    track << "\n  seq " << s.at("seq") << " " << s.at("state").get<std::string>() << " d "
          << distanceToGoal(s, kGoalX, kGoalY, kGoalZ) << " sway " << s.at("sway_angles").dump() << " |qd_A| "
          << maxActuatedSpeed(s);
  }
  ASSERT_TRUE(settle.matched) << "status stopped coming" << track.str();
  const json last = settle.seen.back();
  EXPECT_EQ(last.at("state"), "reached");
  EXPECT_LT(distanceToGoal(last, kGoalX, kGoalY, kGoalZ), 0.05) << "at rest at " << last.at("gripper").dump() << track.str();
  EXPECT_LE(worst_reached, reached_tolerance + 0.02) << "state reached with the gripper that far from the goal"
                                                     << track.str();
  EXPECT_TRUE(last.at("stop_reason").is_null()) << last.at("stop_reason").dump();
}

// ---- 5. out of reach ------------------------------------------------------------------------

TEST_F(Api, GoalOutOfReachIsRefusedAsGoalUnreachable) {
  // 14 m from the column: beyond crane.json's reach (0.25 + 4.2 + 3.1 + 2.0 = 9.55 m).
  start();
  auto op = join("operator");
  ASSERT_TRUE(op->send(msg::goal("far", 14.0, 0.0, 1.5, 0.0)));
  const std::optional<json> a = op->ack("far", 5.0);
  ASSERT_TRUE(a.has_value());
  EXPECT_EQ(a->at("ok"), false);
  EXPECT_EQ(a->at("error").at("code"), "goal_unreachable") << a->dump();
  op->pump(0.5);
  EXPECT_NE(op->allOf("status").back().at("state"), "moving");
  EXPECT_NE(op->allOf("status").back().at("state"), "planning");
}

TEST_F(Api, AGoalAckedAndThenOvertakenByAModeChangeIsReportedAsARefusalNotDroppedSilently) {
  start();
  json welcome;
  auto op = join("operator", &welcome);
  ASSERT_NO_FATAL_FAILURE(waitForMap(*op));
  // In one burst: the hub acks the goal against the last status (still auto), and the
  // control loop then takes the mode change first, in the same cycle.
  ASSERT_TRUE(op->send(json{{"type", "mode"}, {"id", "m1"}, {"mode", "manual"}}));
  ASSERT_TRUE(op->send(msg::goal("g1", kGoalX, kGoalY, kGoalZ, 0)));
  const std::optional<json> m = op->ack("m1", 2.0);
  ASSERT_TRUE(m.has_value());
  EXPECT_EQ(m->at("ok"), true) << m->dump();
  const std::optional<json> g = op->ack("g1", 2.0);
  ASSERT_TRUE(g.has_value());
  if (g->at("ok") == true) {
    const std::optional<json> e = op->waitFor(
        [](const json& j) { return j.at("type") == "event" && j.at("kind") == "refusal"; }, 2.0);
    ASSERT_TRUE(e.has_value()) << "a goal was acked and then dropped without a word";
    EXPECT_EQ(e->at("code"), "wrong_mode") << e->dump();
    EXPECT_EQ(e->at("session"), welcome.at("session")) << e->dump();
  } else {
    // A status with the new mode came between the two: refused at once, as it should be.
    EXPECT_EQ(g->at("error").at("code"), "wrong_mode") << g->dump();
    std::printf("the mode's status overtook the goal: refused by the hub (the loop's path not exercised)\n");
  }
  op->pump(1.0);
  for (const json& st : op->allOf("status")) {
    EXPECT_NE(st.at("state"), "planning");
    EXPECT_NE(st.at("state"), "moving");
  }
  EXPECT_EQ(op->allOf("status").back().at("mode"), "manual");
}

// ---- 7. operator link watchdog -------------------------------------------------------------

TEST_F(Api, OperatorSilentMidMoveStopsTheCraneWithOperatorLinkLost) {
  start();
  auto op = join("operator");
  ASSERT_NO_FATAL_FAILURE(driveTo(*op, "g1", kGoalX, kGoalY, kGoalZ));
  op->pump(1.0);
  op->setHeartbeat(false);
  const Clock::time_point silent = Clock::now();

  const StatusRun lost = readStatusesUntil(*op, stopCodeIs("operator_link_lost"), 3.0);
  const double after_s = secondsSince(silent);
  ASSERT_TRUE(lost.matched) << "no operator_link_lost; states " << joined(stateSequence(lost.seen));
  // server.json: operator_heartbeat_s 0.5, plus one control cycle and the last heartbeat's age.
  EXPECT_LE(after_s, config_.operator_heartbeat_s + 0.6);
  const std::string state_then = lost.seen.back().at("state").get<std::string>();
  EXPECT_TRUE(state_then == "stopping" || state_then == "stopped") << state_then;

  const StatusRun rest = readStatusesUntil(*op, stateIs("stopped"), 10.0);
  std::vector<json> all = lost.seen;
  all.insert(all.end(), rest.seen.begin(), rest.seen.end());
  ASSERT_TRUE(rest.matched) << "not stopped in 10 s; states " << joined(stateSequence(all));
  EXPECT_TRUE(inOrder(stateSequence(all), {"moving", "stopping", "stopped"})) << joined(stateSequence(all));
  EXPECT_EQ(stopCode(rest.seen.back()), "operator_link_lost");
  // Comes to rest (navigator.json's stopped_velocity 0.02, plus the sim's velocity noise)
  // and stays stopped: the goal is not taken up again.
  const StatusRun still = readUntilAtRest(*op, 0.03, 8.0);
  ASSERT_TRUE(still.matched) << "not at rest 8 s after stopped";
  EXPECT_EQ(still.seen.back().at("state"), "stopped");
  EXPECT_EQ(stopCode(still.seen.back()), "operator_link_lost");
}

// ---- 9. scene edits ----------------------------------------------------------------------------

TEST_F(Api, BoxAddedAcrossThePathIsNeverHitAndTheGoalIsReachedOrTheCraneStopsBlocked) {
  start();
  ASSERT_NE(service_->sim(), nullptr);
  auto op = join("operator");
  // A 2 m tall wall on the arc from the start (5.5, 0) to the goal (4, 2.5): radially
  // from 4.3 m to 5.9 m at 16 degrees, where the gripper passes at about 5.1 m, 1.75 m up.
  const double angle = 16.0 * M_PI / 180.0;
  const std::array<double, 3> center = {5.1 * std::cos(angle), 5.1 * std::sin(angle), 1.0};
  const std::array<double, 3> size = {1.6, 0.3, 2.0};
  perception::Box box;
  box.center = Eigen::Vector3d(center[0], center[1], center[2]);
  box.size = Eigen::Vector3d(size[0], size[1], size[2]);
  box.yaw = angle;
  ASSERT_NO_FATAL_FAILURE(waitForMap(*op));
  // The middle of the wall's end that faces the column, 1.5 m up: the column's sensors
  // look straight at it. Before the wall, the nearest occupied cell there is the ground.
  const Eigen::Vector3d near_face(4.3 * std::cos(angle), 4.3 * std::sin(angle), 1.5);
  const double occupied_before = service_->perception().field()->occupiedDistance(near_face);
  EXPECT_GT(occupied_before, 1.0) << "something is mapped where the wall will stand";
  ASSERT_TRUE(op->send(msg::sceneAddBox("wall", center, size, angle)));
  const std::optional<json> added = op->ack("wall", 3.0);
  ASSERT_TRUE(added.has_value());
  ASSERT_EQ(added->at("ok"), true) << added->dump();

  // Let the LiDAR see it (10 Hz scans) before planning.
  const std::uint64_t version = op->allOf("status").back().at("map_version").get<std::uint64_t>();
  const StatusRun mapped = readStatusesUntil(
      *op, [&](const json& s) { return s.at("map_version").get<std::uint64_t>() >= version + 10; }, 5.0);
  ASSERT_TRUE(mapped.matched) << "the map did not update";
  // The wall is in the map: its face is within a cell of an occupied one.
  const double occupied_after = service_->perception().field()->occupiedDistance(near_face);
  EXPECT_LT(occupied_after, 0.15) << "the wall does not seem to be in the map";
  TrueClearanceMonitor monitor(service_->sim()->model(), [this] { return service_->sim()->trueJoints(); }, box);

  ASSERT_TRUE(op->send(msg::goal("g1", kGoalX, kGoalY, kGoalZ, 0)));
  const std::optional<json> a = op->ack("g1", 3.0);
  ASSERT_TRUE(a.has_value());
  ASSERT_EQ(a->at("ok"), true) << a->dump();

  const StatusRun run = readStatusesUntil(
      *op,
      [](const json& s) {
        return s.at("state") == "reached" || s.at("state") == "stopped" || s.at("state") == "fault";
      },
      60.0);
  monitor.stop();
  const std::vector<std::string> states = stateSequence(run.seen);
  ASSERT_TRUE(run.matched) << "neither reached nor stopped in 60 s; states " << joined(states);
  const json& end = run.seen.back();
  if (end.at("state") == "reached") {
    EXPECT_LT(distanceToGoal(end, kGoalX, kGoalY, kGoalZ), 0.1);
  } else {
    EXPECT_EQ(end.at("state"), "stopped") << joined(states);
    EXPECT_EQ(stopCode(end), "blocked_by_obstacle") << end.at("stop_reason").dump();
  }
  std::cout << "[ info ] wall test: states " << joined(states) << ", true clearance min " << monitor.minimum()
            << " m over " << monitor.samples() << " samples\n";
  EXPECT_GT(monitor.samples(), 100);
  EXPECT_GT(monitor.minimum(), 0.0) << "a collision sphere of the crane entered the wall";
  for (const json& s : run.seen) {
    const json& g = s.at("gripper");
    const Eigen::Vector3d p(g.at("x").get<double>(), g.at("y").get<double>(), g.at("z").get<double>());
    EXPECT_GT(perception::distanceToBox(box, p), 0.0) << "grapple centre inside the wall at seq " << s.at("seq");
  }
}

TEST_F(Api, SceneObjectIsNamedByTheAddCommandsIdAndRemovedByIt) {
  // scene.schema.json: "an object added by scene add is named by that add's command id".
  start();
  auto op = join("operator");
  ASSERT_TRUE(op->send(msg::sceneAddBox("crate", {3.0, -3.0, 0.5}, {1.0, 1.0, 1.0})));
  std::optional<json> a = op->ack("crate", 3.0);
  ASSERT_TRUE(a.has_value());
  ASSERT_EQ(a->at("ok"), true) << a->dump();
  std::set<std::string> ids;
  for (const server::SceneObject& o : service_->sim()->objects()) ids.insert(o.id);
  EXPECT_EQ(ids.count("crate"), 1u) << "objects in the sim: " << ids.size();

  ASSERT_TRUE(op->send(msg::sceneRemove("rm1", "crate")));
  a = op->ack("rm1", 3.0);
  ASSERT_TRUE(a.has_value());
  EXPECT_EQ(a->at("ok"), true) << a->dump();

  ASSERT_TRUE(op->send(msg::sceneRemove("rm2", "no-such-object")));
  a = op->ack("rm2", 3.0);
  ASSERT_TRUE(a.has_value());
  EXPECT_EQ(a->at("ok"), false);
  EXPECT_EQ(a->at("error").at("code"), "unknown_object");
}

// ---- 10. stop -------------------------------------------------------------------------------------

TEST_F(Api, StopMidMoveBrakesToRestWithinTheAccelerationLimits) {
  start();
  const std::array<double, 5> a_max = accelerationLimits(config_.crane_file);
  auto op = join("operator");
  ASSERT_NO_FATAL_FAILURE(driveTo(*op, "g1", kGoalX, kGoalY, kGoalZ));
  op->pump(2.0);
  const std::size_t moving_from = op->allOf("status").size();  // statuses before the stop, for the velocity check

  ASSERT_TRUE(op->send(msg::stop("s1")));
  const std::optional<json> a = op->ack("s1", 2.0);
  ASSERT_TRUE(a.has_value());
  EXPECT_EQ(a->at("ok"), true) << a->dump();

  const StatusRun run = readStatusesUntil(*op, stateIs("stopped"), 10.0);
  ASSERT_TRUE(run.matched) << "not stopped in 10 s; states " << joined(stateSequence(run.seen));
  EXPECT_EQ(stopCode(run.seen.back()), "operator_stop");
  op->pump(0.5);

  const std::vector<json> all = op->allOf("status");
  const std::vector<json> around(all.begin() + static_cast<long>(std::max<std::size_t>(moving_from, 10) - 10), all.end());
  const std::vector<std::string> states = stateSequence(around);
  EXPECT_TRUE(inOrder(states, {"moving", "stopping", "stopped"})) << joined(states);

  // It was moving, so that braking means something.
  double peak = 0;
  for (const json& s : around) peak = std::max(peak, maxActuatedSpeed(s));
  EXPECT_GT(peak, 0.05) << "the crane hardly moved before the stop";

  // No velocity jump: between consecutive status frames each actuated joint's velocity
  // changes by at most its crane.json max_acceleration x dt, with 50 % for the plant's
  // deliberate actuator mismatch and 0.015 for the sim's velocity noise (sigma 0.002).
  for (std::size_t k = 1; k < around.size(); ++k) {
    const double dt = around[k].at("time").get<double>() - around[k - 1].at("time").get<double>();
    for (int i = 0; i < 5; ++i) {
      const double dv = std::abs(around[k].at("qd")[i].get<double>() - around[k - 1].at("qd")[i].get<double>());
      EXPECT_LE(dv, a_max[i] * dt * 1.5 + 0.015)
          << "joint " << i << " between seq " << around[k - 1].at("seq") << " and " << around[k].at("seq") << " ("
          << around[k - 1].at("state") << " -> " << around[k].at("state") << ")";
    }
  }
  // And it comes to rest, still stopped for the operator.
  const StatusRun still = readUntilAtRest(*op, 0.03, 8.0);
  ASSERT_TRUE(still.matched) << "not at rest 8 s after the stop";
  EXPECT_EQ(still.seen.back().at("state"), "stopped");
  EXPECT_EQ(stopCode(still.seen.back()), "operator_stop");
}

TEST_F(Api, CraneStandsStillOnceTheStateSaysStopped) {
  // status.schema.json: "stopped: held after a stop". Once the state says stopped, the
  // actuated joints stay below navigator.json's stopped_velocity (the very test that
  // ends "stopping"), plus 0.015 for the sim's velocity noise, for the next 3 s. The load
  // is set swinging first (a 400 N sideways pull for 0.4 s on the ~315 kg gripper: about
  // 0.5 m/s), so that the stop comes with the sway a real load has.
  start();
  const double stopped_velocity = readJson(config_.navigator_file).at("stopped_velocity").get<double>();
  auto op = join("operator");
  ASSERT_NO_FATAL_FAILURE(driveTo(*op, "g1", kGoalX, kGoalY, kGoalZ));
  op->pump(1.5);
  ASSERT_TRUE(op->send(msg::disturb("pull", {0.0, 400.0, 0.0}, 0.4)));
  const std::optional<json> pulled = op->ack("pull", 2.0);
  ASSERT_TRUE(pulled.has_value());
  ASSERT_EQ(pulled->at("ok"), true) << pulled->dump();
  op->pump(0.5);
  ASSERT_TRUE(op->send(msg::stop("s1")));
  const StatusRun run = readStatusesUntil(*op, stateIs("stopped"), 10.0);
  ASSERT_TRUE(run.matched) << "not stopped in 10 s; states " << joined(stateSequence(run.seen));
  const Clock::time_point stopped_at = Clock::now();
  const StatusRun held = readStatusesUntil(*op, [&](const json&) { return secondsSince(stopped_at) >= 3.0; }, 4.0);
  double worst = 0;
  std::ostringstream track;
  for (const json& s : held.seen) {
    worst = std::max(worst, maxActuatedSpeed(s));
    EXPECT_EQ(s.at("state"), "stopped") << "seq " << s.at("seq");
    track << "\n  seq " << s.at("seq") << " " << s.at("state").get<std::string>() << " |qd_A| " << maxActuatedSpeed(s)
          << " sway rates " << s.at("sway_rates").dump();
  }
  EXPECT_LT(worst, stopped_velocity + 0.015) << "the crane moves while stopped:" << track.str();
}

// ---- 11. watchdogs by fault injection --------------------------------------------------------

TEST_F(Api, JointFeedbackWithheldMidMoveStopsWithJointFeedbackStale) {
  start();
  auto op = join("operator");
  ASSERT_NO_FATAL_FAILURE(driveTo(*op, "g1", kGoalX, kGoalY, kGoalZ));
  op->pump(1.0);
  service_->sim()->withholdJoints(1.0);
  const Clock::time_point t0 = Clock::now();
  const StatusRun run = readStatusesUntil(*op, stopCodeIs("joint_feedback_stale"), 3.0);
  ASSERT_TRUE(run.matched) << "no joint_feedback_stale; states " << joined(stateSequence(run.seen));
  // server.json: joint_feedback_s 0.2, plus a control cycle and delivery.
  EXPECT_LE(secondsSince(t0), config_.joint_feedback_s + 0.4);
  // Feedback returns after 1 s; the crane is then held, not driven on.
  const StatusRun rest = readStatusesUntil(*op, stateIs("stopped"), 8.0);
  ASSERT_TRUE(rest.matched) << "not stopped; states " << joined(stateSequence(rest.seen));
  EXPECT_EQ(stopCode(rest.seen.back()), "joint_feedback_stale");
}

TEST_F(Api, ScansWithheldMidMoveStopWithMapStale) {
  start();
  const json navigator = readJson(config_.navigator_file);
  const double map_stale_s = navigator.at("map_stale_s").get<double>();
  auto op = join("operator");
  ASSERT_NO_FATAL_FAILURE(driveTo(*op, "g1", kGoalX, kGoalY, kGoalZ));
  op->pump(1.0);
  service_->sim()->withholdScans(2.0);
  const Clock::time_point t0 = Clock::now();
  const StatusRun run = readStatusesUntil(*op, stopCodeIs("map_stale"), map_stale_s + 2.0);
  ASSERT_TRUE(run.matched) << "no map_stale; states " << joined(stateSequence(run.seen));
  const double after_s = secondsSince(t0);
  std::cout << "[ info ] map_stale " << after_s << " s after the scans stopped\n";
  EXPECT_LE(after_s, map_stale_s + 0.6);
  const std::string st = run.seen.back().at("state").get<std::string>();
  EXPECT_TRUE(st == "stopping" || st == "stopped") << st;
}

// ---- the real-crane backend -----------------------------------------------------------------

TEST_F(Api, CraneBackendMapsFromReplayedCloudsAndRefusesGoalsWithoutJointFeedback) {
  // Five scans of the tall-obstacle yard by the simulated Avia, written as .pcd files (world
  // frame, sensor position in VIEWPOINT) as the replay directory expects them.
  const std::string dir = ::testing::TempDir() + "/craneassist_replay";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  {
    const crane::CraneModel model = crane::loadCraneModel(kRoot + "/deploy/config/crane.json");
    const perception::PerceptionConfig pc = perception::loadPerceptionConfig(kRoot + "/deploy/config/perception.json");
    perception::SimulatedLidar lidar(model, perception::lidarMount(model.lidar_mounts[0]),
                                     perception::lidarConfig(pc, model.lidar_mounts[0], 0));
    const perception::Scene scene = perception::parseScene(readJson(kRoot + "/deploy/scenes/yard_tall_obstacle.json"));
    crane::JointVectorD q = crane::JointVectorD::Zero();
    q[crane::kBoom] = 0.6;
    q[crane::kArm] = -1.6;
    for (int k = 0; k < 5; ++k) {
      perception::writePointCloud(dir + "/scan_" + std::to_string(k) + ".pcd", lidar.scan(scene, q, 0.1 * k));
    }
  }
  // The CAN bus is the test seam: one end of a socketpair is the backend's socket, this
  // test holds the other and sends nothing on it (no sensors, no joysticks).
  int bus[2];
  ASSERT_EQ(::socketpair(AF_UNIX, SOCK_SEQPACKET, 0, bus), 0);
  server::ServiceSeams seams;
  seams.can_fd = bus[0];
  start(
      [&](ServerConfig& c) {
        c.backend = "crane";
        c.replay_dir = dir;
      },
      seams);
  json welcome;
  auto viewer = join("viewer", &welcome);
  EXPECT_EQ(welcome.at("backend"), "crane");
  // The replayed clouds build the map; no joint reading arrives on the bus, so the loop
  // reports joint_feedback_stale and does not run the MPC.
  const StatusRun run = readStatusesUntil(*viewer, [](const json& s) { return s.at("map_version").get<std::uint64_t>() >= 3; }, 10.0);
  ASSERT_TRUE(run.matched) << "the replayed clouds built no map";
  const json& s = run.seen.back();
  ASSERT_FALSE(s.at("stop_reason").is_null());
  EXPECT_EQ(s.at("stop_reason").at("code"), "joint_feedback_stale");
  EXPECT_EQ(s.at("solver_status"), "not_run");

  auto op = join("operator");
  ASSERT_TRUE(op->send(msg::goal("g1", kGoalX, kGoalY, kGoalZ, 0.0)));
  const std::optional<json> a = op->ack("g1", 3.0);
  ASSERT_TRUE(a.has_value());
  EXPECT_EQ(a->at("ok"), false);
  EXPECT_EQ(a->at("error").at("code"), "joint_feedback_stale") << a->dump();
  // Sim-only commands are refused on the real crane.
  ASSERT_TRUE(op->send(R"({"type":"disturb","id":"d1","force":[300,0,0],"duration":0.3})"));
  const std::optional<json> d = op->ack("d1", 3.0);
  ASSERT_TRUE(d.has_value());
  EXPECT_EQ(d->at("error").at("code"), "not_simulated");
  // What reached the bus meanwhile: valve frames, every one of them neutral.
  service_->shutdown();
  int frames = 0, moving = 0;
  can_frame f{};
  while (::recv(bus[1], &f, sizeof f, MSG_DONTWAIT) == static_cast<ssize_t>(sizeof f)) {
    ++frames;
    for (int i = 0; i < f.can_dlc; ++i) moving += f.data[i] != 0;
  }
  ::close(bus[1]);
  EXPECT_GT(frames, 0) << "the backend sent no valve frames";
  EXPECT_EQ(moving, 0) << "a valve was commanded without joint feedback";
}

// ---- the joystick (simulated backend) ----------------------------------------------------

TEST_F(Api, JoystickInAssistModeSlewsTheCraneAndItsSilenceStopsWithJoystickLost) {
  start();
  json welcome;
  auto op = join("operator", &welcome);
  auto viewer = join("viewer");
  EXPECT_EQ(welcome.at("modes"), json({"manual", "assist", "tip", "auto"}));
  ASSERT_NO_FATAL_FAILURE(waitForMap(*op));
  // A second of scans first, as the scenarios map before they move: on the first scan
  // alone much of the slew's sweep is still unobserved, and the gate rightly creeps there
  // (seen once: 0.19 rad in 3 s instead of about 0.6).
  ASSERT_TRUE(readStatusesUntil(*op, [](const json& s) { return s.at("map_version").get<std::uint64_t>() >= 10; }, 5.0).matched);

  ASSERT_TRUE(op->send(json{{"type", "mode"}, {"id", "m1"}, {"mode", "assist"}}));
  const std::optional<json> a = op->ack("m1", 2.0);
  ASSERT_TRUE(a.has_value());
  EXPECT_EQ(a->at("ok"), true) << a->dump();
  ASSERT_TRUE(readStatusesUntil(*op, [](const json& s) { return s.at("mode") == "assist"; }, 2.0).matched);

  // A goal is for auto mode; a viewer's sticks are refused, its connection stays.
  ASSERT_TRUE(op->send(msg::goal("g1", kGoalX, kGoalY, kGoalZ, 0)));
  const std::optional<json> g = op->ack("g1", 2.0);
  ASSERT_TRUE(g.has_value());
  EXPECT_EQ(g->at("error").at("code"), "wrong_mode") << g->dump();
  const json sticks = {{"type", "joystick"}, {"axes", {0.6, 0, 0, 0, 0}}, {"enable", false}};
  ASSERT_TRUE(viewer->send(sticks));
  const std::optional<json> e = viewer->next("error", 2.0);
  ASSERT_TRUE(e.has_value());
  EXPECT_EQ(e->at("code"), "forbidden");
  EXPECT_FALSE(viewer->closed().has_value());

  // 3 s of 0.6 slew at 20 Hz: the crane slews (assist: 0.6 of the slew's velocity limit).
  const double slew0 = op->allOf("status").back().at("q").at(0).get<double>();
  for (int i = 0; i < 60; ++i) {
    ASSERT_TRUE(op->send(sticks));
    op->pump(0.05);
  }
  const json during = op->allOf("status").back();
  EXPECT_EQ(during.at("state"), "moving") << during.dump();
  EXPECT_EQ(during.at("mode"), "assist");
  EXPECT_GT(during.at("q").at(0).get<double>() - slew0, 0.2) << "the slew hardly moved: " << during.dump();
  EXPECT_GT(during.at("qd").at(0).get<double>(), 0.05);

  // The sticks fall silent mid-move: joystick_lost (server.json joystick_s 0.2 s, plus a
  // control cycle and delivery), then at rest.
  const auto silent = Clock::now();
  const StatusRun lost = readStatusesUntil(*op, stopCodeIs("joystick_lost"), 3.0);
  ASSERT_TRUE(lost.matched) << "no joystick_lost; states " << joined(stateSequence(lost.seen));
  EXPECT_LT(secondsSince(silent), 0.6);
  const StatusRun rest = readStatusesUntil(*op, stateIs("stopped"), 10.0);
  ASSERT_TRUE(rest.matched) << "not stopped; states " << joined(stateSequence(rest.seen));
  EXPECT_EQ(stopCode(rest.seen.back()), "joystick_lost");
}

}  // namespace
}  // namespace craneassist::tests
