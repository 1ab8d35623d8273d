// Real-time scheduling for the drivers' own threads (bus I/O, frame transports, axis workers).
#pragma once

namespace ptz::drivers {

// Gives the calling thread SCHED_FIFO `priority` (1..99; 0 or less: no change, true). False when
// refused (no CAP_SYS_NICE / RLIMIT_RTPRIO, or inside a user namespace).
bool set_realtime_priority(int priority);

}  // namespace ptz::drivers
