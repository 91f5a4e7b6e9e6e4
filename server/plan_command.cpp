#include "server/plan_command.hpp"

#include "server/cli_input.hpp"

#include <cstdio>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <vector>

#include <nlohmann/json.hpp>

#include "control/crane/json_reader.hpp"
#include "control/crane/parameters.hpp"
#include "perception/perception_config.hpp"
#include "perception/scene_raster.hpp"
#include "planning/vpsto_planner.hpp"

namespace craneassist::server {

int runPlanCommand(const PlanCommand& c) {
  if (!(c.time_budget > 0) || c.time_budget > 600) throw std::invalid_argument("--time-budget must be in (0, 600] s");
  const std::vector<double> start = parseNumbers(c.start, crane::kJoints, "--start");
  const std::vector<double> goal = parseNumbers(c.goal, 4, "--goal");
  const crane::CraneModel model = crane::loadCraneModel(c.crane_file);
  const perception::PerceptionConfig config = perception::loadPerceptionConfig(c.perception_file);
  const perception::Scene scene = loadSceneFile(c.scene_file);
  crane::JointVectorD q;
  for (int i = 0; i < crane::kJoints; ++i) q[i] = start[i];
  for (int i = 0; i < crane::kActuated; ++i) {
    if (q[i] < model.limits[i].min || q[i] > model.limits[i].max) {
      throw std::invalid_argument(std::string("--start: ") + crane::kJointNames[i] + " is outside its limits");
    }
  }
  const auto grid = perception::GridSpec::around(config.map_min, config.map_max, config.resolution);
  const planning::SnapshotDistance field(perception::sceneSnapshot(scene, grid, config.max_distance, 0.0));
  planning::PlannerOptions options;
  options.time_budget = c.time_budget;
  options.seed = c.seed;
  options.ground_z = scene.ground_z;
  const planning::PlanResult r =
      planning::planToPose(model, field, q, {goal[0], goal[1], goal[2], goal[3]}, options);
  nlohmann::ordered_json out;
  out["ok"] = r.ok;
  if (r.ok) {
    out["duration"] = r.duration;
    out["planning_time"] = r.planning_time;
    out["min_clearance"] = r.min_clearance;
    out["iterations"] = r.iterations;
    out["evaluations"] = r.evaluations;
    out["dense_search"] = r.dense_search;
    out["goal_q"] = std::vector<double>(r.goal.data(), r.goal.data() + crane::kJoints);
    out["reference"] = r.reference.toJson();
  } else {
    out["error"] = {{"code", planning::toString(r.error)}, {"message", r.message}};
    out["planning_time"] = r.planning_time;
    out["dense_search"] = r.dense_search;
  }
  std::printf("%s\n", out.dump().c_str());
  return 0;
}

}  // namespace craneassist::server
