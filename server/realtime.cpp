#include "server/realtime.hpp"

#include <pthread.h>
#include <sched.h>

#include <cstring>

#include "server/log.hpp"

namespace craneassist::server {

bool setRealtimePriority(std::thread& thread, int priority, const char* module) {
  if (priority <= 0) return false;
  sched_param p{};
  p.sched_priority = priority;
  const int rc = pthread_setschedparam(thread.native_handle(), SCHED_FIFO, &p);
  if (rc != 0) {
    log::write(log::kWarning, module, "SCHED_FIFO priority %d refused (%s): normal scheduling", priority,
               std::strerror(rc));
    return false;
  }
  log::write(log::kInfo, module, "thread on SCHED_FIFO priority %d", priority);
  return true;
}

}  // namespace craneassist::server
