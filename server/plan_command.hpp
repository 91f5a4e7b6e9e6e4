// `craneassist plan --scene FILE --start "q1 ... q7" --goal "x y z yaw"`: one global plan on
// the scene's distance field, printed as JSON (DESIGN.md).
#pragma once

#include <string>

namespace craneassist::server {

struct PlanCommand {
  std::string scene_file, start, goal, crane_file, perception_file;
  double time_budget = 1.0;
  unsigned long long seed = 1;
};

int runPlanCommand(const PlanCommand& command);

}  // namespace craneassist::server
