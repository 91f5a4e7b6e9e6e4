// Inverse kinematics of the operator's 4D gripper pose (grapple centre x, y, z and yaw)
// with the gripper hanging at rest (the passive equilibrium for the solution's q_A).
//
// Redundancy: three joints (boom, arm, telescope) place the tip in the crane's plane, a
// one-parameter family. We pick the member nearest to a seed configuration in the
// range-normalised metric sum_i ((q_i - seed_i) / (max_i - min_i))^2, inside the joint
// limits, with every collision sphere above the ground. The rotator takes the yaw (the
// equivalent angle nearest to the seed within its limits).
#pragma once

#include <string>

#include "control/crane/parameters.hpp"
#include "control/crane/types.hpp"

namespace craneassist::crane {

enum class IkFailure { kNone, kOutOfReach, kBelowGround, kJointLimit };
const char* toString(IkFailure f);

struct IkResult {
  bool ok = false;
  JointVectorD q = JointVectorD::Zero();   // the solution, passive joints at equilibrium
  IkFailure failure = IkFailure::kNone;
  std::string message;                     // for the operator when !ok
  double position_error = 0;               // m, achieved grapple centre vs target
  double yaw_error = 0;                    // rad
};

struct IkOptions {
  double ground_z = 0;          // world height of the ground
  double ground_clearance = 0;  // every sphere's surface at least this far above ground
};

IkResult solveInverseKinematics(const CraneModel& m, const GripperPose& target, const JointVectorD& seed,
                                const IkOptions& options = {});

}  // namespace craneassist::crane
