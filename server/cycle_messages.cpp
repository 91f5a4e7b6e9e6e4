#include "server/cycle_messages.hpp"

#include <algorithm>
#include <cmath>

#include "control/crane/collision_spheres.hpp"
#include "control/crane/dynamics.hpp"
#include "control/crane/kinematics.hpp"
#include "server/planner_worker.hpp"

namespace craneassist::server {

using namespace craneassist::crane;

namespace {

// Clearance of each link on the field at q: min over its spheres of distance - radius.
std::array<double, 3> fieldClearance(const CraneModel& m, const perception::DistanceFieldSnapshot* field,
                                     const JointVectorD& q) {
  std::array<double, 3> out;
  if (!field) {
    out.fill(0);
    return out;
  }
  const auto c = linkClearances(collisionSpheres(m, q), [&](const Eigen::Vector3d& p) { return field->distance(p); });
  for (int link = 0; link < kLinks; ++link) out[link] = c[link].value;
  return out;
}

protocol::Pose toPose(const GripperPose& g) { return {g.x, g.y, g.z, g.yaw}; }

template <int N, class V>
std::array<double, N> toArray(const V& v) {
  std::array<double, N> a;
  for (int i = 0; i < N; ++i) a[i] = v[i];
  return a;
}

}  // namespace

void fillCycleStatus(protocol::Status& st, const CraneModel& model, const CycleFacts& f) {
  const assist::NavigatorStatus& nav = f.out->status;
  st.state = assist::toString(nav.state);
  st.mode = assist::toString(f.mode);
  if (nav.stop_reason) st.stop_reason = protocol::StopReasonInfo{assist::toString(nav.stop_reason->code), nav.stop_reason->text};
  st.q = toArray<7>(f.q);
  st.qd = toArray<7>(f.qd);
  st.gripper = toPose(gripperPose(model, f.q));
  const PassiveVectorD rest = passiveEquilibrium(model, f.q.head<kActuated>());
  st.sway_angles = {f.q[kSwayPitch] - rest[0], f.q[kSwayRoll] - rest[1]};
  st.sway_rates = {f.qd[kSwayPitch], f.qd[kSwayRoll]};
  st.clearance = fieldClearance(model, f.field, f.q);
  const mpc::MpcSolution& sol = nav.mpc;
  st.solve_ms = sol.solve_ms;
  st.iterations = sol.iterations;
  st.solver_status = f.solved && nav.solved ? mpc::toString(sol.status) : "not_run";
  st.progress = nav.progress;
  st.eta = nav.eta;
  st.progress_rate = nav.progress_rate;
  if (nav.mode != assist::Mode::kAuto && nav.state == assist::NavigatorState::kMoving) {
    st.gate = nav.gate;
    static const char* const kLinkNames[] = {"boom", "arm", "gripper"};
    if (nav.gate_link >= 0 && nav.gate_link < kLinks) {
      st.gate_link = kLinkNames[nav.gate_link];
      st.gate_reason = nav.gate_unobserved ? "unobserved" : "obstacle";
    }
  }
  st.plan_provisional = nav.provisional;
  st.looks = nav.looks;
  if (f.goal) st.goal = toPose(*f.goal);
  if (f.field) {
    st.map_age = std::max(0.0, f.now - f.field->stamp());
    st.map_version = f.field->version();
  } else {
    st.map_age = f.now;  // never mapped
  }
}

protocol::Horizon cycleHorizon(const mpc::MpcSolution& sol, double stage_s, double now,
                               const perception::DistanceFieldSnapshot* field) {
  protocol::Horizon h;
  h.time = now;
  for (std::size_t k = 0; k < sol.horizon.skeleton.size(); ++k) {
    protocol::Frame frame;
    frame.t = std::round(static_cast<double>(k) * stage_s * 1e3) / 1e3;
    for (const Eigen::Vector3d& p : sol.horizon.skeleton[k]) frame.points.push_back(previewPoint(p));
    h.frames.push_back(std::move(frame));
  }
  for (int l = 0; l < kLinks; ++l) {
    h.min_clearance[l] = std::isfinite(sol.min_clearance[l]) ? sol.min_clearance[l] : (field ? field->maxDistance() : 0.0);
  }
  return h;
}

}  // namespace craneassist::server
