// The simulated machine against the service's own CAN side (can::CanLink) over the seam:
// valve frames drive the plant, the joint sensors report it, the joysticks hold enable, and
// the valve controller's own timeout closes the spools when the frames stop, as a real one
// does when the service dies.
#include <gtest/gtest.h>

#include <sys/socket.h>

#include <chrono>
#include <cmath>
#include <thread>

#include "control/crane/actuator.hpp"
#include "control/crane/parameters.hpp"
#include "server/can/can_link.hpp"
#include "server/can/can_socket.hpp"
#include "server/can/frame_map.hpp"
#include "server/machine/crane_machine.hpp"

using namespace craneassist;

namespace {

const std::string kConfigDir = std::string(CRANEASSIST_SOURCE_DIR) + "/deploy/config";

double now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

struct Bench {
  explicit Bench(machine::MachineSettings settings = {}) : model(crane::loadCraneModel(kConfigDir + "/crane.json")), map(can::loadFrameMap(kConfigDir + "/can.json")) {
    int sv[2];
    if (::socketpair(AF_UNIX, SOCK_SEQPACKET, 0, sv) != 0) throw std::runtime_error("socketpair failed");
    q0[crane::kBoom] = 0.6;
    q0[crane::kArm] = -1.6;
    q0[crane::kTelescope] = 0.5;
    machine = std::make_unique<machine::CraneMachine>(model, map, can::CanSocket::fromFd(sv[1]), q0, perception::Scene{}, settings);
    link = std::make_unique<can::CanLink>(map, can::CanSocket::fromFd(sv[0]), now());
    machine->start();
  }
  // The service's side for `seconds`: a valve slot every period, `spools` held.
  void drive(const can::ValveCommand& spools, double seconds) {
    const double end = now() + seconds;
    while (now() < end) {
      link->sendValves(spools, now());
      link->poll(now());
      std::this_thread::sleep_for(std::chrono::duration<double>(map.valve_period_s));
    }
  }
  // Reads the bus for `seconds` without sending.
  void listen(double seconds) {
    const double end = now() + seconds;
    while (now() < end) {
      link->receive(now());
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  }
  crane::CraneModel model;
  can::FrameMap map;
  crane::JointVectorD q0 = crane::JointVectorD::Zero();
  std::unique_ptr<machine::CraneMachine> machine;
  std::unique_ptr<can::CanLink> link;
};

TEST(CraneMachine, ValveFramesDriveThePlantAndItsSensorsAndJoysticksReportIt) {
  Bench b;
  can::ValveCommand open;
  open.spool[crane::kSlew] = 0.5;
  const double slew0 = b.machine->trueJoints()[crane::kSlew];
  b.drive(open, 2.0);
  const double moved = b.machine->trueJoints()[crane::kSlew] - slew0;
  // Half a spool at the nominal valve curve for 2 s, less the plant's latency and its own
  // valve (crane.json plant: gain 0.95, more deadband, 0.05 s latency, a first-order actuator).
  const double nominal = crane::valveToVelocity(b.model.actuators[crane::kSlew].valve, 0.5) * 2.0;
  EXPECT_GT(moved, 0.6 * nominal) << "moved " << moved << " rad of a nominal " << nominal;
  EXPECT_LT(moved, 1.05 * nominal);
  // The joint sensors say where it is (to the map's resolution and the plant's noise).
  ASSERT_TRUE(b.link->joint(crane::kSlew).has_value());
  EXPECT_NEAR(*b.link->joint(crane::kSlew), b.machine->trueJoints()[crane::kSlew], 0.02);
  EXPECT_NEAR(*b.link->joint(crane::kBoom), 0.6, 0.01);
  EXPECT_FALSE(b.link->status().joint_feedback_stale) << b.link->status().sensor_reason;
  // The joysticks: valid, sticks neutral, enable held (an operator who lets the assist drive).
  const can::OperatorInput in = b.link->operatorInput();
  EXPECT_TRUE(in.valid) << b.link->status().joystick_reason;
  EXPECT_TRUE(in.enable);
  for (double f : in.functions) EXPECT_EQ(f, 0.0);
  const machine::MachineCounters c = b.machine->counters();
  EXPECT_GT(c.valve_frames_moving, 50u);
  EXPECT_EQ(c.valve_timeouts, 0u);
  EXPECT_EQ(c.foreign_frames, 0u);
}

TEST(CraneMachine, ItsValveControllerClosesTheSpoolsWhenTheFramesStop) {
  Bench b;
  can::ValveCommand open;
  open.spool[crane::kSlew] = 0.6;
  b.drive(open, 1.5);
  EXPECT_GT(std::abs(b.machine->trueJoints()[crane::kSlew]), 0.1);
  // The service falls silent mid-move (as if killed): no more valve frames.
  b.listen(b.map.valve_controller_timeout_s + 0.1);
  EXPECT_EQ(b.machine->counters().valve_timeouts, 1u);
  // Then the slew comes to rest, and stays (the plant's latency and actuator lag first).
  b.listen(1.0);
  const double at = b.machine->trueJoints()[crane::kSlew];
  b.listen(0.5);
  EXPECT_NEAR(b.machine->trueJoints()[crane::kSlew], at, 2e-3) << "the slew kept moving with the bus silent";
  // The sensors go on reporting meanwhile.
  EXPECT_FALSE(b.link->status().joint_feedback_stale);
}

TEST(CraneMachine, UnattendedItPressesTheEnableWhenTheServiceComesAndAgainWhenItComesBack) {
  machine::MachineSettings settings;
  settings.press_enable_when_the_service_appears = true;
  Bench b(settings);
  b.listen(0.3);
  EXPECT_FALSE(b.link->operatorInput().enable) << "held before any service spoke";
  const can::ValveCommand closed;
  b.drive(closed, 0.15);
  EXPECT_FALSE(b.link->operatorInput().enable) << "held at once as the service came";
  b.drive(closed, 0.5);
  EXPECT_TRUE(b.link->operatorInput().enable);
  // The service gone and back: released, then held again.
  b.listen(b.map.valve_controller_timeout_s + 0.2);
  b.drive(closed, 0.15);
  EXPECT_FALSE(b.link->operatorInput().enable);
  b.drive(closed, 0.5);
  EXPECT_TRUE(b.link->operatorInput().enable);
}

TEST(CraneMachine, AMountOfAnotherModelOrNoneIsRefused) {
  Bench b;
  const perception::PerceptionConfig pc = perception::loadPerceptionConfig(kConfigDir + "/perception.json");
  EXPECT_THROW(b.machine->addLidar("no_such_mount", pc, lidar::DeviceSimSettings{}), std::invalid_argument);
  EXPECT_THROW(b.machine->addLidar("boom_mid360", pc, lidar::DeviceSimSettings{}), std::invalid_argument);
  EXPECT_THROW(b.machine->addLidar("column_avia_left", pc, lidar::Device2SimSettings{}), std::invalid_argument);
}

}  // namespace
