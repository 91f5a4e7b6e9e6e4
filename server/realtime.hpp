// SCHED_FIFO for the threads that must not wait behind the planner or the network: the
// control loop, and in the simulation the physics thread (it plays the crane, which is
// never late). Refusal (no CAP_SYS_NICE, no RLIMIT_RTPRIO) is logged and the thread keeps
// normal scheduling.
#pragma once

#include <thread>

namespace craneassist::server {

// priority 0 leaves the thread alone; returns whether SCHED_FIFO was granted.
bool setRealtimePriority(std::thread& thread, int priority, const char* module);

}  // namespace craneassist::server
