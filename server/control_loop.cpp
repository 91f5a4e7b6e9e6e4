#include "server/control_loop.hpp"

#include <algorithm>
#include <cmath>

#include "control/crane/collision_spheres.hpp"
#include "control/crane/dynamics.hpp"
#include "control/crane/kinematics.hpp"
#include "perception/stopwatch.hpp"
#include "server/cycle_messages.hpp"
#include "server/log.hpp"
#include "server/realtime.hpp"

namespace craneassist::server {

using namespace craneassist::crane;
using assist::NavigatorState;

ControlLoop::ControlLoop(Backend& backend, const mpc::MpcConfig& mpc_config, const assist::NavigatorConfig& nav_config,
                         const LoopSettings& settings, FieldSource field, PlannerWorker& planner, Publisher publish)
    : backend_(backend),
      model_(backend.model()),
      nav_config_(nav_config),
      navigator_(backend.model(), mpc_config, nav_config),
      settings_(settings),
      ts_(mpc_config.step),
      field_(std::move(field)),
      planner_(planner),
      publish_(std::move(publish)),
      supervisor_(assist::SupervisorConfig{settings.heartbeat_s, settings.joint_feedback_s, settings.joystick_s,
                                           settings.enable_required, settings.lidar_s}),
      joint_check_(backend.model(), settings.joint_check) {
  const std::size_t window = static_cast<std::size_t>(std::ceil(60.0 * settings_.rate_hz));
  jitter_window_.reserve(window);
  work_window_.reserve(window);
  inbox_.reserve(64);
  work_.reserve(64);
  navigator_.setEnableRequired(settings_.enable_required);
}

ControlLoop::~ControlLoop() { stop(); }

void ControlLoop::start() {
  if (running_.exchange(true)) return;
  thread_ = std::thread([this] { run(); });
  setRealtimePriority(thread_, settings_.realtime_priority, "control");
}

void ControlLoop::stop() {
  if (!running_.exchange(false)) return;
  thread_.join();
  backend_.neutral();
}

void ControlLoop::submit(ControlCommand command) {
  std::lock_guard lock(inbox_mutex_);
  inbox_.push_back(std::move(command));
}

LoopStats ControlLoop::stats() const {
  std::lock_guard lock(stats_mutex_);
  LoopStats s = stats_;
  s.jitter_ms.clear();
  const std::size_t n = jitter_window_.size();
  for (std::size_t i = 0; i < n; ++i) s.jitter_ms.push_back(jitter_window_[(window_next_ + i) % n]);
  return s;
}

protocol::Event ControlLoop::event(double t, const std::string& kind, const std::string& text, const std::string& code,
                                   const std::string& session) const {
  protocol::Event e;
  e.time = t;
  e.kind = kind;
  e.text = text;
  e.code = code;
  e.session = session;
  return e;
}

void ControlLoop::run() {
  const double period = 1.0 / settings_.rate_hz;
  const double t0 = std::ceil(serviceTime() / period) * period;
  std::uint64_t k = 0;
  log::write(log::kInfo, "control", "control loop at %.1f Hz", settings_.rate_hz);
  while (running_.load()) {
    const double scheduled = t0 + static_cast<double>(k) * period;
    std::this_thread::sleep_until(toSteady(scheduled));
    const double start = serviceTime();
    cycle(scheduled);
    const double end = serviceTime();
    const double jitter_ms = (start - scheduled) * 1e3;
    const double work_ms = (end - start) * 1e3;
    ++k;
    bool overrun = false;
    std::uint64_t skipped = 0;
    if (end > t0 + static_cast<double>(k) * period) {
      overrun = true;
      const std::uint64_t next = static_cast<std::uint64_t>(std::ceil((end - t0) / period));
      skipped = next - k;
      k = next;
    }
    {
      std::lock_guard lock(stats_mutex_);
      ++stats_.cycles;
      if (overrun) ++stats_.overruns;
      stats_.skipped += skipped;
      if (last_start_ >= 0) stats_.last_period_ms = (start - last_start_) * 1e3;
      const std::size_t cap = jitter_window_.capacity();
      if (jitter_window_.size() < cap) {
        jitter_window_.push_back(jitter_ms);
        work_window_.push_back(work_ms);
      } else {
        jitter_window_[window_next_] = jitter_ms;
        work_window_[window_next_] = work_ms;
        window_next_ = (window_next_ + 1) % cap;
      }
      stats_.jitter_ms_max = std::max(stats_.jitter_ms_max, jitter_ms);
      // p99 once a second (the window sort is not free)
      if (stats_.cycles % static_cast<std::uint64_t>(std::max(1.0, settings_.rate_hz)) == 0) {
        stats_.jitter_ms_p99 = perception::percentile(jitter_window_, 0.99);
        stats_.work_ms_p99 = perception::percentile(work_window_, 0.99);
      }
    }
    if (overrun) {
      log::write(log::kWarning, "control", "cycle overran: %.1f ms of work in a %.0f ms period (%llu slots skipped)",
                 work_ms, period * 1e3, static_cast<unsigned long long>(skipped));
    }
    last_start_ = start;
  }
}

void ControlLoop::setMode(assist::Mode mode, const std::string& who, std::vector<protocol::Event>& events, double now) {
  if (mode == navigator_.mode()) return;
  navigator_.setMode(mode);
  supervisor_.setOperatorGoal(false);
  events.push_back(event(now, "mode", std::string("Mode: ") + assist::toString(mode) + " (" + who + ").", ""));
  log::write(log::kInfo, "control", "mode %s (%s)", assist::toString(mode), who.c_str());
}

void ControlLoop::cycle(double scheduled) {
  const double now = serviceTime();
  auto snap = std::make_shared<ControlSnapshot>();
  std::vector<protocol::Event>& events = snap->events;

  {
    std::lock_guard lock(inbox_mutex_);
    work_.swap(inbox_);
  }
  for (const ControlCommand& c : work_) {
    if (const auto* g = std::get_if<GoalCommand>(&c)) {
      if (navigator_.setGoal(g->pose)) {
        supervisor_.setOperatorGoal(true);
      } else {
        // Acked by the hub against the last snapshot's mode, then overtaken by a mode
        // change in this same batch: the sender must hear that it was dropped.
        const std::string mode = assist::toString(navigator_.mode());
        events.push_back(event(now, "refusal",
                               "Goal dropped: the crane went to " + mode + " mode before the goal was taken up.",
                               "wrong_mode", g->session));
        log::write(log::kWarning, "control", "goal from %s dropped: %s mode", g->session.c_str(), mode.c_str());
      }
    } else if (const auto* s = std::get_if<StopCommand>(&c)) {
      navigator_.requestStop(s->code);
    } else if (std::holds_alternative<ResumeCommand>(c)) {
      joint_check_.acknowledge();  // the operator has seen a joint sensor fault's stop
      if (navigator_.resume()) supervisor_.setOperatorGoal(navigator_.mode() == assist::Mode::kAuto);
    } else if (const auto* m = std::get_if<ModeCommand>(&c)) {
      setMode(m->mode, m->session, events, now);
    }
  }
  work_.clear();

  // The watchdogs (assist::Supervisor) on this cycle's stamps.
  const JoystickState js = backend_.joystick();
  // The reading as it came, judged (assist::JointCheck); what the navigator and the status
  // see is the last plausible one, never NaN or a jumped value.
  JointFeedback fb = backend_.joints();
  const std::string joint_fault =
      fb.stamp >= 0 ? joint_check_.check(fb.stamp, fb.q, last_command_, fb.sway_measured) : std::string();
  if (joint_fault.empty() && fb.stamp >= 0) {
    plausible_ = fb;
  } else if (!joint_fault.empty()) {
    fb.q = plausible_ ? plausible_->q : JointVectorD::Zero();
    fb.qd = plausible_ ? plausible_->qd : JointVectorD::Zero();
  }
  joints_trusted_.store(joint_fault.empty());
  // Steered at all only on a reading that was once plausible.
  const bool usable = fb.stamp >= 0 && plausible_.has_value();
  assist::SupervisorInput watch;
  // The clock after the inputs were read: a stamp taken since the cycle began is not "from
  // the future" (the supervisor treats one that is as a clock step).
  watch.now = std::max(now, serviceTime());
  watch.heartbeat = heartbeat_.load();
  watch.joints = fb.stamp;
  watch.joints_fault = joint_fault;
  watch.joystick = js.stamp;
  watch.joystick_valid = js.valid;
  watch.joystick_fault = js.why;
  watch.mode = navigator_.mode();
  watch.state = navigator_.state();
  watch.lidars = backend_.lidarStamps();
  const assist::SupervisorVerdict verdict = supervisor_.check(watch);
  if (verdict.stop) navigator_.requestStop(verdict.stop->code, verdict.stop->detail);
  if (verdict.feedback_lost) {
    log::write(log::kWarning, "control", "joint feedback %s: valves neutral",
               fb.stamp < 0 ? "never received" : !joint_fault.empty() ? ("invalid: " + joint_fault).c_str() : "stale");
  } else if (verdict.feedback_back) {
    log::write(log::kInfo, "control", "joint feedback back");
  }
  if (verdict.joystick_lost) log::write(log::kWarning, "control", "joystick lost %s: stopping", verdict.joystick_why.c_str());
  if (verdict.link_lost) {
    log::write(log::kWarning, "control", "operator heartbeat missed for %.2f s: stopping", verdict.heartbeat_age);
  }
  const bool stale = !verdict.feedback_fresh;

  // The joystick (sticks neutral and enable released when there is none); its mode button
  // steps through the modes.
  assist::OperatorInput op;
  op.present = verdict.joystick_present;
  if (op.present) {
    op.axes = js.axes;
    op.enable = js.enable;
  }
  // No unexpected start (the real crane's joystick, settings_.enable_required): after the
  // service starts, an enable button held from before counts as released, and deflected
  // sticks as neutral, until each has been seen released once. A service restarted under a
  // held button moves the crane only when the operator presses it again.
  if (settings_.enable_required && op.present) {
    if (!js.enable) enable_rearmed_ = true;
    if (js.axes.cwiseAbs().maxCoeff() == 0.0) sticks_rearmed_ = true;
    op.enable = op.enable && enable_rearmed_;
    if (!sticks_rearmed_) op.axes.setZero();
  }
  if (op.present && js.mode_button && !mode_button_) {
    const assist::Mode next[] = {assist::Mode::kAssist, assist::Mode::kTip, assist::Mode::kAuto, assist::Mode::kManual};
    setMode(next[static_cast<int>(navigator_.mode())], "joystick", events, now);
  }
  mode_button_ = op.present && js.mode_button;

  // Planner answers (taken before the cycle so that they count this cycle).
  if (std::optional<PlannedAnswer> a = planner_.take()) {
    if (a->answer.ok) pending_reference_ = a->preview;
    navigator_.planAnswer(a->answer);
    events.push_back(event(now, "plan",
                           a->answer.ok ? "Planned a path to the goal (" + std::to_string(static_cast<int>(a->planning_ms)) + " ms)."
                                        : "Planning failed: " + a->answer.error_message,
                           a->answer.ok ? "" : assist::toString(a->answer.error_code)));
  }

  assist::CycleInput in;
  in.time = now;
  in.q = fb.q;
  in.qd = fb.qd;
  in.field = field_();
  in.op = op;
  assist::CycleOutput out;
  if (usable) {
    out = navigator_.cycle(in);
    if (out.plan_request) planner_.request(*out.plan_request);
    // A stop or a mode change leaves a running plan that nobody waits for: end it, so that
    // the planner's core is free and the next request starts at once.
    if (!navigator_.awaitingPlan()) planner_.cancel();
  } else {
    out.status.state = navigator_.state();
    out.status.stop_reason =
        fb.stamp < 0 ? assist::stopReason(assist::StopCode::kJointFeedbackStale, "(no joint reading received yet)")
                     : assist::stopReason(assist::StopCode::kJointFeedbackInvalid, std::string("(").append(joint_fault).append(")"));
  }
  // Without the enable button (real crane), the valves are neutral while the navigator
  // only holds (idle, stopped, reached): the assist damps no sway and corrects no drift on
  // its own. A stop still decelerates under the MPC.
  const NavigatorState held_state = out.status.state;
  const bool holding = held_state == NavigatorState::kIdle || held_state == NavigatorState::kStopped ||
                       held_state == NavigatorState::kReached;
  const bool unattended = settings_.enable_required && !op.enable && holding && navigator_.mode() == assist::Mode::kAuto;
  if (stale || unattended) {
    backend_.neutral();
    navigator_.commandOverridden();
    last_command_.setZero();
  } else {
    backend_.command(out.command);
    last_command_ = out.command;
  }
  // A preview becomes the followed reference when the navigator moves on it.
  if (pending_reference_ && out.status.state == NavigatorState::kMoving) {
    reference_ = pending_reference_;
    pending_reference_.reset();
  }

  // Events for state and stop-reason changes.
  const std::string state_name = assist::toString(out.status.state);
  const std::string reason = out.status.stop_reason ? assist::toString(out.status.stop_reason->code) : "";
  if (state_name != last_state_) {
    events.push_back(event(now, "state", "State: " + state_name + "."));
    log::write(log::kInfo, "control", "state %s -> %s", last_state_.empty() ? "(start)" : last_state_.c_str(),
               state_name.c_str());
  }
  if (!reason.empty() && reason != last_reason_) {
    events.push_back(event(now, "stop", out.status.stop_reason->text, reason));
    log::write(log::kWarning, "control", "stop: %s (%s)", reason.c_str(), out.status.stop_reason->text.c_str());
  }
  last_state_ = state_name;
  last_reason_ = reason;

  // The status record.
  protocol::Status& st = snap->status;
  st.seq = ++seq_;
  st.time = now;
  snap->state = out.status.state;
  snap->mode = navigator_.mode();
  if (out.status.stop_reason) snap->stop_code = out.status.stop_reason->code;
  CycleFacts facts;
  facts.now = now;
  facts.mode = snap->mode;
  facts.q = fb.q;
  facts.qd = fb.qd;
  facts.out = &out;
  facts.field = in.field.get();
  facts.goal = navigator_.goal();
  facts.solved = usable;
  fillCycleStatus(st, model_, facts);
  for (const LidarHealth& h : backend_.lidarHealth()) {
    protocol::LidarLinkStatus l{h.name, h.state, std::nullopt, h.packets, h.lost, h.corrupt, h.foreign, h.reordered, h.device_status};
    if (h.last_cloud >= 0) l.age = std::max(0.0, now - h.last_cloud);
    st.lidars.push_back(std::move(l));
  }
  {
    std::lock_guard lock(stats_mutex_);
    st.loop_period_ms = stats_.last_period_ms;
    st.loop_jitter_ms = stats_.jitter_ms_p99;
    st.loop_overruns = stats_.overruns;
  }
  (void)scheduled;
  snap->horizon = cycleHorizon(out.status.mpc, ts_, now, in.field.get());
  snap->reference = reference_;
  snap->feedback_fresh = !stale;
  snap->at_rest = usable && assist::atRest(nav_config_, fb.qd);

  std::shared_ptr<const ControlSnapshot> published = std::move(snap);
  latest_.store(published);
  publish_(std::move(published));
}

}  // namespace craneassist::server
