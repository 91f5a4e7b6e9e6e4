#pragma once

#include <string>

#include "control/crane/parameters.hpp"
#include "server/bench/harness.hpp"

namespace craneassist::bench {

// The MPC's solve times over every cycle of the shipped scenarios that run it
// (deploy/scenarios/, controller.mpc true), and the cost gap of the budgeted solution
// against a converged solve of the same problem, along a closed-loop stop in front of a
// wall (the controller model as the plant).
Report benchMpc(const crane::CraneModel& model, const std::string& config_dir, const std::string& scenarios_dir);

}  // namespace craneassist::bench
