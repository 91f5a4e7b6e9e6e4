#include "control/assist/stop_code.hpp"

#include <array>

namespace craneassist::assist {

namespace {

struct Entry {
  StopCode code;
  const char* wire;
  const char* text;
};

constexpr std::array kEntries = {
    Entry{StopCode::kOperatorStop, "operator_stop", "Stopped by the operator."},
    Entry{StopCode::kBlockedByObstacle, "blocked_by_obstacle", "An obstacle blocks the way and no way around it was found."},
    Entry{StopCode::kGoalUnreachable, "goal_unreachable", "The crane cannot reach that gripper position."},
    Entry{StopCode::kNoCollisionFreePath, "no_collision_free_path", "No collision-free path to the goal was found."},
    Entry{StopCode::kOperatorLinkLost, "operator_link_lost", "The operator's tablet stopped answering."},
    Entry{StopCode::kJoystickLost, "joystick_lost", "The joystick stopped sending."},
    Entry{StopCode::kMapStale, "map_stale", "The obstacle map is out of date: the LiDAR or the mapping has stalled."},
    Entry{StopCode::kJointFeedbackStale, "joint_feedback_stale", "Joint sensor readings stopped arriving."},
    Entry{StopCode::kSolverFailure, "solver_failure", "The motion controller found no safe command and braked."},
    Entry{StopCode::kJointLimit, "joint_limit", "A joint is beyond its limit."},
    Entry{StopCode::kEmergencyStop, "emergency_stop", "Emergency stop."},
    Entry{StopCode::kServiceShutdown, "service_shutdown", "The assist service is shutting down."},
    Entry{StopCode::kEnableReleased, "enable_released", "The enable button was released; hold it to go on."},
    Entry{StopCode::kUnobservedSpace, "unobserved_space",
          "Only space that no sensor has seen leads on; the crane does not move into it."},
    Entry{StopCode::kLidarStale, "lidar_stale", "A LiDAR stopped sending: the crane does not move on a map it cannot keep up to date."},
    Entry{StopCode::kJointFeedbackInvalid, "joint_feedback_invalid",
          "A joint sensor reads something impossible (not a number, frozen, or a jump); the valves are closed until the operator resumes."},
    Entry{StopCode::kPlannerFailure, "planner_failure", "The path planner failed with an internal error; the crane holds. Try the goal again."},
};

constexpr std::array<StopCode, kEntries.size()> codes() {
  std::array<StopCode, kEntries.size()> out{};
  for (std::size_t i = 0; i < kEntries.size(); ++i) out[i] = kEntries[i].code;
  return out;
}
constexpr std::array kCodes = codes();

// The table is in the enumeration's order, so an enumerator indexes its entry.
constexpr bool inOrder() {
  for (std::size_t i = 0; i < kEntries.size(); ++i) {
    if (static_cast<std::size_t>(kEntries[i].code) != i) return false;
  }
  return true;
}
static_assert(inOrder(), "kEntries must list every StopCode once, in the enumeration's order");
static_assert(static_cast<std::size_t>(StopCode::kPlannerFailure) + 1 == kEntries.size(), "a StopCode has no entry");

}  // namespace

const char* toString(StopCode code) { return kEntries[static_cast<std::size_t>(code)].wire; }
const char* stopText(StopCode code) { return kEntries[static_cast<std::size_t>(code)].text; }

std::optional<StopCode> parseStopCode(std::string_view code) {
  for (const Entry& e : kEntries) {
    if (code == e.wire) return e.code;
  }
  return std::nullopt;
}

std::span<const StopCode> allStopCodes() { return kCodes; }

}  // namespace craneassist::assist
