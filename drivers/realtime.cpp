#include "drivers/realtime.hpp"

#include <pthread.h>
#include <sched.h>

namespace ptz::drivers {

bool set_realtime_priority(int priority) {
  if (priority <= 0) return true;
  sched_param p{};
  p.sched_priority = priority;
  return pthread_setschedparam(pthread_self(), SCHED_FIFO, &p) == 0;
}

}  // namespace ptz::drivers
