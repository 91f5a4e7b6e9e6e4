// The simulated crane in real time: the scenario runner's plant (full model plus its
// deliberate mismatch) on a physics thread, the simulated Livox Avia scanning the scene
// on the perception thread at 10 Hz, and the sim-only controls of the protocol: pulls on
// the gripper and obstacles added or removed while the service runs. Fault injection
// exercises the watchdogs: joint feedback or scans withheld for a while (the API tests'
// calls), and server.json's backend.sim.faults (control/sim/faults.hpp, times since
// start()): the perception thread held inside nextScans() (no frame until the stall ends), the planner throwing (through
// plannerFaultHook()), NaN, inf, frozen or jumping joint readings, a sensor's frames
// dropping out, the CAN bus off (no readings in, no command out: the valves close), the
// joint sensors' clock stepping.
#pragma once

#include <atomic>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <utility>
#include <variant>
#include <vector>

#include "control/sim/faults.hpp"
#include "control/sim/plant.hpp"
#include "perception/perception_config.hpp"
#include "perception/scene.hpp"
#include "perception/simulated_lidar.hpp"
#include "server/backend.hpp"

namespace craneassist::server {

struct SceneObject {
  std::string id;
  std::variant<perception::Box, perception::Cylinder> shape;
};

// A fault list that a simulated crane of this model can carry out: throws
// crane::ConfigError naming the entry (`path`: "server.backend.sim.faults") for a
// lidar_dropout of a mount it does not have or that is not fitted.
void checkFaults(const crane::CraneModel& model, const std::vector<sim::Fault>& faults, const std::string& path);

class SimBackend final : public Backend {
 public:
  SimBackend(const crane::CraneModel& model, const perception::PerceptionConfig& perception,
             const perception::Scene& scene, const crane::JointVectorD& q0, std::uint64_t seed);
  ~SimBackend() override;
  // SCHED_FIFO priority of the physics thread (0: normal), taken at start().
  void setRealtimePriority(int priority) { realtime_priority_ = priority; }

  std::string kind() const override { return "sim"; }
  const crane::CraneModel& model() const override { return model_; }
  void start() override;
  void stop() override;
  JointFeedback joints() override;
  void command(const crane::ActuatedVectorD& velocities) override;
  void neutral() override;
  JoystickState joystick() override;
  std::optional<std::vector<perception::PointCloud>> nextScans(double timeout_s) override;
  double groundZ() const override { return ground_z_; }

  // The operator's joystick in the simulation (the protocol's `joystick` message), any
  // thread; stamped now.
  void setJoystick(const crane::ActuatedVectorD& axes, bool enable);

  // Sim controls, any thread. add() returns the object's id (the requested one, or a new
  // "objN"); an id already in use is refused (empty return). remove() is false for an
  // unknown id.
  std::string add(const std::string& requested_id, const perception::Box& box);
  std::string add(const std::string& requested_id, const perception::Cylinder& cylinder);
  bool remove(const std::string& id);
  void clear();
  std::vector<SceneObject> objects() const;
  // A force on the gripper (world frame, N) from now for duration_s.
  void disturb(const Eigen::Vector3d& force, double duration_s);
  // Fault injection: joint feedback / scans stop arriving for duration_s.
  void withholdJoints(double duration_s);
  void withholdScans(double duration_s);
  // Before start(): the scheduled faults (sensor indices already checked against the
  // crane's lidar_mounts: checkFaults).
  void setFaults(sim::FaultInjector faults);
  // A fault that begins now (its `t` ignored), beside the scheduled ones; any thread, for
  // API tests that time a fault against the crane's motion.
  void inject(sim::Fault fault);
  // The valves as the simulated valve controller holds them (ground truth, for tests).
  bool valvesNeutral() const;
  // The planner worker's hook (PlannerWorker::setFaultHook): throws while planner_throws
  // is active.
  std::function<void()> plannerFaultHook();
  // Each simulated sensor's last frame: the frame clock's last tick, or the last before
  // an active lidar_dropout of that sensor began. Frames do not wait for the perception
  // thread (a stalled step is map_stale, not lidar_stale).
  std::vector<assist::LidarStamp> lidarStamps() override;

  // Ground truth, for the sim's own reporting: the true joint state.
  crane::JointVectorD trueJoints() const;

 private:
  void physicsLoop();
  void publishScene();  // under scene_mutex_
  bool idFree(const std::string& id) const;
  std::string addObject(const std::string& requested_id, std::variant<perception::Box, perception::Cylinder> shape);

  crane::CraneModel model_;
  double ground_z_;
  double scan_period_;          // s, perception.json's lidar.frame_period
  sim::Plant plant_;            // physics thread only (after start)
  std::vector<perception::SimulatedLidar> lidars_;  // one per mount; perception thread only
  std::vector<std::string> lidar_names_;             // the same sensors' mount names ...
  std::vector<int> lidar_mounts_;                    // ... and their crane.json mount indices

  mutable std::mutex state_mutex_;    // guards the fields below it
  JointFeedback feedback_;
  crane::JointVectorD q_true_ = crane::JointVectorD::Zero();
  crane::ActuatedVectorD command_ = crane::ActuatedVectorD::Zero();
  bool neutral_ = true;
  JoystickState joystick_;
  Eigen::Vector3d force_ = Eigen::Vector3d::Zero();
  double force_until_ = -1;
  double joints_withheld_until_ = -1, scans_withheld_until_ = -1;
  sim::FaultInjector faults_;         // times: service time - time_offset_

  mutable std::mutex scene_mutex_;  // guards objects_ and the published scene pointer
  std::vector<SceneObject> objects_;
  int next_object_ = 1;
  std::shared_ptr<const perception::Scene> scene_;

  double time_offset_ = 0;   // service time at plant time 0
  double next_scan_ = 0;     // service time of the next scan
  int realtime_priority_ = 0;
  std::atomic<bool> running_{false};
  std::thread physics_;
};

}  // namespace craneassist::server
