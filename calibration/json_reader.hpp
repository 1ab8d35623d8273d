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
  static constexpr double kMaxPanRad = 1000.0;  // ~160 turns of an unwrapped continuous pan
  static constexpr double kMaxPixel = 1e6;
  // Plausible intrinsics in every calibration document (JSON here, OpenCV YAML in
  // intrinsics_session.cpp): image sides, focal lengths and skew in px, distortion coefficients;
  // the principal point within one image size of the image.
  static constexpr int kMaxImageSide = 100000;
  static constexpr double kMinFocalPx = 1e-6, kMaxFocalPx = 1e7, kMaxSkewPx = 1e7;
  static constexpr double kMaxDistortion = 1e3;
  explicit JsonReader(std::string where) : where_(std::move(where)) {}

  [[noreturn]] void fail(const std::string& key_path, const std::string& what) const;

  const nlohmann::json& at(const nlohmann::json& j, const std::string& key,
                           const std::string& path) const;
  const nlohmann::json& array(const nlohmann::json& j, const std::string& key,
                              const std::string& path) const;
  // A finite number.
  double num(const nlohmann::json& j, const std::string& key, const std::string& path) const;
  // A finite number in [lo, hi]: the plausible range of the quantity, so that damage which
  // leaves a number (1e308, -1, a digit lost) is refused naming the key rather than read.
  double num_in(const nlohmann::json& j, const std::string& key, const std::string& path, double lo,
                double hi) const;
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
  // {"pan_rad": .., "tilt_rad": ..}: |pan| <= kMaxPanRad (unwrapped continuous pan may pass
  // +-pi), |tilt| <= pi.
  core::JointAngles joints(const nlohmann::json& j, const std::string& key,
                           const std::string& path) const;
  // What correspondence_json writes, zoom aside (optional in pairs.json, required in a
  // calibration file's reference pairs: the callers read it); pixels and offsets within
  // +-kMaxPixel.
  Correspondence correspondence(const nlohmann::json& j, const std::string& path) const;
  // Image size and pinhole intrinsics read from `j` (keys width, height, fx, fy, cx, cy and
  // optionally skew; `pinhole_j` holds the last five when they sit in an object of their own) in
  // their plausible ranges (kMaxImageSide and the others above).
  core::Pinhole pinhole(const nlohmann::json& size_j, const nlohmann::json& pinhole_j,
                        const std::string& size_path, const std::string& pinhole_path, int* width,
                        int* height) const;
  // A lens distortion coefficient: |k| <= kMaxDistortion; absent keys are 0 when `optional`.
  double coefficient(const nlohmann::json& j, const std::string& key, const std::string& path,
                     bool optional) const;
  // A master pan/tilt grid, checked.
  core::LutGrid grid(const nlohmann::json& j, const std::string& path) const;

 private:
  std::string where_;
};

}  // namespace ptz::calibration
