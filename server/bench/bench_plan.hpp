#pragma once

#include <string>

#include "control/crane/parameters.hpp"
#include "perception/perception_config.hpp"
#include "server/bench/harness.hpp"

namespace craneassist::bench {

// A fixed set of planning queries in the shipped yards (deploy/scenes/), on the
// rasterised scene's distance field: PFRC-VP-STO and the OMPL baseline side by side.
Report benchPlan(const crane::CraneModel& model, const perception::PerceptionConfig& config,
                 const std::string& scenes_dir);

}  // namespace craneassist::bench
