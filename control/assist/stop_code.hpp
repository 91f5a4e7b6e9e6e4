// Why the crane stopped: one enumerator per stop reason of DESIGN.md, its wire code and
// its sentence for the operator, in one place. The status schema enumerates the same
// codes and the cab's words are checked against them (protocol/test), so a code that is
// misspelt anywhere fails the build or a test.
#pragma once

#include <optional>
#include <span>
#include <string_view>

namespace craneassist::assist {

enum class StopCode {
  kOperatorStop,
  kBlockedByObstacle,
  kGoalUnreachable,
  kNoCollisionFreePath,
  kOperatorLinkLost,
  kJoystickLost,
  kMapStale,
  kJointFeedbackStale,
  kSolverFailure,
  kJointLimit,
  kEmergencyStop,
  kServiceShutdown,
  kEnableReleased,
  kUnobservedSpace,
  kLidarStale,
  kJointFeedbackInvalid,
  kPlannerFailure,
};

// The wire code ("operator_stop", ...).
const char* toString(StopCode code);
// The sentence for the operator.
const char* stopText(StopCode code);
// The code for a wire code; nullopt for anything else.
std::optional<StopCode> parseStopCode(std::string_view code);
// Every code, in the enumeration's order.
std::span<const StopCode> allStopCodes();

}  // namespace craneassist::assist
