#include "calibration/json_reader.hpp"

#include <cmath>
#include <exception>

#include "calibration/session_common.hpp"

namespace ptz::calibration {

using nlohmann::json;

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
  return {num(v, "pan_rad", path + key + "."), num(v, "tilt_rad", path + key + ".")};
}

Correspondence JsonReader::correspondence(const json& j, const std::string& path) const {
  Correspondence c;
  c.master = joints(j, "master", path);
  c.master_pixel = vec2(j, "master_pixel", path);
  c.slave = joints(j, "slave", path);
  c.slave_offset_px = vec2(j, "slave_offset_px", path);
  return c;
}

core::LutGrid JsonReader::grid(const json& j, const std::string& path) const {
  core::LutGrid g;
  g.pan_min_rad = num(j, "pan_min_rad", path);
  g.pan_step_rad = num(j, "pan_step_rad", path);
  g.pan_count = integer(j, "pan_count", path);
  g.tilt_min_rad = num(j, "tilt_min_rad", path);
  g.tilt_step_rad = num(j, "tilt_step_rad", path);
  g.tilt_count = integer(j, "tilt_count", path);
  try {
    g.check();
  } catch (const std::exception& e) {
    fail(path.empty() ? "" : path.substr(0, path.size() - 1), e.what());
  }
  return g;
}

}  // namespace ptz::calibration
