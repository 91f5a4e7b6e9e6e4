// Example messages shared by protocol_test and protocol_samples: server structs with
// plausible values (from deploy/config/crane.json and a running simulation), valid client
// frames, and frames each schema must refuse.
#pragma once

#include <string>
#include <vector>

#include "protocol/messages.hpp"

namespace craneassist::protocol::examples {

Welcome welcome();
Status movingStatus();   // goal set, no stop
Status stoppedStatus();  // stop_reason set, goal set
Status idleStatus();     // stop_reason null, goal null, eta and map_age unknown (NaN, +inf)
Reference reference();
Horizon horizon();
MapVoxels map();
Event event();
EdfSlice edfSlice();

struct Sample {
  std::string type;  // the schema it is checked against
  std::string text;  // one JSON message
};
// The output of every server builder, with the null and failure variants.
std::vector<Sample> serverSamples();
// Valid client frames, at least one per client type and one per variant (scene ops, optional fields).
std::vector<Sample> clientSamples();
// Frames that break their type's schema in one way each (client and server types).
std::vector<Sample> invalidSamples();

}  // namespace craneassist::protocol::examples
