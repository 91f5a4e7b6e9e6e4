#include "server/scenario_recording.hpp"

#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "server/cycle_messages.hpp"
#include "server/planner_worker.hpp"

namespace craneassist::server {

namespace {

struct ScenarioRecorderState {
  ScenarioRecorderState(Recording& r, const crane::CraneModel& m, const sim::Scenario& s, double utc)
      : rec(r), model(m), scenario(s), start_utc(utc) {}
  Recording& rec;
  const crane::CraneModel& model;
  const sim::Scenario& scenario;
  double start_utc;
  std::uint64_t seq = 0;
  std::size_t next_entry = 0;
  bool goal_recorded = false;
  int plans_recorded = 0;
  std::string last_state, last_reason;

  void event(double utc, double t, const std::string& kind, const std::string& text, const std::string& code) {
    protocol::Event e;
    e.time = t;
    e.kind = kind;
    e.text = text;
    e.code = code;
    rec.message(Recording::kEvents, utc, protocol::eventJson(e));
  }

  void command(double utc, const std::string& id, const nlohmann::json& frame) {
    rec.command(utc, "scenario", "operator", id, frame.dump(), "", "scenario");
  }

  void operator() (const sim::PeriodView& v) {
    const double utc = start_utc + v.t;
    // The scenario's commands: the timeline's entries as they are reached, the goal when given.
    const std::vector<sim::OperatorEntry>& timeline = scenario.operator_timeline;
    for (; next_entry < timeline.size() && timeline[next_entry].t <= v.t + 1e-9; ++next_entry) {
      const sim::OperatorEntry& e = timeline[next_entry];
      nlohmann::json f = {{"t", e.t}};
      if (e.mode) f["mode"] = sim::toString(*e.mode);
      if (e.axes) f["axes"] = *e.axes;
      if (e.enable) f["enable"] = *e.enable;
      if (e.heartbeat) f["heartbeat"] = *e.heartbeat;
      if (e.joystick) f["joystick"] = *e.joystick;
      if (e.joint_feedback) f["joint_feedback"] = *e.joint_feedback;
      if (e.resume) f["resume"] = true;
      command(utc, "timeline-" + std::to_string(next_entry + 1), f);
    }
    if (v.goal && !goal_recorded && v.mode == assist::Mode::kAuto) {
      goal_recorded = true;
      command(utc, "goal", {{"type", "goal"}, {"id", "goal"}, {"pose", {{"x", v.goal->x}, {"y", v.goal->y}, {"z", v.goal->z}, {"yaw", v.goal->yaw}}}});
    }
    // The cycle as the service tells it.
    CycleFacts facts;
    facts.now = v.t;
    facts.mode = v.mode;
    facts.q = v.q;
    facts.qd = v.qd;
    facts.out = v.cycle;
    facts.field = v.field.get();
    if (v.mode == assist::Mode::kAuto) facts.goal = v.goal;
    protocol::Status st;
    st.seq = ++seq;
    st.time = v.t;
    fillCycleStatus(st, model, facts);
    rec.status(utc, st, protocol::statusJson(st));
    rec.message(Recording::kHorizon, utc, protocol::horizonJson(cycleHorizon(v.cycle->status.mpc, v.stage_s, v.t, v.field.get())));
    if (st.state != last_state) event(utc, v.t, "state", "State: " + st.state + ".", "");
    const std::string reason = st.stop_reason ? st.stop_reason->code : "";
    if (!reason.empty() && reason != last_reason) event(utc, v.t, "stop", st.stop_reason->text, reason);
    last_state = st.state;
    last_reason = reason;
    if (v.plans != plans_recorded) {
      plans_recorded = v.plans;
      if (v.reference && v.goal) {
        rec.message(Recording::kReference, utc,
                    protocol::referenceJson(referencePreview(model, *v.reference, static_cast<std::uint64_t>(v.plans), *v.goal)));
        event(utc, v.t, "plan", "Planned a path to the goal.", "");
      } else if (!v.reference) {
        event(utc, v.t, "plan", "Planning failed.", "");
      }
    }
    if (v.scans && !v.scans->empty()) rec.clouds(utc, *v.scans);
    if (v.field && rec.sliceDue(utc)) rec.slice(utc, v.field);
  }
};

}  // namespace

std::function<void(const sim::PeriodView&)> scenarioRecorder(Recording& recording, const crane::CraneModel& model,
                                                            const sim::Scenario& scenario, double start_utc) {
  auto state = std::make_shared<ScenarioRecorderState>(recording, model, scenario, start_utc);
  return [state](const sim::PeriodView& v) { (*state)(v); };
}

}  // namespace craneassist::server
