// SCHED_FIFO priority of the simulated devices' threads (CAN hub, CiA 402 host, Modbus servers)
// where permitted. Above the daemon's (20): real drives have CPUs of their own, so a busy host must
// not make the simulated ones miss heartbeats the daemon sent in time.
#pragma once

namespace ptz::sim {

inline constexpr int kDevicePriority = 30;

}  // namespace ptz::sim
