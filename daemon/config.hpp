// ptztrackd's configuration (docs/configuration.md): TOML, read strictly at start-up. Every section
// maps to a struct; any unknown key, wrong type, out-of-range value or missing file stops the
// daemon with "FILE: key.path: reason" (ConfigError). Angles are in degrees in the file, radians
// here.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>

#include "control/pointing_controller.hpp"
#include "control/zoom_policy.hpp"
#include "daemon/tcp_server.hpp"
#include "daemon/toml_reader.hpp"

namespace ptz::daemon {

struct SiteConfig {
  double latitude_rad = 0.0, longitude_rad = 0.0;  // surveyed reference point (WGS84)
  double height_m = 0.0;                           // above the ellipsoid
};

struct CameraConfig {
  std::string backend;       // "aravis" (GigE Vision) or "inprocess" (simulator, virtual clock)
  std::string device;        // Aravis device id or serial
  std::string pixel_format;  // "Mono8" or "BayerRG8"
  int width = 0, height = 0;
  double fps = 30.0;
  double exposure_us = 5000.0;
  double gain_db = 0.0;
  int packet_size = 0;  // 0: negotiate
};

struct AxisConfig {
  std::string protocol;  // "canopen" or "modbus"
  // canopen
  int node_id = 0;
  std::string can_interface;  // "can0" (SocketCAN) or "udp:HOST:PORT" (frame transport)
  // modbus
  std::string modbus_address;  // "tcp:HOST:PORT" or "rtu:/dev/ttyX:BAUD"
  int unit_id = 1;
  std::string profile;  // register map profile name
  int encoder_bits = 20;
  // Zoom axes (slave.zoom) are in encoder counts: limits in counts, velocity in counts/s.
  bool counts = false;
  double min_rad = 0.0, max_rad = 0.0;  // soft limits
  double max_velocity_rad_s = 0.0, max_acceleration_rad_s2 = 0.0;
};

struct GimbalConfig {
  CameraConfig camera;
  AxisConfig pan, tilt;
  std::optional<AxisConfig> zoom;
};

struct OutputsConfig {
  TcpServerOptions client;   // line-delimited JSON protocol
  std::string token_file;    // command token; "" disables commands
  TcpServerOptions metrics;  // Prometheus /metrics
  std::string cot_address;   // Cursor-on-Target UDP "HOST:PORT"; "" disables
};

struct ServiceConfig {
  double control_rate_hz = 100.0;
  double park_pan_rad = 0.0, park_tilt_rad = 0.0;
  double park_timeout_s = 10.0;  // SIGTERM: park within this time, then stop anyway
  // Drives stopped by a communication fault (a missed master heartbeat) that the daemon resets
  // itself per hour; beyond that the rig stays stopped for the operator
  // (daemon/drive_recovery.hpp).
  int max_drive_recoveries_per_hour = 4;
};

// The tracker's site choices (`[tracking]`; the rest of tracking::TrackerOptions stays at its
// defaults).
struct TrackingConfig {
  // A followed target that has stood still this long is learnt into the background like any
  // parked object (tracking::TrackerOptions::stationary_hold_s); 0: never held.
  double stationary_hold_s = 60.0;
};

// The zoom loop (docs/daemon.md#zoom): runs when both `[zoom]` and `slave.zoom` are configured.
struct ZoomConfig {
  control::ZoomPolicyOptions policy;
  double command_rate_hz = 10.0;  // zoom set-points per second (the policy steps at this rate)
};

struct Config {
  std::string file;
  SiteConfig site;
  std::string calibration_file;       // pointing calibration (ptztrack-calib fit); must exist
  std::string slave_intrinsics_file;  // slave camera at its working zoom, OpenCV YAML; must exist
                                      // (both: for the daemon; see ConfigUse)
  // The slave's zoom lens model (`ptztrack-calib zoom` zoom_lens.json, zoom in the zoom axis's
  // encoder counts); required when the zoom loop runs, else "".
  std::string slave_zoom_lens_file;
  // Survey of the slave gimbal centre in the master base frame (m) and the master's height above
  // the ground (m), for `ptztrack-calib pairs/check --config`; optional, the daemon does not use
  // them (its calibration file holds the fitted rig).
  std::optional<std::array<double, 3>> slave_base_survey_m;
  std::optional<double> master_height_above_ground_m;
  GimbalConfig master, slave;
  control::PointingOptions pointing;
  TrackingConfig tracking;
  std::optional<ZoomConfig> zoom;
  // True when the zoom loop runs: `[zoom]` and `slave.zoom` both given.
  bool zoom_loop() const { return zoom.has_value() && slave.zoom.has_value(); }
  OutputsConfig outputs;
  ServiceConfig service;
};

// What the configuration is loaded for. The daemon needs its calibration files to exist; a
// calibration session (ptztrack-calib pairs / check --config) drives the same hardware before
// there is a calibration: calibration.file may then be absent or not yet written, and the slave
// intrinsics are checked by the session when it reads them (it may take --slave-intrinsics).
enum class ConfigUse { kDaemon, kCalibrationSession };

// Reads and validates; relative paths are resolved against the config file's folder.
Config load_config(const std::string& file, ConfigUse use = ConfigUse::kDaemon);

}  // namespace ptz::daemon
