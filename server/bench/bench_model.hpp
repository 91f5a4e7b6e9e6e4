#pragma once

#include "control/crane/parameters.hpp"
#include "server/bench/harness.hpp"

namespace craneassist::bench {

// model_step_ns: one controller-model step of 0.1 s (RK4, double);
// model_jacobian_ns: the same step with its Jacobian w.r.t. state and input (AutoDiff).
Report benchModel(const crane::CraneModel& model);

}  // namespace craneassist::bench
