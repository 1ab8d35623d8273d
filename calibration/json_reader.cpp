#include "calibration/json_reader.hpp"

#include <cmath>
#include <exception>
#include <sstream>

#include "calibration/session_common.hpp"
#include "core/angles.hpp"

namespace ptz::calibration {

using nlohmann::json;

using core::kPi;

void JsonReader::fail(const std::string& key_path, const std::string& what) const {
  throw SessionError(where_ + ": " + (key_path.empty() ? "" : key_path + ": ") + what);
}

const json& JsonReader::at(const json& j, const std::string& key, const std::string& path) const {
  if (!j.is_object()) fail(path.empty() ? "" : path.substr(0, path.size() - 1), "not an object");
  if (!j.contains(key)) fail(path + key, "missing");
  return j.at(key);
}

const json& JsonReader::array(const json& j, const std::string& key,
                              const std::string& path) const {
  const json& v = at(j, key, path);
  if (!v.is_array()) fail(path + key, "not an array");
  return v;
}

namespace {
bool finite_number(const json& v) { return v.is_number() && std::isfinite(v.get<double>()); }
}  // namespace

double JsonReader::num(const json& j, const std::string& key, const std::string& path) const {
  const json& v = at(j, key, path);
  if (!finite_number(v)) fail(path + key, "not a number");
  return v.get<double>();
}

double JsonReader::num_in(const json& j, const std::string& key, const std::string& path, double lo,
                          double hi) const {
  const double v = num(j, key, path);
  if (!(v >= lo && v <= hi)) {
    std::ostringstream why;
    why << v << " is outside [" << lo << ", " << hi << "]";
    fail(path + key, why.str());
  }
  return v;
}

int JsonReader::integer(const json& j, const std::string& key, const std::string& path) const {
  const json& v = at(j, key, path);
  if (!v.is_number_integer()) fail(path + key, "not an integer");
  return v.get<int>();
}

double JsonReader::num_or(const json& j, const std::string& key, const std::string& path,
                          double fallback) const {
  return j.is_object() && j.contains(key) ? num(j, key, path) : fallback;
}

int JsonReader::integer_or(const json& j, const std::string& key, const std::string& path,
                           int fallback) const {
  return j.is_object() && j.contains(key) ? integer(j, key, path) : fallback;
}

std::string JsonReader::string_or(const json& j, const std::string& key, const std::string& path,
                                  const std::string& fallback) const {
  if (!j.is_object() || !j.contains(key)) return fallback;
  const json& v = j.at(key);
  if (!v.is_string()) fail(path + key, "not a string");
  return v.get<std::string>();
}

Eigen::Vector2d JsonReader::vec2(const json& j, const std::string& key,
                                 const std::string& path) const {
  const json& v = at(j, key, path);
  if (!v.is_array() || v.size() != 2 || !finite_number(v[0]) || !finite_number(v[1]))
    fail(path + key, "not an array of 2 numbers");
  return {v[0].get<double>(), v[1].get<double>()};
}

Eigen::Vector3d JsonReader::vec3(const json& j, const std::string& key,
                                 const std::string& path) const {
  const json& v = at(j, key, path);
  if (!v.is_array() || v.size() != 3 || !finite_number(v[0]) || !finite_number(v[1]) ||
      !finite_number(v[2]))
    fail(path + key, "not an array of 3 numbers");
  return {v[0].get<double>(), v[1].get<double>(), v[2].get<double>()};
}

core::JointAngles JsonReader::joints(const json& j, const std::string& key,
                                     const std::string& path) const {
  const json& v = at(j, key, path);
  return {num_in(v, "pan_rad", path + key + ".", -kMaxPanRad, kMaxPanRad),
          num_in(v, "tilt_rad", path + key + ".", -kPi, kPi)};
}

Correspondence JsonReader::correspondence(const json& j, const std::string& path) const {
  auto pixel = [&](const char* key) {
    const Eigen::Vector2d v = vec2(j, key, path);
    if (!(v.cwiseAbs().maxCoeff() <= kMaxPixel)) {
      fail(path + key, "beyond +-" + std::to_string(static_cast<int>(kMaxPixel)) + " px");
    }
    return v;
  };
  Correspondence c;
  c.master = joints(j, "master", path);
  c.master_pixel = pixel("master_pixel");
  c.slave = joints(j, "slave", path);
  c.slave_offset_px = pixel("slave_offset_px");
  return c;
}

core::Pinhole JsonReader::pinhole(const json& size_j, const json& pinhole_j,
                                  const std::string& size_path, const std::string& pinhole_path,
                                  int* width, int* height) const {
  auto size = [&](const char* key) {
    const int v = integer(size_j, key, size_path);
    if (v < 1 || v > kMaxImageSide) {
      fail(size_path + key,
           std::to_string(v) + " is outside [1, " + std::to_string(kMaxImageSide) + "]");
    }
    return v;
  };
  *width = size("width");
  *height = size("height");
  const double w = *width, h = *height;
  core::Pinhole p;
  p.fx = num_in(pinhole_j, "fx", pinhole_path, kMinFocalPx, kMaxFocalPx);
  p.fy = num_in(pinhole_j, "fy", pinhole_path, kMinFocalPx, kMaxFocalPx);
  p.cx = num_in(pinhole_j, "cx", pinhole_path, -w, 2 * w);
  p.cy = num_in(pinhole_j, "cy", pinhole_path, -h, 2 * h);
  if (pinhole_j.is_object() && pinhole_j.contains("skew")) {
    p.skew = num_in(pinhole_j, "skew", pinhole_path, -kMaxSkewPx, kMaxSkewPx);
  }
  return p;
}

double JsonReader::coefficient(const json& j, const std::string& key, const std::string& path,
                               bool optional) const {
  if (optional && !(j.is_object() && j.contains(key))) return 0.0;
  return num_in(j, key, path, -kMaxDistortion, kMaxDistortion);
}

core::LutGrid JsonReader::grid(const json& j, const std::string& path) const {
  core::LutGrid g;
  // Master encoder angles: the same bounds as joints().
  g.pan_min_rad = num_in(j, "pan_min_rad", path, -kMaxPanRad, kMaxPanRad);
  g.pan_step_rad = num_in(j, "pan_step_rad", path, 0.0, 2 * kPi);
  g.pan_count = integer(j, "pan_count", path);
  g.tilt_min_rad = num_in(j, "tilt_min_rad", path, -kPi, kPi);
  g.tilt_step_rad = num_in(j, "tilt_step_rad", path, 0.0, 2 * kPi);
  g.tilt_count = integer(j, "tilt_count", path);
  try {
    g.check();
  } catch (const std::exception& e) {
    fail(path.empty() ? "" : path.substr(0, path.size() - 1), e.what());
  }
  return g;
}

}  // namespace ptz::calibration
