#pragma once

#include "control/crane/parameters.hpp"
#include "perception/perception_config.hpp"
#include "server/bench/harness.hpp"

namespace craneassist::bench {

// The perception step on the default volume with the simulated Avia in a yard with
// several obstacles, the crane moving; side by side, the same occupancy changes fed to
// OctoMap's dynamicEDT3D; accuracy of both against an exact Euclidean transform.
Report benchEdf(const crane::CraneModel& model, const perception::PerceptionConfig& config, int scans = 80);

}  // namespace craneassist::bench
