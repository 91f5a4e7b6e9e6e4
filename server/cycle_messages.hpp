// The protocol's picture of one navigator cycle: the part of the status record the cycle
// decides, and the MPC's horizon as skeleton points. The service's control loop and a
// recorded scenario (`scenario --record`) build them with the same code, so that a
// recording of either reads alike.
#pragma once

#include <optional>

#include "control/assist/navigator.hpp"
#include "control/crane/types.hpp"
#include "perception/distance_field_snapshot.hpp"
#include "protocol/messages.hpp"

namespace craneassist::server {

struct CycleFacts {
  double now = 0;                           // s, the cycle's time
  assist::Mode mode = assist::Mode::kAuto;  // the navigator's mode after the cycle
  crane::JointVectorD q = crane::JointVectorD::Zero(), qd = crane::JointVectorD::Zero();  // what it steered on
  const assist::CycleOutput* out = nullptr;
  const perception::DistanceFieldSnapshot* field = nullptr;  // the cycle's field (none before the first)
  std::optional<crane::GripperPose> goal;
  bool solved = true;                       // false: the navigator did not run (no usable reading)
};

// Fills state, mode, stop_reason, q, qd, gripper, sway, clearance on the field, the MPC's
// figures, progress, the joystick gate, the plan's flags, goal and the map's age and
// version. Leaves seq, time, authority, the loop's own figures and the LiDARs to the caller.
void fillCycleStatus(protocol::Status& st, const crane::CraneModel& model, const CycleFacts& facts);

// The MPC's predicted skeleton at the stages of `sol`, `stage_s` apart.
protocol::Horizon cycleHorizon(const mpc::MpcSolution& sol, double stage_s, double now,
                               const perception::DistanceFieldSnapshot* field);

}  // namespace craneassist::server
