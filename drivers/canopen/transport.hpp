// CAN transports behind one interface: SocketCAN raw sockets on the rig, and one struct can_frame
// per UDP datagram on loopback where the kernel has no CAN (CI, the simulator). Both use the codec
// in can_frame.hpp.
//
// Contract: send() never blocks (a full queue is kWouldBlock and counted; the caller drops the
// frame and carries on with its cycle); receive() blocks at most `timeout_ns` (0: poll). send() is
// safe to call from several threads at once; receive() from one thread at a time.
#pragma once

#include <atomic>
#include <cstdint>
#include <string>

#include "drivers/canopen/can_frame.hpp"
#include "drivers/lifecycle.hpp"
#include "drivers/realtime.hpp"

namespace ptz::drivers::canopen {

enum class TransportStatus : std::uint8_t {
  kOk,
  kTimeout,     // receive: nothing within the timeout
  kWouldBlock,  // send: kernel queue full (ENOBUFS/EAGAIN); frame dropped
  kErrorFrame,  // receive: an error frame (SocketCAN), returned in *frame for inspection
  kBusOff,      // receive: the controller went bus-off (error frame with CAN_ERR_BUSOFF)
  kError,       // an OS error (errno in counters().last_errno)
};
const char* to_string(TransportStatus status);

struct TransportCounters {
  std::atomic<std::uint64_t> sent{0};
  std::atomic<std::uint64_t> received{0};
  std::atomic<std::uint64_t> send_would_block{0};
  std::atomic<std::uint64_t> send_errors{0};
  std::atomic<std::uint64_t> receive_errors{0};
  std::atomic<std::uint64_t> malformed{0};     // datagrams/frames rejected by the codec
  std::atomic<std::uint64_t> error_frames{0};
  std::atomic<std::uint64_t> bus_off{0};
  std::atomic<int> last_errno{0};
};

class CanTransport {
 public:
  virtual ~CanTransport() = default;
  virtual TransportStatus send(const CanFrame& frame) = 0;
  virtual TransportStatus receive(CanFrame* frame, TimeNs timeout_ns) = 0;
  virtual const TransportCounters& counters() const = 0;
  // e.g. "udp 127.0.0.1:40000 via hub 127.0.0.1:11898" or "socketcan can0".
  virtual std::string describe() const = 0;
};

}  // namespace ptz::drivers::canopen
