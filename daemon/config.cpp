#include "daemon/config.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "daemon/cot.hpp"
#include "daemon/hardware.hpp"
#include "drivers/modbus/modbus_link.hpp"

namespace ptz::daemon {
namespace {

namespace fs = std::filesystem;

std::string resolve(const std::string& path, const std::string& config_file) {
  if (path.empty() || fs::path(path).is_absolute()) return path;
  return (fs::path(config_file).parent_path() / path).lexically_normal().string();
}

CameraConfig read_camera(TomlReader t) {
  CameraConfig c;
  c.backend = t.choice("backend", {"aravis", "inprocess"});
  c.device = t.string("device");
  c.pixel_format = t.choice("pixel_format", {"Mono8", "BayerRG8"}, "Mono8");
  c.width = static_cast<int>(t.integer("width", 16, 16384));
  c.height = static_cast<int>(t.integer("height", 16, 16384));
  c.fps = t.number("fps", 0.1, 1000.0, 30.0);
  c.exposure_us = t.number("exposure_us", 1.0, 1e7, 5000.0);
  c.gain_db = t.number("gain_db", 0.0, 48.0, 0.0);
  c.packet_size = static_cast<int>(t.integer("packet_size", 0, 16000, 0));
  if (c.packet_size != 0 && c.packet_size < 576) {
    t.fail("packet_size", "must be 0 (negotiate) or at least 576 bytes");
  }
  t.finish();
  return c;
}

// Device addresses checked when the file is read, by the parsers the hardware set-up uses: a
// damaged address is a configuration error before anything connects or moves.
void check_modbus_address(TomlReader& t, const std::string& address) {
  drivers::modbus::LinkOptions o;
  if (std::string why; !drivers::modbus::parse_link_address(address, &o, &why)) {
    t.fail("address", "'" + address + "': " + why);
  }
}

void check_can_interface(TomlReader& t, const std::string& interface) {
  if (interface.rfind("udp:", 0) == 0) {
    UdpAddress a;
    if (std::string why; !parse_udp_interface(interface, &a, &why)) t.fail("interface", why);
  } else if (interface.empty() || interface.size() > 15 ||
             interface.find_first_of("/: \t") != std::string::npos) {
    t.fail("interface", "'" + interface +
                            "': not a SocketCAN interface name (1 to 15 characters) or "
                            "udp:HOST:PORT");
  }
}

AxisConfig read_axis(TomlReader t, double range_lo_deg, double range_hi_deg) {
  AxisConfig a;
  a.protocol = t.choice("protocol", {"canopen", "modbus"});
  if (a.protocol == "canopen") {
    a.node_id = static_cast<int>(t.integer("node_id", 1, 127));
    a.can_interface = t.string("interface");
    check_can_interface(t, a.can_interface);
  } else {
    a.modbus_address = t.string("address");
    check_modbus_address(t, a.modbus_address);
    a.unit_id = static_cast<int>(t.integer("unit_id", 0, 247, 1));
    a.profile = t.string("profile");
  }
  a.encoder_bits = static_cast<int>(t.integer("encoder_bits", 8, 32, 20));
  a.min_rad = t.degrees("min_deg", range_lo_deg, range_hi_deg);
  a.max_rad = t.degrees("max_deg", range_lo_deg, range_hi_deg);
  if (!(a.min_rad < a.max_rad)) t.fail("min_deg", "must be below max_deg");
  a.max_velocity_rad_s = t.degrees("max_velocity_deg_s", 0.001, 1000.0);
  a.max_acceleration_rad_s2 = t.degrees("max_acceleration_deg_s2", 0.001, 100000.0);
  t.finish();
  return a;
}

// A lens motor: Modbus only (its driver reports raw encoder counts,
// drivers/modbus/modbus_axis.hpp), travel and rates in counts.
AxisConfig read_zoom_axis(TomlReader t) {
  AxisConfig a;
  a.counts = true;
  a.protocol = t.choice("protocol", {"canopen", "modbus"});
  if (a.protocol != "modbus") {
    t.fail("protocol",
           "a zoom axis must be a Modbus lens motor (CANopen zoom axes are not "
           "supported in this version)");
  }
  a.modbus_address = t.string("address");
  check_modbus_address(t, a.modbus_address);
  a.unit_id = static_cast<int>(t.integer("unit_id", 0, 247, 1));
  a.profile = t.string("profile");
  constexpr double kMaxCounts = 2147483647.0;  // a signed 32-bit position register
  a.min_rad = t.number("min", -kMaxCounts, kMaxCounts);
  a.max_rad = t.number("max", -kMaxCounts, kMaxCounts);
  if (!(a.min_rad < a.max_rad)) t.fail("min", "must be below max");
  a.max_velocity_rad_s = t.number("max_velocity_per_s", 1e-3, 1e9);
  a.max_acceleration_rad_s2 = t.number("max_acceleration_per_s2", 1e-3, 1e10);
  t.finish();
  return a;
}

GimbalConfig read_gimbal(TomlReader t) {
  GimbalConfig g;
  g.camera = read_camera(t.table("camera"));
  g.pan = read_axis(t.table("pan"), -540.0, 540.0);
  g.tilt = read_axis(t.table("tilt"), -90.0, 90.0);
  if (auto zoom = t.optional_table("zoom")) g.zoom = read_zoom_axis(*zoom);
  t.finish();
  return g;
}

TcpServerOptions read_server(TomlReader t, std::uint16_t default_port) {
  TcpServerOptions o;
  o.bind_address = t.string("address", "127.0.0.1");
  o.port = static_cast<std::uint16_t>(t.integer("port", 0, 65535, default_port));
  o.max_connections = static_cast<size_t>(t.integer("max_connections", 1, 1024, 32));
  try {
    o.check(t.key_path(""));
  } catch (const std::invalid_argument&) {
    t.fail("address", "'" + o.bind_address + "' is not an IPv4 address");
  }
  t.finish();
  return o;
}

}  // namespace

Config load_config(const std::string& file, ConfigUse use) {
  const toml::table root_table = TomlReader::parse_file(file);
  TomlReader root(root_table, file);
  Config c;
  c.file = file;

  TomlReader site = root.table("site");
  c.site.latitude_rad = site.degrees("latitude_deg", -90.0, 90.0);
  c.site.longitude_rad = site.degrees("longitude_deg", -180.0, 180.0);
  c.site.height_m = site.number("height_m", -500.0, 9000.0);
  site.finish();

  TomlReader calibration = root.table("calibration");
  const bool daemon = use == ConfigUse::kDaemon;
  if (daemon || calibration.has("file")) {
    c.calibration_file = resolve(calibration.string("file"), file);
    if (daemon && !fs::is_regular_file(c.calibration_file)) {
      calibration.fail("file", "'" + c.calibration_file + "' does not exist or is not a file");
    }
  }
  if (daemon || calibration.has("slave_intrinsics")) {
    c.slave_intrinsics_file = resolve(calibration.string("slave_intrinsics"), file);
    if (daemon && !fs::is_regular_file(c.slave_intrinsics_file)) {
      calibration.fail("slave_intrinsics",
                       "'" + c.slave_intrinsics_file + "' does not exist or is not a file");
    }
  }
  if (calibration.has("slave_zoom_lens")) {
    c.slave_zoom_lens_file = resolve(calibration.string("slave_zoom_lens"), file);
    if (!fs::is_regular_file(c.slave_zoom_lens_file)) {
      calibration.fail("slave_zoom_lens",
                       "'" + c.slave_zoom_lens_file + "' does not exist or is not a file");
    }
  }
  if (calibration.has("slave_base_survey_m")) {
    const std::vector<double> b = calibration.number_array("slave_base_survey_m", 3, 3);
    const bool finite = std::all_of(
        b.begin(), b.end(), [](double x) { return std::isfinite(x) && std::abs(x) <= 1000.0; });
    if (!finite) calibration.fail("slave_base_survey_m", "must be 3 finite numbers within 1000 m");
    if (std::hypot(b[0], b[1], b[2]) < 0.05) {
      calibration.fail("slave_base_survey_m", "must be at least 0.05 m from the master");
    }
    c.slave_base_survey_m = std::array<double, 3>{b[0], b[1], b[2]};
  }
  if (calibration.has("master_height_above_ground_m")) {
    c.master_height_above_ground_m =
        calibration.number("master_height_above_ground_m", 0.0, 10000.0);
  }
  calibration.finish();

  c.master = read_gimbal(root.table("master"));
  c.slave = read_gimbal(root.table("slave"));
  if (c.master.zoom) {
    throw ConfigError(file + ": master.zoom: only the slave has a zoom axis");
  }

  // The controller's limits are the slave's axes' soft limits; one source of truth.
  TomlReader control = root.table("control");
  c.service.control_rate_hz = control.number("rate_hz", 1.0, 2000.0, 100.0);
  c.pointing.command_latency_s = control.number("command_latency_s", 0.0, 0.5, 0.02);
  c.pointing.max_prediction_s = control.number("max_prediction_s", 0.0, 5.0, 0.5);
  c.pointing.feedback_gain_per_s = control.number("feedback_gain_per_s", 0.0, 100.0, 2.0);
  c.pointing.feedback_max_rad = control.degrees("feedback_max_deg", 0.0, 10.0, 1.0);
  c.pointing.feedback_min_confidence = control.number("feedback_min_confidence", 0.0, 1.0, 0.5);
  c.pointing.feedback_max_age_s = control.number("feedback_max_age_s", 0.0, 5.0, 0.2);
  c.pointing.dead_band_rad = control.degrees("dead_band_deg", 0.0, 5.0, 0.0);
  control.finish();
  auto axis_limits = [](const AxisConfig& a, bool wraps) {
    control::AxisLimiterOptions o;
    o.min_position_rad = a.min_rad;
    o.max_position_rad = a.max_rad;
    o.max_velocity_rad_s = a.max_velocity_rad_s;
    o.max_acceleration_rad_s2 = a.max_acceleration_rad_s2;
    o.wraps = wraps;
    return o;
  };
  // Pan wraps only when its soft limits allow a full turn.
  constexpr double kFullTurn = 2.0 * 3.14159265358979323846;
  c.pointing.pan = axis_limits(c.slave.pan, c.slave.pan.max_rad - c.slave.pan.min_rad >= kFullTurn);
  c.pointing.tilt = axis_limits(c.slave.tilt, false);
  c.pointing.check("control");

  if (auto tracking = root.optional_table("tracking")) {
    c.tracking.stationary_hold_s = tracking->number("stationary_hold_s", 0.0, 3600.0, 60.0);
    tracking->finish();
  }

  if (auto zoom = root.optional_table("zoom")) {
    ZoomConfig zc;
    control::ZoomPolicyOptions& z = zc.policy;
    z.target_size_fraction = zoom->number("target_size_fraction", 0.01, 1.0, 0.25);
    z.image_width_px = c.slave.camera.width;
    z.min_focal_px = zoom->number("min_focal_px", 1.0, 1e6);
    z.max_focal_px = zoom->number("max_focal_px", 1.0, 1e6);
    z.uncertainty_sigmas = zoom->number("uncertainty_sigmas", 0.0, 10.0, 3.0);
    z.max_focal_change_per_s = zoom->number("max_focal_change_per_s", 0.01, 10.0, 0.5);
    zc.command_rate_hz = zoom->number("command_rate_hz", 0.5, 100.0, 10.0);
    if (zc.command_rate_hz > c.service.control_rate_hz) {
      zoom->fail("command_rate_hz", "must not exceed control.rate_hz");
    }
    try {
      z.check("zoom");
    } catch (const std::invalid_argument& e) {
      throw ConfigError(file + ": " + e.what());
    }
    zoom->finish();
    c.zoom = zc;
    if (c.slave.zoom && c.slave_zoom_lens_file.empty()) {
      throw ConfigError(file +
                        ": calibration.slave_zoom_lens: required when [zoom] and "
                        "slave.zoom are configured (the zoom lens model maps focal length "
                        "to zoom position; ptztrack-calib zoom writes zoom_lens.json)");
    }
  }

  TomlReader outputs = root.table("outputs");
  c.outputs.client = read_server(outputs.table("client"), 2948);
  c.outputs.metrics = read_server(outputs.table("metrics"), 9948);
  c.outputs.token_file = resolve(outputs.string("token_file", ""), file);
  c.outputs.cot_address = outputs.string("cot_address", "");
  if (!c.outputs.cot_address.empty() && !valid_cot_address(c.outputs.cot_address)) {
    outputs.fail("cot_address", "'" + c.outputs.cot_address +
                                    "' is not IPV4:PORT (a dotted-quad address, port 1..65535)");
  }
  outputs.finish();

  if (auto service = root.optional_table("service")) {
    c.service.park_pan_rad = service->degrees("park_pan_deg", -540.0, 540.0, 0.0);
    c.service.park_tilt_rad = service->degrees("park_tilt_deg", -90.0, 90.0, 0.0);
    c.service.park_timeout_s = service->number("park_timeout_s", 0.1, 600.0, 10.0);
    c.service.max_drive_recoveries_per_hour =
        static_cast<int>(service->integer("max_drive_recoveries_per_hour", 0, 60, 4));
    service->finish();
  }
  if (c.service.park_tilt_rad < c.slave.tilt.min_rad ||
      c.service.park_tilt_rad > c.slave.tilt.max_rad ||
      c.service.park_pan_rad < c.slave.pan.min_rad ||
      c.service.park_pan_rad > c.slave.pan.max_rad) {
    throw ConfigError(file +
                      ": service.park_pan_deg/park_tilt_deg: park position outside the "
                      "slave's soft limits");
  }
  root.finish();
  return c;
}

}  // namespace ptz::daemon
