// Reading the calibration documents (pairs.json, calibration files) field by field: every error
// is a SessionError naming the file and the key path, e.g.
// "run/pairs.json: pairs[3].master.tilt_rad: not a number". `path` arguments are the key path of
// the object being read, ending in '.' ("" at the top level).
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>

#include "calibration/correspondence.hpp"
#include "core/gimbal.hpp"
#include "core/pointing_map.hpp"

namespace ptz::calibration {

class JsonReader {
 public:
  explicit JsonReader(std::string where) : where_(std::move(where)) {}

  [[noreturn]] void fail(const std::string& key_path, const std::string& what) const;

  const nlohmann::json& at(const nlohmann::json& j, const std::string& key,
                           const std::string& path) const;
  const nlohmann::json& array(const nlohmann::json& j, const std::string& key,
                              const std::string& path) const;
  // A finite number.
  double num(const nlohmann::json& j, const std::string& key, const std::string& path) const;
  int integer(const nlohmann::json& j, const std::string& key, const std::string& path) const;
  // Optional keys: `fallback` when absent, an error when present with the wrong type.
  double num_or(const nlohmann::json& j, const std::string& key, const std::string& path,
                double fallback) const;
  int integer_or(const nlohmann::json& j, const std::string& key, const std::string& path,
                 int fallback) const;
  std::string string_or(const nlohmann::json& j, const std::string& key, const std::string& path,
                        const std::string& fallback) const;
  Eigen::Vector2d vec2(const nlohmann::json& j, const std::string& key,
                       const std::string& path) const;
  Eigen::Vector3d vec3(const nlohmann::json& j, const std::string& key,
                       const std::string& path) const;
  // {"pan_rad": .., "tilt_rad": ..}
  core::JointAngles joints(const nlohmann::json& j, const std::string& key,
                           const std::string& path) const;
  // What correspondence_json writes, zoom aside (optional in pairs.json, required in a
  // calibration file's reference pairs: the callers read it).
  Correspondence correspondence(const nlohmann::json& j, const std::string& path) const;
  // A master pan/tilt grid, checked.
  core::LutGrid grid(const nlohmann::json& j, const std::string& path) const;

 private:
  std::string where_;
};

}  // namespace ptz::calibration
