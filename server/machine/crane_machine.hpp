// The machine on the far side of the crane backend's CAN bus and LiDAR network, simulated:
// what a real crane's valve controller, joint sensors, joysticks and Livox devices do, with
// the scenario runner's plant (the full multibody model, its deliberate mismatch, pump
// saturation, the swinging gripper) as the crane. The crane backend talks to it through its
// real code: CAN frames of the frame map on a socket (one end of a socketpair, the seam, or
// a CAN interface), point packets of the Livox protocol over UDP.
//
// - Valve frames set the spools the plant's valves receive. The valve controller applies a
//   command timeout of its own, as a real one does: no valve frame for valve_timeout_s and
//   every spool goes to 0 (counted).
// - The joint sensors send the plant's measured joints (its noise, the map's resolution)
//   every sensor_period_s; the joysticks send what setJoystick() holds (enable held, sticks
//   neutral by default: an operator who lets the assist drive) every joystick_period_s.
// - The LiDARs (addLidar) are Livox devices (Avia: SDK 1, Mid-360: SDK 2) on addresses of their own, each fed by the
//   simulated sensor model of its mount over the scene as it stands, with the crane at its
//   true joints at each packet: they follow the crane's motion. The scene can change while
//   the machine runs (addBox, addCylinder): an obstacle appears in the yard.
//
// One physics thread (poll on the socket and the next deadline); the devices on an I/O
// thread of their own. Ground truth (trueJoints) is for the tests' and benchmarks'
// judgement, never for the service.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "control/crane/parameters.hpp"
#include "perception/perception_config.hpp"
#include "perception/scene.hpp"
#include "server/can/can_socket.hpp"
#include "server/can/codec.hpp"
#include "server/can/frame_map.hpp"
#include "server/lidar/livox2_device_sim.hpp"
#include "server/lidar/livox_device_sim.hpp"

namespace craneassist::sim {
class Plant;
}

namespace craneassist::server {
class IoThread;
}

namespace craneassist::machine {

struct MachineSettings {
  double sensor_period_s = 0.01;    // joint sensor frames
  double joystick_period_s = 0.02;  // joystick frames
  double valve_timeout_s = -1;      // the valve controller's own command timeout; < 0: the map's
  std::uint64_t seed = 1;           // the plant's measurement noise
  int realtime_priority = 0;        // SCHED_FIFO of the physics thread (0: normal)
  // The operator presses the enable as the service comes (back): released for the first
  // 0.3 s of valve frames after a silence, then as setJoystick() says (machine-sim, where no
  // one presses it by hand; the service counts a button only once it has seen it released).
  bool press_enable_when_the_service_appears = false;
};

struct MachineCounters {
  std::uint64_t valve_frames = 0, valve_frames_moving = 0;  // received; with any spool open
  std::uint64_t foreign_frames = 0;                         // received, not a valve frame of the map
  std::uint64_t error_frames = 0, read_failures = 0, write_failures = 0;
  std::uint64_t sensor_frames = 0, joystick_frames = 0;     // sent
  std::uint64_t valve_timeouts = 0;                         // times the controller's own timeout closed the spools
};

class CraneMachine {
 public:
  // `bus`: the machine's end of the bus: a CAN interface (CanSocket::openInterface), or
  // one end of the seam (CanSocket::fromFd on a socketpair carrying can_frame datagrams).
  CraneMachine(const crane::CraneModel& model, const can::FrameMap& map, can::CanSocket bus,
               const crane::JointVectorD& q0, perception::Scene scene, MachineSettings settings = {});
  ~CraneMachine();  // stop()
  CraneMachine(const CraneMachine&) = delete;
  CraneMachine& operator=(const CraneMachine&) = delete;

  // A Livox device for `mount` (a mount of the model), before start(): an Avia (SDK 1) or a
  // Mid-360 (SDK 2), as the mount says. Its rays are the simulated sensor's for that mount
  // under `perception` (pattern, noise, range). Throws std::invalid_argument for an unknown
  // mount or one of the other model.
  void addLidar(const std::string& mount, const perception::PerceptionConfig& perception,
                lidar::DeviceSimSettings device);
  void addLidar(const std::string& mount, const perception::PerceptionConfig& perception,
                lidar::Device2SimSettings device);
  // Starts the physics thread and the devices. Throws std::system_error when a device's
  // address cannot be bound.
  void start();
  void stop();  // idempotent

  // What the operator's joysticks say from now on.
  void setJoystick(const can::JoystickCommand& command);
  // The operator lets the enable (dead-man) button go for `released_s`, then holds it
  // again (the sticks neutral), as after a restart of the service. Blocks for released_s.
  void pressEnable(double released_s = 0.3);
  // The yard, any thread: an obstacle appears now (appear_at is ignored).
  void addBox(perception::Box box);
  void addCylinder(perception::Cylinder cylinder);
  std::shared_ptr<const perception::Scene> scene() const;

  // Ground truth, any thread.
  crane::JointVectorD trueJoints() const;
  const crane::CraneModel& model() const { return model_; }
  MachineCounters counters() const;
  std::vector<lidar::DeviceSimStats> lidarStats() const;

 private:
  void run();
  lidar::FiringSource firings(const std::string& mount, const perception::PerceptionConfig& perception,
                              crane::LidarModel model, double* point_interval_s);

  crane::CraneModel model_;
  can::FrameMap map_;
  can::CanSocket bus_;
  MachineSettings settings_;
  std::unique_ptr<sim::Plant> plant_;  // the physics thread's
  mutable std::mutex mutex_;           // guards what follows
  crane::JointVectorD q_true_;
  can::JoystickCommand joystick_;
  std::shared_ptr<const perception::Scene> scene_;
  MachineCounters counters_;

  std::vector<std::unique_ptr<lidar::SimulatedDevice>> devices_;
  std::unique_ptr<server::IoThread> device_io_;
  std::atomic<bool> stop_{false};
  bool started_ = false;
  std::thread thread_;
};

}  // namespace craneassist::machine
