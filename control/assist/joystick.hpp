// Joystick blending: what the operator's sticks mean in each mode, as the pieces the
// navigator composes into one control cycle. Free of threads and clocks.
//
// - manual: the sticks are valve commands, through the valve map as on today's cranes;
//   manualGate() scales them down near obstacles and to zero before contact.
// - assist: the sticks are actuated-joint velocity requests (full stick = the joint's
//   velocity limit); jointReference() integrates them over the MPC's horizon.
// - tip: the sticks command the boom tip (slew rate, radial and vertical speed in the
//   boom's vertical plane, rotator rate); tipReference() turns that into a joint
//   reference by differential inverse kinematics, so that the tip moves on a straight line
//   in that plane however the MPC retimes it.
// - auto: the sticks are ignored; the enable button gates the goal's motion.
#pragma once

#include <array>
#include <optional>
#include <string>

#include <Eigen/Core>
#include <nlohmann/json_fwd.hpp>

#include "control/crane/discrete_dynamics.hpp"
#include "control/crane/parameters.hpp"
#include "control/crane/types.hpp"
#include "planning/cubic_spline.hpp"

namespace craneassist::perception {
class DistanceFieldSnapshot;
}

namespace craneassist::assist {

enum class Mode { kManual, kAssist, kTip, kAuto };
const char* toString(Mode m);
std::optional<Mode> parseMode(const std::string& s);  // "manual" | "assist" | "tip" | "auto"

// The operator's sticks for one cycle. `present` false: no fresh, valid joystick reading
// (never received, stale, or invalid); the sticks then count as neutral and the enable
// button as released. The host decides whether that is a joystick_lost stop.
struct OperatorInput {
  bool present = false;
  crane::ActuatedVectorD axes = crane::ActuatedVectorD::Zero();  // [-1, 1], actuated-joint order
  bool enable = false;
};

struct JoystickConfig {
  double neutral_band = 0.03;       // |axis| at or below this is neutral
  // Tip control at full stick.
  double tip_slew_rate = 0.25;      // rad/s
  double tip_radial_speed = 0.5;    // m/s
  double tip_vertical_speed = 0.5;  // m/s
  double tip_rotator_rate = 0.6;    // rad/s
  // The redundancy of boom, arm and telescope in the vertical plane: per joint a weight on
  // its velocity relative to its range (larger: moved less), and the pull towards the
  // middle of its range in the null space (1/s).
  std::array<double, 3> tip_joint_weights{1.0, 1.0, 1.0};
  double tip_centering_gain = 0.2;
  // Manual mode's gate: the clearance (m, on the distance field) at which the command is
  // stopped and the clearance from which it is scaled down, how long the operator's
  // command is assumed to hold before braking starts (s), and how long the rollout keeps
  // watching the swinging load after the joints have stopped (s).
  double gate_stop_clearance = 0.15;
  double gate_slow_clearance = 0.8;
  double gate_reaction_s = 0.2;
  double gate_settle_s = 1.5;
  // manual: the operator's command ramps from neutral to full in this time (s), as a
  // crane's valve controller ramps it; never faster than the joint's acceleration limit.
  double manual_ramp_s = 1.0;
  // manual: once the gate held the operator back, the MPC filters the command (tracks it
  // with collision terms and damping) until the gate has let it through for this long (s).
  double manual_release_s = 1.0;
  // Sticks released: the MPC holds where the crane can stop with its tracking weight
  // scaled by this, so that damping the swinging load weighs more than the exact spot.
  double release_track_scale = 1.0;
};
JoystickConfig parseJoystickConfig(const nlohmann::json& j, const std::string& path);

// True when any axis is out of the neutral band.
bool deflected(const JoystickConfig& c, const OperatorInput& in);
// The axes with the neutral band removed (0 inside it), clamped to [-1, 1].
crane::ActuatedVectorD shapedAxes(const JoystickConfig& c, const OperatorInput& in);

// manual: the commanded joint velocities the valve map gives for these stick positions.
crane::ActuatedVectorD manualVelocities(const crane::CraneModel& m, const crane::ActuatedVectorD& axes);
// assist: axis times the joint's velocity limit.
crane::ActuatedVectorD assistVelocities(const crane::CraneModel& m, const crane::ActuatedVectorD& axes);

// q_A,d(t) = q_A + v t over [0, step * steps], clipped to the joint limits, as a spline
// through one knot per step.
planning::CubicSpline jointReference(const crane::CraneModel& m, const crane::ActuatedVectorD& q_actuated,
                                     const crane::ActuatedVectorD& velocity, double step, int steps);

// Tip control: the commanded tip motion for these sticks.
struct TipCommand {
  double slew_rate = 0;  // rad/s
  double radial = 0;     // m/s, away from the slew axis
  double vertical = 0;   // m/s, up
  double rotator = 0;    // rad/s
};
TipCommand tipCommand(const JoystickConfig& c, const crane::ActuatedVectorD& axes);

// The joint reference over the horizon that moves the telescope tip (the universal joint)
// by the command from configuration q: slew and rotator integrate directly; in the boom's
// vertical plane the tip's target advances on a straight line and boom, arm and telescope
// follow it by weighted damped least squares with a null-space pull towards mid-range.
// Where a joint would pass its velocity limit the line is travelled more slowly (the
// direction is kept); where a joint reaches a position limit it is frozen there and the
// others carry on as far as they can. Also reports how far the tip's target got.
struct TipReference {
  planning::CubicSpline spline;
  double line_fraction = 1;  // distance the target travelled / what was commanded, [0, 1]
};
// `line_origin` (r, z in the boom's plane): the point the current straight motion started
// from. Given, the target starts from the current tip's projection onto the line through
// it along the command, so that errors in following do not add up to a drift off the
// line from cycle to cycle.
TipReference tipReference(const crane::CraneModel& m, const JoystickConfig& c, const crane::JointVectorD& q,
                          const TipCommand& command, double step, int steps,
                          const std::optional<Eigen::Vector2d>& line_origin = std::nullopt);
// The telescope tip in the boom's vertical plane: distance from the slew axis and height.
Eigen::Vector2d planeTip(const crane::CraneModel& m, const crane::JointVectorD& q);

// Manual mode's gate: the largest scale s in [0, 1] for the operator's commanded
// velocities such that, holding s u for gate_reaction_s and then braking at the
// acceleration limits, the controller model (swinging load included) keeps every link at
// least min(gate_stop_clearance, its clearance now) clear on the field, and scaled down
// linearly between gate_slow_clearance and gate_stop_clearance of the rollout's least
// clearance when the motion closes in on an obstacle. A motion that opens the clearance is
// never held back. Without a field: s = 0 (nothing is known to be clear).
struct GateResult {
  double scale = 0;
  // False when even braking now (s = 0) breaks the clearance floor: a swinging load headed
  // for an obstacle, which no scaling of the operator's command prevents. The navigator
  // then takes over with the MPC (hold, collision terms, sway damping) until it is safe.
  bool braking_safe = true;
  double min_clearance = 0;  // m, the rollout's least clearance at that scale
  int limiting_link = -1;    // the link that set it (-1: none held it back)
};
GateResult manualGate(const crane::CraneModel& m, const JoystickConfig& c, const crane::StateVectorD& x,
                      const crane::ActuatedVectorD& command, const perception::DistanceFieldSnapshot* field,
                      double step);

}  // namespace craneassist::assist
