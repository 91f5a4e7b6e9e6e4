// The real crane's backend end to end, without hardware: the service on backend "crane"
// runs the whole pipeline from live LiDARs over UDP and from CAN. The CAN bus is the test
// seam (a socketpair); on its far end and on loopback UDP is the simulated machine
// (server/machine): the plant behind the valve frames and the joint sensors, and two Livox
// devices for the two column Avias that follow the machine's crane. Nothing of the service
// is replaced: the Livox driver, deskew, perception, planner, MPC and the CAN link all run
// as on the crane. Judged on the machine's true joints against the true geometry.
#include <gtest/gtest.h>

#include "server/can/can_socket.hpp"
#include "server/can/frame_map.hpp"
#include "server/configuration.hpp"
#include "server/lidar/livox_driver.hpp"
#include "server/machine/crane_machine.hpp"
#include "tests/api_test_support.hpp"

namespace craneassist::tests {
namespace {

const json* reachedOrStopped(const StatusRun& run) {
  if (!run.matched) return nullptr;
  return &run.seen.back();
}

TEST_F(Api, CraneBackendOnLiveLidarsAndCanReachesAGoalAndAvoidsAWallThatAppears) {
  // The machine starts where the simulated crane would (server.json's start_ee), in the
  // open yard.
  const server::Configuration sim_config = server::loadConfiguration(shippedTestConfig());
  const crane::CraneModel& model = sim_config.crane;
  const can::FrameMap map = can::loadFrameMap(kRoot + "/deploy/config/can.json");
  int bus[2];
  ASSERT_EQ(::socketpair(AF_UNIX, SOCK_SEQPACKET, 0, bus), 0);
  machine::CraneMachine machine(model, map, can::CanSocket::fromFd(bus[1]), sim_config.sim_start, sim_config.scene);

  // The two column Avias: the left one found by its broadcast code, the top one taken at
  // its address (both ways a driver finds its device).
  const std::uint16_t discovery = lidar::freeUdpPort();
  ServerConfig::LidarEntry left{.mount = "column_avia_left", .broadcast_code = "0TFDG3U99101431", .device_ip = "",
                                .host_ip = "127.0.0.1", .cmd_port = 0, .data_port = 0, .discovery_port = discovery};
  ServerConfig::LidarEntry top{.mount = "column_avia_top", .broadcast_code = "", .device_ip = "127.0.0.42",
                               .host_ip = "127.0.0.1", .cmd_port = 0, .data_port = 0, .discovery_port = 0};
  lidar::DeviceSimSettings d_left;
  d_left.address = "127.0.0.41";
  d_left.broadcast_code = left.broadcast_code;
  d_left.discovery_port = discovery;
  d_left.broadcast_s = 0.2;
  lidar::DeviceSimSettings d_top = d_left;
  d_top.address = top.device_ip;
  d_top.broadcast_code = "0TFDG3U99101432";
  machine.addLidar(left.mount, sim_config.perception, d_left);
  machine.addLidar(top.mount, sim_config.perception, d_top);
  machine.start();

  server::ServiceSeams seams;
  seams.can_fd = bus[0];
  start(
      [&](ServerConfig& c) {
        c.backend = "crane";
        c.replay_dir.clear();
        c.lidars = {left, top};
      },
      seams);
  json welcome;
  auto op = join("operator", &welcome);
  EXPECT_EQ(welcome.at("backend"), "crane");
  ASSERT_NO_FATAL_FAILURE(waitForMap(*op));
  const Clock::time_point mapped = Clock::now();
  // The operator presses the enable button (one held since before the start does not count).
  machine.pressEnable();

  // 1. A goal across open ground, reached.
  ASSERT_TRUE(op->send(msg::goal("g1", kGoalX, kGoalY, kGoalZ, 0)));
  const std::optional<json> a1 = op->ack("g1", 3.0);
  ASSERT_TRUE(a1.has_value());
  ASSERT_EQ(a1->at("ok"), true) << a1->dump();
  const StatusRun first = readStatusesUntil(
      *op, [](const json& s) { return s.at("state") == "reached" || s.at("state") == "stopped"; }, 60.0);
  ASSERT_TRUE(first.matched) << "neither reached nor stopped in 60 s; states " << joined(stateSequence(first.seen));
  ASSERT_EQ(first.seen.back().at("state"), "reached")
      << joined(stateSequence(first.seen)) << "; " << first.seen.back().at("stop_reason").dump();
  EXPECT_LT(distanceToGoal(first.seen.back(), kGoalX, kGoalY, kGoalZ), 0.1);

  // 2. A wall appears in the yard between the gripper and the start, and the sensors see
  // it: 2 m tall, radially from 4.3 m to 5.9 m at 16 degrees.
  const double angle = 16.0 * M_PI / 180.0;
  perception::Box wall;
  wall.center = Eigen::Vector3d(5.1 * std::cos(angle), 5.1 * std::sin(angle), 1.0);
  wall.size = Eigen::Vector3d(1.6, 0.3, 2.0);
  wall.yaw = angle;
  const Eigen::Vector3d near_face(4.3 * std::cos(angle), 4.3 * std::sin(angle), 1.5);
  EXPECT_GT(service_->perception().field()->occupiedDistance(near_face), 1.0) << "something is mapped where the wall will stand";
  machine.addBox(wall);
  const Clock::time_point added = Clock::now();
  double seen = 1e9;
  while (secondsSince(added) < 5.0 && (seen = service_->perception().field()->occupiedDistance(near_face)) > 0.15) {
    op->pump(0.1);
  }
  EXPECT_LT(seen, 0.15) << "the wall is not in the map 5 s after it appeared";

  // 3. Back to the start across it: reached around the wall, or a stop that says why, and
  // no collision sphere of the true crane ever inside the wall.
  TrueClearanceMonitor monitor(model, [&machine] { return machine.trueJoints(); }, wall);
  const double gx = 5.5, gy = 0.0, gz = 2.0;
  ASSERT_TRUE(op->send(msg::goal("g2", gx, gy, gz, 0)));
  const std::optional<json> a2 = op->ack("g2", 3.0);
  ASSERT_TRUE(a2.has_value());
  ASSERT_EQ(a2->at("ok"), true) << a2->dump();
  const StatusRun taken = readStatusesUntil(
      *op, [&](const json& s) { return !s.at("goal").is_null() && std::abs(s.at("goal").at("x").get<double>() - gx) < 1e-9 && s.at("state") != "reached"; },
      5.0);
  ASSERT_TRUE(taken.matched) << "the second goal was not taken up; states " << joined(stateSequence(taken.seen));
  const StatusRun second = readStatusesUntil(
      *op, [](const json& s) { return s.at("state") == "reached" || s.at("state") == "stopped" || s.at("state") == "fault"; },
      60.0);
  monitor.stop();
  const std::vector<std::string> states = stateSequence(second.seen);
  const json* end = reachedOrStopped(second);
  ASSERT_NE(end, nullptr) << "neither reached nor stopped in 60 s; states " << joined(states);
  if (end->at("state") == "reached") {
    EXPECT_LT(distanceToGoal(*end, gx, gy, gz), 0.1);
  } else {
    EXPECT_EQ(end->at("state"), "stopped") << joined(states);
    EXPECT_EQ(stopCode(*end), "blocked_by_obstacle") << end->at("stop_reason").dump();
  }
  EXPECT_GT(monitor.samples(), 100);
  EXPECT_GT(monitor.minimum(), 0.0) << "a collision sphere of the crane entered the wall";

  // The links on the way: nothing lost on loopback, no valve timeout at the machine, every
  // live frame through to a snapshot.
  const machine::MachineCounters mc = machine.counters();
  EXPECT_EQ(mc.valve_timeouts, 0u) << "the valve controller's own timeout fired while the service ran";
  EXPECT_GT(mc.valve_frames_moving, 100u);
  // The Avia's 2500 packets a second, and each sensor's 10 frames a second into the map
  // (all but a tenth of them) since the first map.
  const double running_s = secondsSince(mapped);
  for (const lidar::DeviceSimStats& d : machine.lidarStats()) {
    EXPECT_TRUE(d.sampling);
    EXPECT_GT(static_cast<double>(d.packets_sent), 2500 * running_s);
    EXPECT_EQ(d.packets_dropped, 0u);
  }
  const server::PerceptionStats ps = service_->perception().stats();
  EXPECT_GT(static_cast<double>(ps.delivered), 0.9 * 2 * 10 * running_s);
  // The status tells each link: both sampling, their last clouds fresh, nothing lost.
  const json& links = second.seen.back().at("lidars");
  ASSERT_EQ(links.size(), 2u) << links.dump();
  for (const json& l : links) {
    EXPECT_EQ(l.at("state"), "sampling") << l.dump();
    EXPECT_LT(l.at("age").get<double>(), 0.5) << l.dump();
    EXPECT_GT(l.at("packets").get<std::uint64_t>(), 2500 * 5) << l.dump();
    EXPECT_EQ(l.at("lost"), 0) << l.dump();
    EXPECT_EQ(l.at("corrupt"), 0) << l.dump();
  }
  EXPECT_EQ(links[0].at("name"), "column_avia_left");
  std::cout << "[ info ] crane backend end to end: goal 1 reached; wall goal: states " << joined(states)
            << "; true clearance to the wall min " << monitor.minimum() << " m over " << monitor.samples()
            << " samples; valve frames " << mc.valve_frames << " (" << mc.valve_frames_moving << " moving); frames to snapshot "
            << ps.delivered << ", last packet to published snapshot p50 / p95 / max " << ps.delivery_ms_p50 << " / "
            << ps.delivery_ms_p95 << " / " << ps.delivery_ms_max << " ms\n";
}

}  // namespace
}  // namespace craneassist::tests
