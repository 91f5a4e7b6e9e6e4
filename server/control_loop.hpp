// The control loop: a thread at a fixed rate (10 Hz by default) that steps the
// navigator on the latest joint feedback and distance field, runs the watchdogs, sends
// the command to the backend and publishes one immutable snapshot per cycle (status,
// horizon, plan preview, new events). It never waits for the network or a client:
// commands arrive through a short inbox, heartbeats through an atomic, and snapshots
// leave through the publish callback (which must not block; the service posts them to
// the network thread).
//
// Deadline monitor: cycles are scheduled at t0 + k T. Jitter is how late a cycle starts
// against its slot; an overrun is a cycle whose work runs into the next slot (the missed
// slots are skipped, not run late in a burst). Both are counted and reported.
//
// Watchdogs: assist::Supervisor decides them on the stamps of the operator's heartbeat,
// the joystick and the joint readings, and assist::JointCheck on the readings' values
// (joint_feedback_stale and joint_feedback_invalid put the valves to neutral);
// the navigator its own map_stale, joint_limit and blocked_by_obstacle.
#pragma once

#include <atomic>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <variant>
#include <vector>

#include "control/assist/joint_check.hpp"
#include "control/assist/navigator.hpp"
#include "control/assist/supervisor.hpp"
#include "control/mpc/mpc_config.hpp"
#include "protocol/messages.hpp"
#include "server/backend.hpp"
#include "server/planner_worker.hpp"
#include "perception/shared_slot.hpp"

namespace craneassist::server {

struct LoopSettings {
  double rate_hz = 10;
  double heartbeat_s = 0.5;
  double joint_feedback_s = 0.2;
  double joystick_s = 0.2;      // joystick readings older than this count as no joystick
  double lidar_s = 0.3;         // a live LiDAR's frames older than this: lidar_stale while moving
  bool enable_required = false; // auto moves only while the joystick's enable button is held
  assist::JointCheckConfig joint_check;  // the plausibility of the joint readings
  int realtime_priority = 0;  // SCHED_FIFO priority, 0 = normal scheduling
};

struct LoopStats {
  std::uint64_t cycles = 0;
  std::uint64_t overruns = 0;      // cycles whose work ran into the next slot
  std::uint64_t skipped = 0;       // slots skipped after overruns
  double last_period_ms = 0;       // between the last two cycle starts
  double jitter_ms_p99 = 0;        // start lateness over the last 60 s
  double jitter_ms_max = 0;        // ... and its maximum
  double work_ms_p99 = 0;          // cycle work over the last 60 s
  std::vector<double> jitter_ms;   // the window's samples (oldest first), for the benchmark
};

// Everything a client may be sent about one cycle; immutable once published.
struct ControlSnapshot {
  protocol::Status status;         // for the wire; authority_holder is the network's to fill
  // The same cycle, typed, for the code that decides on it (the hub, the shutdown).
  assist::Mode mode = assist::Mode::kAuto;
  assist::NavigatorState state = assist::NavigatorState::kIdle;
  std::optional<assist::StopCode> stop_code;
  protocol::Horizon horizon;
  std::shared_ptr<const protocol::Reference> reference;  // the plan being followed (null before the first)
  std::vector<protocol::Event> events;                   // raised in this cycle
  bool at_rest = false;            // assist::atRest: the joints still and the load settled
  bool feedback_fresh = false;     // joint feedback younger than joint_feedback_s
};

struct GoalCommand {
  crane::GripperPose pose;
  std::string session;
};
struct StopCommand {
  assist::StopCode code = assist::StopCode::kOperatorStop;
  std::string session;
};
struct ResumeCommand {
  std::string session;
};
struct ModeCommand {
  assist::Mode mode = assist::Mode::kAuto;
  std::string session;
};
using ControlCommand = std::variant<GoalCommand, StopCommand, ResumeCommand, ModeCommand>;

class ControlLoop {
 public:
  using Publisher = std::function<void(std::shared_ptr<const ControlSnapshot>)>;

  ControlLoop(Backend& backend, const mpc::MpcConfig& mpc_config, const assist::NavigatorConfig& nav_config,
              const LoopSettings& settings, FieldSource field, PlannerWorker& planner, Publisher publish);
  ~ControlLoop();
  void start();
  // Ends the thread after its current cycle and puts the valves to neutral.
  void stop();

  void submit(ControlCommand command);               // any thread
  void heartbeat(double service_s) { heartbeat_.store(service_s); }  // any thread
  std::shared_ptr<const ControlSnapshot> latest() const { return latest_.load(); }
  // false while a joint sensor fault is latched (joint_feedback_invalid, until a resume);
  // the perception step reads it (PerceptionWorker::guardJoints). Any thread.
  bool jointsTrusted() const { return joints_trusted_.load(); }
  LoopStats stats() const;

 private:
  void run();
  void cycle(double scheduled);
  void setMode(assist::Mode mode, const std::string& who, std::vector<protocol::Event>& events, double now);
  protocol::Event event(double t, const std::string& kind, const std::string& text, const std::string& code = "",
                        const std::string& session = "") const;

  Backend& backend_;
  const crane::CraneModel& model_;
  assist::NavigatorConfig nav_config_;
  assist::Navigator navigator_;
  LoopSettings settings_;
  double ts_;  // the MPC's stage length, s
  FieldSource field_;
  PlannerWorker& planner_;
  Publisher publish_;

  std::mutex inbox_mutex_;  // held only to push or swap
  std::vector<ControlCommand> inbox_, work_;
  std::atomic<double> heartbeat_{-1e9};
  std::atomic<bool> joints_trusted_{true};
  perception::SharedSlot<ControlSnapshot> latest_;
  std::atomic<bool> running_{false};
  std::thread thread_;

  // Control thread only.
  assist::Supervisor supervisor_;
  assist::JointCheck joint_check_;
  std::optional<JointFeedback> plausible_;      // the last reading that passed joint_check_
  crane::ActuatedVectorD last_command_ = crane::ActuatedVectorD::Zero();  // sent last cycle (0: neutral)
  bool mode_button_ = false;  // the joystick's mode button last cycle (steps on the press)
  // Real crane: the enable button and the sticks seen released since the start (no
  // unexpected start under a button held through a restart).
  bool enable_rearmed_ = false, sticks_rearmed_ = false;
  std::string last_state_;
  std::string last_reason_;
  std::shared_ptr<const protocol::Reference> reference_;
  std::shared_ptr<const protocol::Reference> pending_reference_;
  std::uint64_t seq_ = 0;
  double last_start_ = -1;

  mutable std::mutex stats_mutex_;
  LoopStats stats_;
  std::vector<double> jitter_window_, work_window_;  // rings of the last 60 s
  std::size_t window_next_ = 0;
};

}  // namespace craneassist::server
