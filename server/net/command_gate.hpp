// The command gate: the policy for what an operator holding command authority may ask of
// the crane, in one place. Goals, mode changes and resumes are judged against the last
// control snapshot (the crane's mode, state, joint-feedback freshness and map age) and
// either become one command for the control loop, with the event that reports it, or a
// refusal with its code. No sessions, no sockets, no side effects: the hub asks, acks or
// refuses, and submits. Roles, rate limits and the authority lease are the hub's and the
// Authority's (authority.hpp); the control loop reports a command it had to drop after
// the ack as a refusal event of its own.
#pragma once

#include <optional>
#include <string>

#include "control/crane/parameters.hpp"
#include "protocol/messages.hpp"
#include "server/control_loop.hpp"

namespace craneassist::server::net {

struct GateDecision {
  std::optional<ControlCommand> command;  // accepted: submit this
  std::string event;                      // accepted: the event text that reports it
  std::string code, message;              // refused: the refusal
  bool accepted() const { return command.has_value(); }
};

class CommandGate {
 public:
  // `map_stale_s`: the navigator's; a goal on an older map is refused.
  CommandGate(const crane::CraneModel& model, double ground_z, double map_stale_s)
      : model_(model), ground_z_(ground_z), map_stale_s_(map_stale_s) {}

  // `latest` is the last published snapshot, null before the first.
  GateDecision goal(const protocol::Goal& g, const std::string& sender, const ControlSnapshot* latest) const;
  GateDecision mode(const protocol::ModeRequest& m, const std::string& sender) const;
  GateDecision resume(const std::string& sender, const ControlSnapshot* latest) const;

 private:
  const crane::CraneModel& model_;
  double ground_z_;
  double map_stale_s_;
};

}  // namespace craneassist::server::net
