#include "daemon/hardware.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "daemon/net_address.hpp"
#include "drivers/aravis/aravis_camera.hpp"
#include "drivers/async_axis.hpp"
#include "drivers/canopen/canopen_axis.hpp"
#include "drivers/canopen/canopen_bus.hpp"
#include "drivers/canopen/socketcan_transport.hpp"
#include "drivers/canopen/udp_transport.hpp"
#include "drivers/modbus/modbus_axis.hpp"
#include "drivers/modbus/modbus_link.hpp"
#include "drivers/modbus/register_map.hpp"

namespace ptz::daemon {
namespace {

namespace canopen = drivers::canopen;
constexpr double kZoomReadRateHz = 50.0;  // zoom axis reads per second (at most the control rate)
namespace modbus = drivers::modbus;

[[noreturn]] void fail(const Config& config, const std::string& key, const std::string& reason) {
  throw std::runtime_error(config.file + ": " + key + ": " + reason);
}

std::unique_ptr<drivers::Camera> make_camera(const Config& config, const std::string& role,
                                             const CameraConfig& c, const HardwareOptions& options) {
  if (c.backend != "aravis") {
    fail(config, role + ".camera.backend",
         "'" + c.backend + "' runs only on the virtual clock (ptztrackd --simulate)");
  }
  drivers::aravis::AravisCameraOptions o;
  o.name = role;
  o.device_id = c.device;
  o.pixel_format =
      c.pixel_format == "BayerRG8" ? drivers::PixelFormat::kBayerRG8 : drivers::PixelFormat::kMono8;
  o.region_width = c.width;
  o.region_height = c.height;
  o.frame_rate_hz = c.fps;
  o.exposure_s = c.exposure_us * 1e-6;
  if (c.gain_db > 0.0) o.gain = c.gain_db;
  if (c.packet_size > 0) {
    o.negotiate_packet_size = false;
    o.packet_size_bytes = c.packet_size;
  }
  o.stream_thread_priority = options.realtime_priority;
  try {
    return std::make_unique<drivers::aravis::AravisCamera>(o);
  } catch (const std::invalid_argument& e) {
    fail(config, role + ".camera", e.what());
  }
}

drivers::AxisLimits limits_of(const AxisConfig& a) {
  drivers::AxisLimits l;
  l.min_rad = a.min_rad;
  l.max_rad = a.max_rad;
  l.max_velocity_rad_s = a.max_velocity_rad_s;
  l.max_acceleration_rad_s2 = a.max_acceleration_rad_s2;
  return l;
}

canopen::CanopenBus& can_bus(RigHardware& hw, const Config& config, const std::string& key,
                             const std::string& interface, const HardwareOptions& options) {
  auto it = hw.can_buses.find(interface);
  if (it != hw.can_buses.end()) return *it->second;
  std::unique_ptr<canopen::CanTransport> transport;
  try {
    if (interface.rfind("udp:", 0) == 0) {
      UdpAddress a;
      std::string error;
      if (!parse_udp_interface(interface, &a, &error)) fail(config, key + ".interface", error);
      canopen::UdpTransportOptions u;
      u.hub_address = a.host;
      u.hub_port = a.port;
      transport = std::make_unique<canopen::UdpCanTransport>(u);
    } else {
      canopen::SocketCanOptions s;
      s.interface = interface;
      transport = std::make_unique<canopen::SocketCanTransport>(s);
    }
  } catch (const std::runtime_error& e) {
    fail(config, key + ".interface", e.what());
  } catch (const std::invalid_argument& e) {
    fail(config, key + ".interface", e.what());
  }
  canopen::CanopenBusOptions b;
  b.sync_hz = options.control_rate_hz;
  b.realtime_priority = options.realtime_priority;
  auto bus = std::make_unique<canopen::CanopenBus>(std::move(transport), b);
  return *hw.can_buses.emplace(interface, std::move(bus)).first->second;
}

std::shared_ptr<modbus::ModbusLink> modbus_link(RigHardware& hw, const Config& config,
                                                const std::string& key, const std::string& address) {
  auto it = hw.modbus_links.find(address);
  if (it != hw.modbus_links.end()) return it->second;
  modbus::LinkOptions o;
  if (std::string why; !modbus::parse_link_address(address, &o, &why)) {
    fail(config, key + ".address", "'" + address + "': " + why);
  }
  try {
    o.check();
  } catch (const std::invalid_argument& e) {
    fail(config, key + ".address", e.what());
  }
  auto link = std::make_shared<modbus::ModbusLink>(o);
  hw.modbus_links.emplace(address, link);
  return link;
}

std::unique_ptr<drivers::Axis> make_axis(RigHardware& hw, const Config& config,
                                         const std::string& key, const AxisConfig& a,
                                         const HardwareOptions& options) {
  if (a.protocol == "canopen") {
    canopen::CanopenAxisOptions o;
    o.name = key;
    o.node_id = static_cast<std::uint8_t>(a.node_id);
    o.encoder_bits = a.encoder_bits;
    o.limits = limits_of(a);
    try {
      o.check();
    } catch (const std::invalid_argument& e) {
      fail(config, key, e.what());
    }
    return std::make_unique<canopen::CanopenAxis>(
        can_bus(hw, config, key, a.can_interface, options), o);
  }
  modbus::ModbusAxisOptions o;
  o.name = key;
  o.unit_id = a.unit_id;
  o.unit = a.counts ? modbus::AxisUnit::kCounts : modbus::AxisUnit::kRadians;
  o.limits = limits_of(a);
  modbus::RegisterMap profile;
  try {
    o.check();
    profile = modbus::load_register_map(modbus::profile_path(a.profile));
  } catch (const std::exception& e) {
    fail(config, key + ".profile", e.what());
  }
  auto link = modbus_link(hw, config, key, a.modbus_address);
  try {
    // Modbus is request/response: its transactions run on the axis's own thread so that a slow
    // reply never blocks the control cycle (docs/daemon.md).
    drivers::AsyncAxisOptions async;
    // A lens motor is read at a lower rate: its position changes slowly, and the link it may share
    // with the slave's pan/tilt drives stays free for their set-points.
    async.rate_hz = a.counts ? std::min(options.control_rate_hz, kZoomReadRateHz)
                             : options.control_rate_hz;
    async.realtime_priority = options.realtime_priority;
    return std::make_unique<drivers::AsyncAxis>(
        std::make_unique<modbus::ModbusAxis>(o, std::move(profile), std::move(link)), async);
  } catch (const std::exception& e) {
    fail(config, key, e.what());
  }
}

}  // namespace

RigHardware::RigHardware() = default;
RigHardware::RigHardware(RigHardware&&) noexcept = default;
RigHardware& RigHardware::operator=(RigHardware&&) noexcept = default;
RigHardware::~RigHardware() {
  for (GimbalHardware* g : {&master, &slave}) {
    g->pan.reset();
    g->tilt.reset();
    g->zoom.reset();
    g->camera.reset();
  }
  can_buses.clear();
  modbus_links.clear();
}

std::vector<drivers::Axis*> RigHardware::axes() const {
  std::vector<drivers::Axis*> out;
  for (const GimbalHardware* g : {&master, &slave}) {
    for (drivers::Axis* a : {g->pan.get(), g->tilt.get(), g->zoom.get()}) {
      if (a != nullptr) out.push_back(a);
    }
  }
  return out;
}

control::AxisLimiterOptions limiter_options(const drivers::AxisLimits& l) {
  control::AxisLimiterOptions o;
  o.min_position_rad = l.min_rad;
  o.max_position_rad = l.max_rad;
  o.max_velocity_rad_s = l.max_velocity_rad_s;
  o.max_acceleration_rad_s2 = l.max_acceleration_rad_s2;
  return o;
}

bool parse_udp_interface(const std::string& text, UdpAddress* out, std::string* error) {
  const size_t last = text.rfind(':');
  if (text.rfind("udp:", 0) != 0 || last <= 4) {
    *error = "'" + text + "': expected udp:HOST:PORT";
    return false;
  }
  UdpAddress a;
  a.host = text.substr(4, last - 4);
  if (!parse_port(text.substr(last + 1), &a.port)) {
    *error = "'" + text + "': port must be 1..65535";
    return false;
  }
  *out = a;
  return true;
}

RigHardware open_rig_hardware(const Config& config, const HardwareOptions& options) {
  RigHardware hw;
  const std::pair<const char*, const GimbalConfig*> roles[] = {{"master", &config.master},
                                                               {"slave", &config.slave}};
  for (const auto& [role, g] : roles) {
    GimbalHardware& out = std::string(role) == "master" ? hw.master : hw.slave;
    out.camera = make_camera(config, role, g->camera, options);
    out.pan = make_axis(hw, config, std::string(role) + ".pan", g->pan, options);
    out.tilt = make_axis(hw, config, std::string(role) + ".tilt", g->tilt, options);
    if (g->zoom) out.zoom = make_axis(hw, config, std::string(role) + ".zoom", *g->zoom, options);
  }
  return hw;
}

}  // namespace ptz::daemon
