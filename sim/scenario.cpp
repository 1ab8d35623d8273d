#include "sim/scenario.hpp"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <toml++/toml.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <set>
#include <sstream>

#include "core/angles.hpp"

namespace ptz::sim {
namespace {

using core::deg_to_rad;
constexpr double kInf = std::numeric_limits<double>::infinity();

// Closed range [lo, hi]; `open_lo` excludes lo (for "must be > 0").
struct Range {
  double lo = -kInf, hi = kInf;
  bool open_lo = false;
};
constexpr Range kPositive{0.0, kInf, true};
constexpr Range kNonNegative{0.0, kInf, false};
constexpr Range kUnit{0.0, 1.0, false};
constexpr Range kAngleDeg{-360.0, 360.0, false};
constexpr Range kSmallAngleDeg{-10.0, 10.0, false};  // kinematic offsets are small by nature
constexpr Range kLatitudeDeg{-90.0, 90.0, false};
constexpr Range kLongitudeDeg{-180.0, 180.0, false};

std::string fmt(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

std::string range_text(const Range& r) {
  if (r.hi == kInf) return r.open_lo ? "> " + fmt(r.lo) : ">= " + fmt(r.lo);
  return std::string(r.open_lo ? "in (" : "in [") + fmt(r.lo) + ", " + fmt(r.hi) + "]";
}

const char* type_name(const toml::node& n) {
  switch (n.type()) {
    case toml::node_type::table: return "a table";
    case toml::node_type::array: return "an array";
    case toml::node_type::string: return "a string";
    case toml::node_type::integer: return "an integer";
    case toml::node_type::floating_point: return "a float";
    case toml::node_type::boolean: return "a boolean";
    case toml::node_type::date: return "a date";
    case toml::node_type::time: return "a time";
    case toml::node_type::date_time: return "a date-time";
    default: return "nothing";
  }
}

// Reads one TOML table, remembering which keys were consumed so that done() can reject the rest.
class Reader {
 public:
  Reader(const toml::table& table, std::string path, const std::string* source)
      : table_(&table), path_(std::move(path)), source_(source) {}

  std::string key_path(std::string_view key) const {
    return path_.empty() ? std::string(key) : path_ + "." + std::string(key);
  }
  [[noreturn]] void fail(std::string_view key, const std::string& reason) const {
    throw ScenarioError(*source_, key.empty() ? path_ : key_path(key), reason);
  }

  bool has(std::string_view key) const { return table_->contains(key); }

  const toml::node* get(std::string_view key, bool required) {
    used_.insert(std::string(key));
    const toml::node* n = table_->get(key);
    if (n == nullptr && required) fail(key, "missing required key");
    return n;
  }

  double number(std::string_view key, std::optional<double> def, const Range& range) {
    const toml::node* n = get(key, !def.has_value());
    if (n == nullptr) return *def;
    return to_number(*n, key_path(key), range);
  }
  double number(std::string_view key, const Range& range) { return number(key, std::nullopt, range); }

  double to_number(const toml::node& n, const std::string& where, const Range& range) const {
    double v = 0.0;
    if (auto i = n.as_integer()) {
      v = static_cast<double>(i->get());
    } else if (auto f = n.as_floating_point()) {
      v = f->get();
    } else {
      throw ScenarioError(*source_, where, std::string("expected a number, got ") + type_name(n));
    }
    if (!std::isfinite(v)) throw ScenarioError(*source_, where, "must be finite");
    const bool below = range.open_lo ? v <= range.lo : v < range.lo;
    if (below || v > range.hi) {
      throw ScenarioError(*source_, where, "out of range: must be " + range_text(range) + ", got " +
                                               fmt(v));
    }
    return v;
  }

  double angle_deg(std::string_view key, std::optional<double> def, const Range& range) {
    return deg_to_rad(number(key, def, range));
  }

  std::int64_t integer(std::string_view key, std::optional<std::int64_t> def, std::int64_t lo,
                       std::int64_t hi) {
    const toml::node* n = get(key, !def.has_value());
    if (n == nullptr) return *def;
    auto i = n->as_integer();
    if (!i) fail(key, std::string("expected an integer, got ") + type_name(*n));
    const std::int64_t v = i->get();
    if (v < lo || v > hi) {
      fail(key, "out of range: must be in [" + std::to_string(lo) + ", " + std::to_string(hi) +
                    "], got " + std::to_string(v));
    }
    return v;
  }

  bool boolean(std::string_view key, bool def) {
    const toml::node* n = get(key, false);
    if (n == nullptr) return def;
    auto b = n->as_boolean();
    if (!b) fail(key, std::string("expected a boolean, got ") + type_name(*n));
    return b->get();
  }

  std::string string(std::string_view key, std::optional<std::string> def) {
    const toml::node* n = get(key, !def.has_value());
    if (n == nullptr) return *def;
    auto s = n->as_string();
    if (!s) fail(key, std::string("expected a string, got ") + type_name(*n));
    return s->get();
  }

  // A string that must be one of `allowed`; returns its index.
  size_t choice(std::string_view key, std::optional<std::string> def,
                const std::vector<std::string>& allowed) {
    const std::string v = string(key, def);
    for (size_t i = 0; i < allowed.size(); ++i) {
      if (allowed[i] == v) return i;
    }
    std::string list;
    for (const auto& a : allowed) list += (list.empty() ? "\"" : ", \"") + a + "\"";
    fail(key, "\"" + v + "\" is not one of " + list);
  }

  // Array of numbers with a length in [min_len, max_len].
  std::vector<double> numbers(std::string_view key, size_t min_len, size_t max_len,
                              const Range& range) {
    const toml::node* n = get(key, true);
    return to_numbers(*n, key_path(key), min_len, max_len, range);
  }
  std::vector<double> to_numbers(const toml::node& n, const std::string& where, size_t min_len,
                                 size_t max_len, const Range& range) const {
    auto a = n.as_array();
    if (!a) {
      throw ScenarioError(*source_, where, std::string("expected an array of numbers, got ") +
                                               type_name(n));
    }
    if (a->size() < min_len || a->size() > max_len) {
      const std::string want = min_len == max_len
                                   ? std::to_string(min_len)
                                   : std::to_string(min_len) + " to " + std::to_string(max_len);
      throw ScenarioError(*source_, where, "expected " + want + " numbers, got " +
                                               std::to_string(a->size()));
    }
    std::vector<double> out;
    for (size_t i = 0; i < a->size(); ++i) {
      out.push_back(to_number(*a->get(i), where + "[" + std::to_string(i) + "]", range));
    }
    return out;
  }
  Eigen::Vector3d vector3(std::string_view key, std::optional<Eigen::Vector3d> def,
                          const Range& range = {}) {
    if (def && !has(key)) {
      get(key, false);
      return *def;
    }
    const auto v = numbers(key, 3, 3, range);
    return {v[0], v[1], v[2]};
  }

  std::optional<Reader> table(std::string_view key, bool required) {
    const toml::node* n = get(key, required);
    if (n == nullptr) return std::nullopt;
    auto t = n->as_table();
    if (!t) fail(key, std::string("expected a table, got ") + type_name(*n));
    return Reader(*t, key_path(key), source_);
  }

  // Array of tables ([[key]] or key = [{...}]); empty when absent and not required.
  std::vector<Reader> tables(std::string_view key, bool required) {
    const toml::node* n = get(key, required);
    std::vector<Reader> out;
    if (n == nullptr) return out;
    auto a = n->as_array();
    if (!a) fail(key, std::string("expected an array of tables, got ") + type_name(*n));
    for (size_t i = 0; i < a->size(); ++i) {
      const std::string where = key_path(key) + "[" + std::to_string(i) + "]";
      auto t = a->get(i)->as_table();
      if (!t) {
        throw ScenarioError(*source_, where,
                            std::string("expected a table, got ") + type_name(*a->get(i)));
      }
      out.emplace_back(*t, where, source_);
    }
    if (required && out.empty()) fail(key, "must not be empty");
    return out;
  }

  // Sub-tables of a table keyed by name (e.g. [cameras.master]), in file order.
  std::vector<std::pair<std::string, Reader>> named_tables() {
    std::vector<std::pair<std::string, Reader>> out;
    for (auto&& [k, v] : *table_) {
      const std::string name(k.str());
      used_.insert(name);
      auto t = v.as_table();
      if (!t) fail(name, std::string("expected a table, got ") + type_name(v));
      out.emplace_back(name, Reader(*t, key_path(name), source_));
    }
    return out;
  }

  // Rejects any key not consumed; call after reading every known key.
  void done() const {
    for (auto&& [k, v] : *table_) {
      if (!used_.count(std::string(k.str()))) fail(k.str(), "unknown key");
    }
  }

  const std::string& path() const { return path_; }

 private:
  const toml::table* table_;
  std::string path_;
  const std::string* source_;
  std::set<std::string> used_;
};

GimbalSpec read_gimbal(Reader r, GimbalRole role) {
  GimbalSpec g;
  g.role = role;
  g.position_m = r.vector3("position_m", std::nullopt, {-1e5, 1e5});
  g.base_yaw_rad = r.angle_deg("base_yaw_deg", 0.0, kAngleDeg);
  auto& o = g.offsets;
  o.pan_zero_rad = r.angle_deg("pan_zero_deg", 0.0, kAngleDeg);
  o.tilt_zero_rad = r.angle_deg("tilt_zero_deg", 0.0, kAngleDeg);
  o.pan_axis_tilt_x_rad = r.angle_deg("pan_axis_tilt_x_deg", 0.0, kSmallAngleDeg);
  o.pan_axis_tilt_y_rad = r.angle_deg("pan_axis_tilt_y_deg", 0.0, kSmallAngleDeg);
  o.tilt_axis_skew_rad = r.angle_deg("tilt_axis_skew_deg", 0.0, kSmallAngleDeg);
  o.camera_offset_m = r.vector3("camera_offset_m", Eigen::Vector3d::Zero(), {-1.0, 1.0});
  o.camera_roll_rad = r.angle_deg("camera_roll_deg", 0.0, kSmallAngleDeg);
  o.camera_pitch_rad = r.angle_deg("camera_pitch_deg", 0.0, kSmallAngleDeg);
  o.camera_yaw_rad = r.angle_deg("camera_yaw_deg", 0.0, kSmallAngleDeg);
  g.initial_pan_rad = r.angle_deg("initial_pan_deg", 0.0, kAngleDeg);
  g.initial_tilt_rad = r.angle_deg("initial_tilt_deg", 0.0, {-90.0, 90.0});
  r.done();
  return g;
}

std::array<double, 5> read_distortion(Reader& r, LensModelKind model) {
  std::array<double, 5> d{};
  if (!r.has("distortion")) {
    r.get("distortion", false);
    return d;
  }
  const size_t n = model == LensModelKind::kBrownConrady ? 5 : 4;
  const auto v = r.numbers("distortion", n, n, {-10.0, 10.0});
  std::copy(v.begin(), v.end(), d.begin());
  return d;
}

LensSpec read_lens(Reader r, int width, int height) {
  LensSpec lens;
  lens.model = r.choice("model", "brown_conrady", {"brown_conrady", "kannala_brandt"}) == 0
                   ? LensModelKind::kBrownConrady
                   : LensModelKind::kKannalaBrandt;
  lens.cx_px = 0.5 * (width - 1);
  lens.cy_px = 0.5 * (height - 1);
  if (r.has("principal_point_px")) {
    const auto pp = r.numbers("principal_point_px", 2, 2, {0.0, 1e5});
    if (pp[0] > width - 1 || pp[1] > height - 1) {
      r.fail("principal_point_px", "out of range: must lie inside the image");
    }
    lens.cx_px = pp[0];
    lens.cy_px = pp[1];
  } else {
    r.get("principal_point_px", false);
  }
  const bool fixed = r.has("focal_length_px");
  const bool table = r.has("zoom_table");
  if (fixed && table) r.fail("zoom_table", "give either focal_length_px or zoom_table, not both");
  if (!fixed && !table) r.fail("", "missing required key: focal_length_px or zoom_table");
  constexpr Range kFocal{1.0, 1e6, false};
  if (fixed) {
    ZoomRow row;
    row.focal_length_px = r.number("focal_length_px", kFocal);
    row.distortion = read_distortion(r, lens.model);
    lens.zoom_table.push_back(row);
    lens.zoom = r.number("zoom", 0.0, {0.0, 0.0});
  } else {
    if (r.has("distortion")) r.fail("distortion", "with a zoom_table, give distortion per row");
    r.get("distortion", false);
    auto rows = r.tables("zoom_table", true);
    for (auto& t : rows) {
      ZoomRow row;
      row.zoom = t.number("zoom", {0.0, 1e6});
      if (!lens.zoom_table.empty() && row.zoom <= lens.zoom_table.back().zoom) {
        t.fail("zoom", "zoom_table rows must have strictly increasing zoom");
      }
      row.focal_length_px = t.number("focal_length_px", kFocal);
      if (t.has("principal_point_offset_px")) {
        const auto off = t.numbers("principal_point_offset_px", 2, 2, {-1e4, 1e4});
        row.cx_offset_px = off[0];
        row.cy_offset_px = off[1];
      } else {
        t.get("principal_point_offset_px", false);
      }
      row.distortion = read_distortion(t, lens.model);
      t.done();
      lens.zoom_table.push_back(row);
    }
    lens.zoom = r.number("zoom", lens.zoom_table.front().zoom,
                         {lens.zoom_table.front().zoom, lens.zoom_table.back().zoom});
  }
  r.done();
  return lens;
}

NoiseSpec read_noise(std::optional<Reader> r) {
  NoiseSpec n;
  if (!r) return n;
  n.electrons_per_dn = r->number("electrons_per_dn", n.electrons_per_dn, {0.01, 1e4, false});
  n.read_noise_e = r->number("read_noise_e", n.read_noise_e, {0.0, 1e4, false});
  n.adc_bits = static_cast<int>(r->integer("adc_bits", n.adc_bits, 1, 8));
  n.shot = r->boolean("shot", n.shot);
  r->done();
  return n;
}

CameraSpec read_camera(const std::string& name, Reader r, int index) {
  CameraSpec c;
  c.name = name;
  if (name == "master") {
    c.gimbal = GimbalRole::kMaster;
  } else if (name == "slave") {
    c.gimbal = GimbalRole::kSlave;
  } else {
    r.fail("", "unknown camera \"" + name + "\": cameras are \"master\" and \"slave\"");
  }
  constexpr std::int64_t kMaxSide = 2048;  // ArvFakeCamera sensor size
  constexpr std::int64_t kMinSide = 16;
  c.width = static_cast<int>(r.integer("width", std::nullopt, kMinSide, kMaxSide));
  c.height = static_cast<int>(r.integer("height", std::nullopt, kMinSide, kMaxSide));
  if (c.width % 2 != 0 || c.height % 2 != 0) {
    r.fail(c.width % 2 ? "width" : "height", "must be even (Bayer mosaic)");
  }
  c.pixel_format = r.choice("pixel_format", "Mono8", {"Mono8", "BayerRG8"}) == 0
                       ? drivers::PixelFormat::kMono8
                       : drivers::PixelFormat::kBayerRG8;
  c.frame_rate_hz = r.number("frame_rate_hz", 30.0, {0.1, 200.0, false});
  c.exposure_s = r.number("exposure_s", 0.005, {1e-6, 1.0, false});
  if (c.exposure_s > 1.0 / c.frame_rate_hz) {
    r.fail("exposure_s", "longer than the frame period 1/frame_rate_hz");
  }
  c.motion_blur = r.boolean("motion_blur", true);
  c.brightness_gain = r.number("brightness_gain", 1.0, {0.05, 20.0, false});
  c.address = r.string("address", "127.0.0." + std::to_string(2 + index));
  if (in_addr a{}; ::inet_pton(AF_INET, c.address.c_str(), &a) != 1) {
    r.fail("address", "'" + c.address + "' is not a dotted-quad IPv4 address");
  }
  c.serial = r.string("serial", "PTZSIM-" + name);
  if (c.serial.empty() || c.serial.size() > 15) r.fail("serial", "must be 1 to 15 characters");
  c.lens = read_lens(*r.table("lens", true), c.width, c.height);
  c.noise = read_noise(r.table("noise", false));
  r.done();
  return c;
}

DriveSpec read_drive(const std::string& name, Reader r) {
  DriveSpec d;
  d.name = name;
  d.gimbal = r.choice("gimbal", std::nullopt, {"master", "slave"}) == 0 ? GimbalRole::kMaster
                                                                         : GimbalRole::kSlave;
  d.joint = static_cast<Joint>(r.choice("joint", std::nullopt, {"pan", "tilt", "zoom"}));
  d.protocol = r.choice("protocol", std::nullopt, {"canopen", "modbus"}) == 0
                   ? DriveProtocol::kCanopen
                   : DriveProtocol::kModbus;
  if (d.protocol == DriveProtocol::kCanopen) {
    d.node_id = static_cast<int>(r.integer("node_id", std::nullopt, 1, 127));
  } else {
    d.unit_id = static_cast<int>(r.integer("unit_id", std::nullopt, 1, 247));
    d.modbus_profile = r.string("profile", "generic");
    d.modbus_transport = r.choice("transport", "tcp", {"tcp", "rtu"}) == 0 ? "tcp" : "rtu";
    constexpr std::int64_t kDefaultModbusPort = 1502;  // unprivileged stand-in for 502
    d.modbus_port = static_cast<int>(r.integer("port", kDefaultModbusPort, 1, 65535));
  }
  if (d.joint == Joint::kZoom) {
    // The zoom motor: travel and rates in zoom-table units (range checked against the lens later).
    if (d.gimbal != GimbalRole::kSlave) r.fail("gimbal", "a zoom drive belongs to the slave");
    constexpr Range kZoomTravel{0.0, 1e6, false};
    d.min_rad = r.number("min", kZoomTravel);
    d.max_rad = r.number("max", kZoomTravel);
    if (d.max_rad <= d.min_rad) r.fail("max", "must be greater than min");
    d.max_velocity_rad_s = r.number("max_velocity_per_s", std::nullopt, {0.0, 1e6, true});
    d.max_acceleration_rad_s2 = r.number("max_acceleration_per_s2", std::nullopt, {0.0, 1e7, true});
    d.encoder_bits = static_cast<int>(r.integer("encoder_bits", 20, 8, 32));
    d.repeatability_rad = r.number("repeatability", 0.0, {0.0, 1.0, false});
    d.following_error_window_rad = r.number("following_error_window", 0.05, {0.0, 1e6, true});
    r.done();
    return d;
  }
  const double lim = d.joint == Joint::kPan ? 360.0 : 90.0;
  d.min_rad = r.angle_deg("min_deg", -lim, {-lim, lim});
  d.max_rad = r.angle_deg("max_deg", lim, {-lim, lim});
  if (d.max_rad <= d.min_rad) r.fail("max_deg", "must be greater than min_deg");
  d.max_velocity_rad_s = r.angle_deg("max_velocity_deg_s", std::nullopt, {0.0, 3600.0, true});
  d.max_acceleration_rad_s2 =
      r.angle_deg("max_acceleration_deg_s2", std::nullopt, {0.0, 1e5, true});
  d.encoder_bits = static_cast<int>(r.integer("encoder_bits", 20, 8, 32));
  d.repeatability_rad = r.angle_deg("repeatability_deg", 0.0, {0.0, 5.0, false});
  d.following_error_window_rad =
      r.angle_deg("following_error_window_deg", 3.0, {0.0, 180.0, true});
  r.done();
  return d;
}

DistractorSpec read_distractors(std::optional<Reader> r) {
  DistractorSpec d;
  if (!r) return d;
  d.bushes = static_cast<int>(r->integer("bushes", 0, 0, 500));
  d.sway_amplitude_m = r->number("sway_amplitude_m", d.sway_amplitude_m, {0.0, 5.0, false});
  d.sway_period_s = r->number("sway_period_s", d.sway_period_s, {0.1, 60.0, false});
  d.illumination_amplitude = r->number("illumination_amplitude", 0.0, {0.0, 0.9, false});
  d.illumination_period_s = r->number("illumination_period_s", 20.0, {0.1, 3600.0, false});
  d.cloud_shadows = r->boolean("cloud_shadows", false);
  d.cloud_shadow_depth = r->number("cloud_shadow_depth", d.cloud_shadow_depth, kUnit);
  d.cloud_scale_m = r->number("cloud_scale_m", d.cloud_scale_m, {5.0, 1e4, false});
  if (r->has("cloud_velocity_m_s")) {
    const auto v = r->numbers("cloud_velocity_m_s", 2, 2, {-100.0, 100.0});
    d.cloud_velocity_m_s = {v[0], v[1]};
  } else {
    r->get("cloud_velocity_m_s", false);
  }
  r->done();
  return d;
}

WorldSpec read_world(std::optional<Reader> r) {
  WorldSpec w;
  if (!r) return w;
  w.ground_height_m = r->number("ground_height_m", 0.0, {-1e4, 1e4});
  w.buildings = static_cast<int>(r->integer("buildings", w.buildings, 0, 500));
  w.trees = static_cast<int>(r->integer("trees", w.trees, 0, 2000));
  w.road = r->boolean("road", true);
  w.road_distance_m = r->number("road_distance_m", w.road_distance_m, {-1e4, 1e4});
  w.road_width_m = r->number("road_width_m", w.road_width_m, {1.0, 100.0, false});
  w.backdrop_min_range_m = r->number("backdrop_min_range_m", w.backdrop_min_range_m, kPositive);
  w.backdrop_max_range_m =
      r->number("backdrop_max_range_m", w.backdrop_max_range_m, {0.0, 1e5, true});
  if (w.backdrop_max_range_m <= w.backdrop_min_range_m) {
    r->fail("backdrop_max_range_m", "must be greater than backdrop_min_range_m");
  }
  w.panorama_px_per_deg = r->number("panorama_px_per_deg", w.panorama_px_per_deg, {2.0, 40.0});
  w.panorama_min_elevation_rad = r->angle_deg("panorama_min_elevation_deg", -20.0, {-89.0, 0.0});
  w.panorama_max_elevation_rad = r->angle_deg("panorama_max_elevation_deg", 20.0, {0.0, 89.0});
  w.sun_azimuth_rad = r->angle_deg("sun_azimuth_deg", 150.0, kAngleDeg);
  w.sun_elevation_rad = r->angle_deg("sun_elevation_deg", 40.0, {0.0, 90.0});
  w.sky_brightness = r->number("sky_brightness", w.sky_brightness, kUnit);
  w.ground_brightness = r->number("ground_brightness", w.ground_brightness, kUnit);
  w.texture_contrast = r->number("texture_contrast", w.texture_contrast, kUnit);
  w.ground_texture_wavelength_m = r->number("ground_texture_wavelength_m",
                                            w.ground_texture_wavelength_m, {0.05, 1000.0, false});
  w.ground_texture_octaves = static_cast<int>(
      r->integer("ground_texture_octaves", w.ground_texture_octaves, 1, 12));
  w.ground_texture_gain =
      r->number("ground_texture_gain", w.ground_texture_gain, {0.05, 1.0, false});
  w.distractors = read_distractors(r->table("distractors", false));
  r->done();
  return w;
}

Eigen::Vector3d read_position(Reader& r, const toml::node* n, const std::string& where,
                              TargetKind kind, double ground_z, double height) {
  const bool ground = kind == TargetKind::kGround;
  const auto v = r.to_numbers(*n, where, ground ? 2 : 3, ground ? 2 : 3, {-1e5, 1e5});
  return {v[0], v[1], ground ? ground_z + 0.5 * height : v[2]};
}

TargetSpec read_target(Reader r, const WorldSpec& world, double duration_s) {
  TargetSpec t;
  t.name = r.string("name", std::nullopt);
  if (t.name.empty()) r.fail("name", "must not be empty");
  t.kind = r.choice("kind", "ground", {"ground", "aerial"}) == 0 ? TargetKind::kGround
                                                                  : TargetKind::kAerial;
  t.size_m = r.vector3("size_m", std::nullopt, {0.01, 200.0, false});
  t.brightness = r.number("brightness", t.brightness, kUnit);
  if (r.has("colour_rgb")) {
    const auto c = r.numbers("colour_rgb", 3, 3, kUnit);
    if (c[0] + c[1] + c[2] <= 0.0) r.fail("colour_rgb", "must not be black (use brightness)");
    t.colour_rgb = {c[0], c[1], c[2]};
  } else {
    r.get("colour_rgb", false);
  }
  t.loop = r.boolean("loop", false);
  const bool has_waypoints = r.has("waypoints");
  const bool has_velocity = r.has("velocity_m_s") || r.has("start_m");
  if (has_waypoints && has_velocity) {
    r.fail("waypoints", "give either waypoints or start_m + velocity_m_s, not both");
  }
  if (!has_waypoints && !has_velocity) {
    r.fail("", "missing required key: waypoints or start_m + velocity_m_s");
  }
  const double h = t.size_m.z();
  if (has_waypoints) {
    auto rows = r.tables("waypoints", true);
    if (rows.size() < 1) r.fail("waypoints", "needs at least one waypoint");
    for (auto& w : rows) {
      Waypoint p;
      p.t_s = w.number("t_s", kNonNegative);
      if (!t.waypoints.empty() && p.t_s <= t.waypoints.back().t_s) {
        w.fail("t_s", "waypoint times must be strictly increasing");
      }
      const toml::node* n = w.get("position_m", true);
      p.position_m = read_position(w, n, w.key_path("position_m"), t.kind, world.ground_height_m, h);
      w.done();
      t.waypoints.push_back(p);
    }
  } else {
    const toml::node* s = r.get("start_m", true);
    const toml::node* v = r.get("velocity_m_s", true);
    const Eigen::Vector3d start =
        read_position(r, s, r.key_path("start_m"), t.kind, world.ground_height_m, h);
    Eigen::Vector3d vel = read_position(r, v, r.key_path("velocity_m_s"), t.kind, 0.0, 0.0);
    if (vel.norm() > 1000.0) r.fail("velocity_m_s", "out of range: faster than 1000 m/s");
    t.waypoints.push_back({0.0, start});
    t.waypoints.push_back({std::max(duration_s, 1.0), start + vel * std::max(duration_s, 1.0)});
  }
  if (t.loop && t.waypoints.size() < 2) r.fail("loop", "a looping target needs two waypoints");
  r.done();
  return t;
}

FaultSpec read_fault(Reader r, const Scenario& s) {
  FaultSpec f;
  f.at_s = r.number("at_s", kNonNegative);
  const size_t k = r.choice("kind", std::nullopt,
                            {"camera_lost", "packet_drop", "drive_fault", "emergency",
                             "heartbeat_loss", "modbus_timeout", "drive_reboot"});
  f.kind = static_cast<FaultKind>(k);
  f.device = r.string("device", std::nullopt);
  const bool camera_fault = f.kind == FaultKind::kCameraLost || f.kind == FaultKind::kPacketDrop;
  if (camera_fault) {
    if (!s.camera(f.device)) r.fail("device", "no camera named \"" + f.device + "\"");
  } else {
    const DriveSpec* d = s.drive(f.device);
    if (!d) r.fail("device", "no drive named \"" + f.device + "\"");
    if (f.kind == FaultKind::kHeartbeatLoss && d->protocol != DriveProtocol::kCanopen) {
      r.fail("kind", "heartbeat_loss applies to canopen drives only");
    }
    if (f.kind == FaultKind::kDriveReboot && d->protocol != DriveProtocol::kCanopen) {
      r.fail("kind", "drive_reboot applies to canopen drives only");
    }
    if (f.kind == FaultKind::kModbusTimeout && d->protocol != DriveProtocol::kModbus) {
      r.fail("kind", "modbus_timeout applies to modbus drives only");
    }
  }
  const bool lasting = f.kind != FaultKind::kDriveFault && f.kind != FaultKind::kEmergency;
  f.duration_s = r.number("duration_s", lasting ? std::nullopt : std::optional<double>(0.0),
                          lasting ? kPositive : kNonNegative);
  f.probability = r.number("probability", 1.0, {0.0, 1.0, true});
  f.code = static_cast<std::uint32_t>(r.integer("code", 0, 0, 0xFFFF));
  r.done();
  return f;
}

Scenario read_scenario(const toml::table& root, const std::string& source) {
  Scenario s;
  s.source = source;
  Reader r(root, "", &s.source);
  s.seed = static_cast<std::uint64_t>(r.integer("seed", std::nullopt, 0,
                                                std::numeric_limits<std::int64_t>::max()));
  s.duration_s = r.number("duration", std::nullopt, {0.0, 86400.0, true});
  {
    Reader rig = *r.table("rig", true);
    s.site.latitude_deg = rig.number("latitude_deg", std::nullopt, kLatitudeDeg);
    s.site.longitude_deg = rig.number("longitude_deg", std::nullopt, kLongitudeDeg);
    s.site.height_m = rig.number("height_m", std::nullopt, {-500.0, 1e4});
    s.site.heading_rad = rig.angle_deg("heading_deg", 0.0, kAngleDeg);
    s.master = read_gimbal(*rig.table("master", true), GimbalRole::kMaster);
    s.slave = read_gimbal(*rig.table("slave", true), GimbalRole::kSlave);
    rig.done();
  }
  {
    Reader cams = *r.table("cameras", true);
    int index = 0;
    for (auto& [name, t] : cams.named_tables()) s.cameras.push_back(read_camera(name, t, index++));
    if (s.cameras.empty()) cams.fail("", "needs at least one camera (master, slave)");
    if (s.cameras.size() == 2 && s.cameras[0].address == s.cameras[1].address) {
      cams.fail(s.cameras[1].name + ".address",
                "two cameras on one address collide: give each its own");
    }
    cams.done();
  }
  if (auto drives = r.table("drives", false)) {
    std::set<std::pair<int, int>> joints;
    std::set<int> nodes;
    std::set<std::tuple<std::string, int, int>> units;
    for (auto& [name, t] : drives->named_tables()) {
      DriveSpec d = read_drive(name, t);
      const std::string where = name;
      if (!joints.insert({static_cast<int>(d.gimbal), static_cast<int>(d.joint)}).second) {
        drives->fail(where, std::string("a second drive for ") + to_string(d.gimbal) + " " +
                                to_string(d.joint));
      }
      if (d.protocol == DriveProtocol::kCanopen && !nodes.insert(d.node_id).second) {
        drives->fail(where + ".node_id", "node id " + std::to_string(d.node_id) + " used twice");
      }
      if (d.protocol == DriveProtocol::kModbus &&
          !units.insert({d.modbus_transport, d.modbus_port, d.unit_id}).second) {
        drives->fail(where + ".unit_id", "unit id " + std::to_string(d.unit_id) + " used twice");
      }
      if (d.joint == Joint::kZoom) {
        // The zoom drive moves the slave lens through its zoom table: the table must span the
        // drive's travel, and the lens starts at the table's `zoom`.
        const CameraSpec* cam = s.camera("slave");
        if (cam == nullptr) drives->fail(where + ".gimbal", "a zoom drive needs a slave camera");
        const auto& table = cam->lens.zoom_table;
        if (table.size() < 2) {
          drives->fail(where + ".joint",
                       "the slave lens has a fixed focal length: give cameras.slave.lens a "
                       "zoom_table of at least two rows");
        }
        if (d.min_rad < table.front().zoom || d.max_rad > table.back().zoom) {
          drives->fail(where + ".min", "zoom travel [" + fmt(d.min_rad) + ", " + fmt(d.max_rad) +
                                           "] outside the slave's zoom table [" +
                                           fmt(table.front().zoom) + ", " +
                                           fmt(table.back().zoom) + "]");
        }
        if (cam->lens.zoom < d.min_rad || cam->lens.zoom > d.max_rad) {
          drives->fail(where + ".min", "cameras.slave.lens.zoom " + fmt(cam->lens.zoom) +
                                           " (the start position) outside the drive's travel");
        }
      }
      s.drives.push_back(d);
    }
    drives->done();
  }
  s.world = read_world(r.table("world", false));
  std::set<std::string> names;
  for (auto& t : r.tables("targets", false)) {
    s.targets.push_back(read_target(t, s.world, s.duration_s));
    if (!names.insert(s.targets.back().name).second) {
      t.fail("name", "target name \"" + s.targets.back().name + "\" used twice");
    }
  }
  for (auto& f : r.tables("faults", false)) s.faults.push_back(read_fault(f, s));
  std::stable_sort(s.faults.begin(), s.faults.end(),
                   [](const FaultSpec& a, const FaultSpec& b) { return a.at_s < b.at_s; });
  r.done();
  return s;
}

}  // namespace

ScenarioError::ScenarioError(std::string source, std::string key_path, std::string reason)
    : std::runtime_error(source + ": " + (key_path.empty() ? "" : key_path + ": ") + reason),
      source_(std::move(source)),
      key_path_(std::move(key_path)),
      reason_(std::move(reason)) {}

const char* to_string(GimbalRole role) {
  return role == GimbalRole::kMaster ? "master" : "slave";
}
const char* to_string(DriveProtocol protocol) {
  return protocol == DriveProtocol::kCanopen ? "canopen" : "modbus";
}
const char* to_string(Joint joint) {
  switch (joint) {
    case Joint::kPan: return "pan";
    case Joint::kTilt: return "tilt";
    case Joint::kZoom: return "zoom";
  }
  return "invalid";
}
const char* to_string(FaultKind kind) {
  switch (kind) {
    case FaultKind::kCameraLost: return "camera_lost";
    case FaultKind::kPacketDrop: return "packet_drop";
    case FaultKind::kDriveFault: return "drive_fault";
    case FaultKind::kEmergency: return "emergency";
    case FaultKind::kHeartbeatLoss: return "heartbeat_loss";
    case FaultKind::kModbusTimeout: return "modbus_timeout";
    case FaultKind::kDriveReboot:
      return "drive_reboot";
  }
  return "invalid";
}

ZoomRow LensSpec::at(double z) const {
  if (zoom_table.size() == 1 || z <= zoom_table.front().zoom) return zoom_table.front();
  if (z >= zoom_table.back().zoom) return zoom_table.back();
  size_t i = 1;
  while (zoom_table[i].zoom < z) ++i;
  const ZoomRow& a = zoom_table[i - 1];
  const ZoomRow& b = zoom_table[i];
  const double w = (z - a.zoom) / (b.zoom - a.zoom);
  ZoomRow out;
  out.zoom = z;
  out.focal_length_px = a.focal_length_px + w * (b.focal_length_px - a.focal_length_px);
  out.cx_offset_px = a.cx_offset_px + w * (b.cx_offset_px - a.cx_offset_px);
  out.cy_offset_px = a.cy_offset_px + w * (b.cy_offset_px - a.cy_offset_px);
  for (size_t k = 0; k < out.distortion.size(); ++k) {
    out.distortion[k] = a.distortion[k] + w * (b.distortion[k] - a.distortion[k]);
  }
  return out;
}

Eigen::Vector3d TargetSpec::position_at(double t) const {
  if (waypoints.size() == 1) return waypoints.front().position_m;
  const double t0 = waypoints.front().t_s, t1 = waypoints.back().t_s;
  if (loop && t > t1) t = t0 + std::fmod(t - t0, t1 - t0);
  if (t <= t0) return waypoints.front().position_m;
  if (t >= t1) return waypoints.back().position_m;
  size_t i = 1;
  while (waypoints[i].t_s < t) ++i;
  const Waypoint& a = waypoints[i - 1];
  const Waypoint& b = waypoints[i];
  const double w = (t - a.t_s) / (b.t_s - a.t_s);
  return a.position_m + w * (b.position_m - a.position_m);
}

Eigen::Vector3d TargetSpec::velocity_at(double t) const {
  constexpr double kDt = 1e-3;
  return (position_at(t + kDt) - position_at(t - kDt)) / (2.0 * kDt);
}

const CameraSpec* Scenario::camera(const std::string& name) const {
  for (const auto& c : cameras) {
    if (c.name == name) return &c;
  }
  return nullptr;
}
const DriveSpec* Scenario::drive(const std::string& name) const {
  for (const auto& d : drives) {
    if (d.name == name) return &d;
  }
  return nullptr;
}
const DriveSpec* Scenario::drive_for(GimbalRole g, Joint j) const {
  for (const auto& d : drives) {
    if (d.gimbal == g && d.joint == j) return &d;
  }
  return nullptr;
}

Scenario parse_scenario(const std::string& text, const std::string& source_name) {
  toml::table root;
  try {
    root = toml::parse(text, source_name);
  } catch (const toml::parse_error& e) {
    const auto& b = e.source().begin;
    throw ScenarioError(source_name, "",
                        "TOML syntax error at line " + std::to_string(b.line) + ", column " +
                            std::to_string(b.column) + ": " + std::string(e.description()));
  }
  return read_scenario(root, source_name);
}

Scenario load_scenario(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    throw ScenarioError(path, "", std::filesystem::exists(path, ec)
                                      ? "cannot read the file: not a regular file"
                                      : "cannot read the file: it does not exist");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ScenarioError(path, "", "cannot read the file: permission denied or I/O error");
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) throw ScenarioError(path, "", "cannot read the file");
  return parse_scenario(text.str(), path);
}

}  // namespace ptz::sim
