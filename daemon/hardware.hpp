// The rig's devices, built from the daemon's configuration: the two GigE Vision cameras (Aravis)
// and the pan/tilt(/zoom) axes over CANopen (SocketCAN or the UDP frame transport) or Modbus
// (TCP or RTU). One CanopenBus per CAN interface and one ModbusLink per Modbus address are shared
// by the axes on them. Construction opens nothing that can fail slowly; configure() on each device
// connects (the caller decides the order and handles failures).
#pragma once

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "control/axis_limiter.hpp"
#include "daemon/config.hpp"
#include "drivers/axis.hpp"
#include "drivers/camera.hpp"

namespace ptz::drivers::canopen {
class CanopenBus;
}
namespace ptz::drivers::modbus {
class ModbusLink;
}

namespace ptz::daemon {

struct GimbalHardware {
  std::unique_ptr<drivers::Camera> camera;
  std::unique_ptr<drivers::Axis> pan, tilt, zoom;  // zoom may be null
};

struct RigHardware {
  RigHardware();
  ~RigHardware();  // axes first, then the buses and links they use
  RigHardware(RigHardware&&) noexcept;
  RigHardware& operator=(RigHardware&&) noexcept;

  std::map<std::string, std::unique_ptr<drivers::canopen::CanopenBus>> can_buses;  // by interface
  std::map<std::string, std::shared_ptr<drivers::modbus::ModbusLink>> modbus_links;  // by address
  GimbalHardware master, slave;

  // Every axis, master first: for lifecycle loops.
  std::vector<drivers::Axis*> axes() const;
};

struct HardwareOptions {
  double control_rate_hz = 100.0;  // CANopen SYNC rate (one set-point per SYNC)
  int realtime_priority = 0;       // SCHED_FIFO for bus threads and camera stream threads
};

// Builds the devices (does not configure them). Throws ConfigError-style std::runtime_error
// "FILE: master.pan: reason" for a bad interface or address, an unreadable Modbus profile, or a
// camera backend other than "aravis" (the in-process backend runs only on the virtual clock).
RigHardware open_rig_hardware(const Config& config, const HardwareOptions& options = {});

// The rate limiter of an axis's soft limits (manual slews, the pointing controller in simulation).
control::AxisLimiterOptions limiter_options(const drivers::AxisLimits& limits);

// "udp:HOST:PORT" / "can0" / "tcp:HOST:PORT" / "rtu:/dev/X:BAUD" parsing, exposed for tests.
struct UdpAddress {
  std::string host;
  std::uint16_t port = 0;
};
// Returns false (with `error`) when `text` is not "udp:HOST:PORT".
bool parse_udp_interface(const std::string& text, UdpAddress* out, std::string* error);

}  // namespace ptz::daemon
