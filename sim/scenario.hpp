// A simulator scenario: the rig, its cameras and drives, the world, the targets, scheduled faults.
// Loaded from TOML (schema and every key: docs/scenario.md). Values are SI inside (m, rad, s);
// keys whose name ends in _deg are degrees in the file and converted on load.
//
// Loading is strict: an unknown key, a wrong type, a value out of range, a missing required key or an
// unreadable / unparsable file throws ScenarioError naming the key path (`cameras.master.lens.zoom`,
// `targets[1].waypoints[0].t_s`) and the reason. Nothing is validated later, mid-run.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/gimbal.hpp"
#include "drivers/camera.hpp"

namespace ptz::sim {

class ScenarioError : public std::runtime_error {
 public:
  ScenarioError(std::string source, std::string key_path, std::string reason);
  const std::string& source() const { return source_; }      // file name (or "<string>")
  const std::string& key_path() const { return key_path_; }  // empty for file-level errors
  const std::string& reason() const { return reason_; }

 private:
  std::string source_, key_path_, reason_;
};

struct RigSite {
  double latitude_deg = 0.0;   // WGS84 of the ENU origin (kept in degrees: geodesy edge)
  double longitude_deg = 0.0;
  double height_m = 0.0;       // above the ellipsoid
  double heading_rad = 0.0;    // rig's forward axis, clockwise from north (informational)
};

enum class GimbalRole { kMaster, kSlave };
const char* to_string(GimbalRole role);

struct GimbalSpec {
  GimbalRole role = GimbalRole::kMaster;
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();  // pan/tilt axis intersection in ENU
  double base_yaw_rad = 0.0;  // mount rotation about up (clockwise from north) of the base frame
  core::GimbalOffsets offsets;  // the true kinematic offsets (the estimators must find them)
  double initial_pan_rad = 0.0, initial_tilt_rad = 0.0;  // encoder angles at start
};

enum class LensModelKind { kBrownConrady, kKannalaBrandt };

// One row of a zoom table; a fixed lens has one row. Between rows everything is interpolated
// linearly in `zoom`.
struct ZoomRow {
  double zoom = 0.0;              // zoom axis position (dimensionless, the zoom drive's unit)
  double focal_length_px = 1000;  // fx = fy
  double cx_offset_px = 0.0;      // principal-point drift at this zoom, added to principal_point
  double cy_offset_px = 0.0;
  std::array<double, 5> distortion{};  // Brown-Conrady k1 k2 p1 p2 k3, or Kannala-Brandt k1..k4 (+0)
};

struct LensSpec {
  LensModelKind model = LensModelKind::kBrownConrady;
  double cx_px = 0.0, cy_px = 0.0;  // principal point at zoom rows' zero offset
  std::vector<ZoomRow> zoom_table;   // sorted by zoom, at least one row
  // Zoom position at start; the whole run without a zoom drive (a `[drives.X]` with joint "zoom"
  // on this camera's gimbal), else the drive's initial position.
  double zoom = 0.0;
  // The row interpolated at `zoom` (clamped to the table).
  ZoomRow at(double zoom_position) const;
};

struct NoiseSpec {
  double electrons_per_dn = 20.0;  // conversion gain: shot noise sigma = sqrt(signal_e)
  double read_noise_e = 8.0;       // sigma of the read noise, electrons
  int adc_bits = 8;                // quantisation before scaling to 8-bit output (1..8)
  bool shot = true;                // include photon shot noise
};

struct CameraSpec {
  std::string name;  // "master" or "slave" (also the gimbal it sits on)
  GimbalRole gimbal = GimbalRole::kMaster;
  int width = 1280, height = 800;
  drivers::PixelFormat pixel_format = drivers::PixelFormat::kMono8;
  double frame_rate_hz = 30.0;
  double exposure_s = 0.005;
  LensSpec lens;
  NoiseSpec noise;
  bool motion_blur = true;
  std::string address;        // loopback address the fake GigE Vision camera listens on
  std::string serial;         // GigE Vision serial number (device id)
  double brightness_gain = 1.0;  // scene radiance multiplier (exposure/aperture stand-in)
};

enum class DriveProtocol { kCanopen, kModbus };
const char* to_string(DriveProtocol protocol);
// kZoom: the slave lens's zoom motor; its position is the zoom table's `zoom` (dimensionless).
enum class Joint { kPan, kTilt, kZoom };
const char* to_string(Joint joint);

struct DriveSpec {
  std::string name;  // e.g. "master_pan"
  GimbalRole gimbal = GimbalRole::kMaster;
  Joint joint = Joint::kPan;
  DriveProtocol protocol = DriveProtocol::kCanopen;
  int node_id = 0;             // CANopen node id 1..127
  int unit_id = 0;             // Modbus unit id 1..247
  std::string modbus_profile;  // register-map profile name (sim/modbus)
  std::string modbus_transport = "tcp";  // "tcp" or "rtu"
  int modbus_port = 0;         // TCP port for transport "tcp"
  // Travel and limits: rad for pan/tilt; for a zoom drive in zoom units (the zoom table's `zoom`:
  // min_rad..max_rad are the zoom range, velocity in zoom units per second, and so on).
  double min_rad = -1e9, max_rad = 1e9;
  double max_velocity_rad_s = 1.0;
  double max_acceleration_rad_s2 = 2.0;
  int encoder_bits = 20;             // counts per revolution = 2^bits
  double repeatability_rad = 0.0;    // sigma of the settle error after each move
  double following_error_window_rad = 0.05;
};

struct DistractorSpec {
  int bushes = 0;                   // swaying bushes scattered near the targets
  double sway_amplitude_m = 0.3;
  double sway_period_s = 2.5;
  double illumination_amplitude = 0.0;  // relative global brightness swing (0..0.9)
  double illumination_period_s = 20.0;
  bool cloud_shadows = false;
  double cloud_shadow_depth = 0.4;  // fraction of light removed under a cloud (0..1)
  double cloud_scale_m = 150.0;     // size of cloud shadows on the ground
  Eigen::Vector2d cloud_velocity_m_s = Eigen::Vector2d(5.0, 2.0);  // east, north
};

struct WorldSpec {
  double ground_height_m = 0.0;  // ENU z of the ground plane
  int buildings = 24;
  int trees = 60;
  bool road = true;
  double road_distance_m = 150.0;  // the road runs east-west at this northing
  double road_width_m = 8.0;
  double backdrop_min_range_m = 250.0;  // buildings and trees placed between these ranges
  double backdrop_max_range_m = 900.0;
  double panorama_px_per_deg = 24.0;
  double panorama_min_elevation_rad = -0.35;  // rows of the pre-rendered panorama
  double panorama_max_elevation_rad = 0.35;
  double sun_azimuth_rad = 2.6, sun_elevation_rad = 0.7;
  double sky_brightness = 0.75;    // 0..1 of full scale
  double ground_brightness = 0.4;
  double texture_contrast = 0.25;  // relative amplitude of the procedural textures
  // Spectrum of the grass/field texture (fractal noise): the longest wavelength, the number of
  // octaves (each half the wavelength of the one before) and the amplitude ratio between
  // successive octaves. The defaults are a lawn seen from afar (dominated by its 16 m
  // undulation); a calibration site's gravel or rough grass has more high-frequency content
  // (a larger gain, a shorter wavelength). The rms amplitude is kept that of the defaults.
  double ground_texture_wavelength_m = 16.0;
  int ground_texture_octaves = 6;
  double ground_texture_gain = 0.5;
  DistractorSpec distractors;
};

enum class TargetKind { kGround, kAerial };

struct Waypoint {
  double t_s = 0.0;
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();  // ENU centre (ground: z filled in)
};

struct TargetSpec {
  std::string name;
  TargetKind kind = TargetKind::kGround;
  Eigen::Vector3d size_m = Eigen::Vector3d(4.5, 1.8, 1.5);  // length, width, height
  double brightness = 0.2;  // albedo 0..1 (contrast against the backdrop behind it)
  // Colour (chromaticity): rescaled so that its luma equals `brightness`. Grey by default.
  std::array<double, 3> colour_rgb{1.0, 1.0, 1.0};
  std::vector<Waypoint> waypoints;  // sorted by time; a constant-velocity target has two
  bool loop = false;  // repeat the waypoint path after the last one
  // Centre position at time t (clamped to the first/last waypoint unless loop).
  Eigen::Vector3d position_at(double t_s) const;
  Eigen::Vector3d velocity_at(double t_s) const;
};

enum class FaultKind {
  kCameraLost,     // camera stops answering (no GVCP, no stream) for duration_s
  kPacketDrop,     // stream packets dropped with `probability` for duration_s
  kDriveFault,     // drive goes to Fault (error code `code`)
  kEmergency,      // EMCY / alarm, drive goes to Fault
  kHeartbeatLoss,  // CANopen slave stops producing heartbeats for duration_s
  kModbusTimeout,  // Modbus drive stops answering for duration_s
  kDriveReboot,  // CANopen drive powered off for duration_s, then boots (defaults, pre-operational)
};
const char* to_string(FaultKind kind);

struct FaultSpec {
  double at_s = 0.0;
  FaultKind kind = FaultKind::kCameraLost;
  std::string device;  // camera or drive name
  double duration_s = 0.0;
  double probability = 1.0;
  std::uint32_t code = 0;  // error code for drive faults (0: a generic one)
};

struct Scenario {
  std::string source;  // file name it was loaded from
  std::uint64_t seed = 1;
  double duration_s = 60.0;
  RigSite site;
  GimbalSpec master, slave;
  std::vector<CameraSpec> cameras;
  std::vector<DriveSpec> drives;
  WorldSpec world;
  std::vector<TargetSpec> targets;
  std::vector<FaultSpec> faults;

  const GimbalSpec& gimbal(GimbalRole role) const {
    return role == GimbalRole::kMaster ? master : slave;
  }
  const CameraSpec* camera(const std::string& name) const;
  const DriveSpec* drive(const std::string& name) const;
  // The drive of a gimbal joint, or nullptr (the joint then stays at its initial angle).
  const DriveSpec* drive_for(GimbalRole gimbal, Joint joint) const;
};

// Throws ScenarioError.
Scenario load_scenario(const std::string& path);
Scenario parse_scenario(const std::string& toml_text, const std::string& source_name = "<string>");

}  // namespace ptz::sim
