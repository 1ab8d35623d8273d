// The pointing calibration file: a versioned JSON document holding every fitted model, the
// calibration report and which model the daemon must use. Written atomically (temp file in the
// same folder, fsync, rename). Schema: docs/pointing-map.md.
#pragma once

#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "calibration/pointing_fit.hpp"
#include "core/pointing_map.hpp"

namespace ptz::calibration {

inline constexpr const char* kPointingFileFormat = "ptztrack-pointing-calibration";
inline constexpr int kPointingFileVersion = 1;

nlohmann::json report_to_json(const CalibrationReport& report);
nlohmann::json calibration_to_json(const PointingCalibration& calibration);

// Writes `calibration` to `path` atomically. Throws std::runtime_error naming the path on failure.
void save_pointing_calibration(const PointingCalibration& calibration, const std::string& path);

struct LoadedPointing {
  std::shared_ptr<const core::PointingMap> map;  // the model the file says to use
  core::PointingModelKind kind = core::PointingModelKind::kRigModel;
  nlohmann::json report;
  std::vector<Correspondence> reference_pairs;  // empty in files written without them
};

// Reads a calibration file and builds the selected model. Throws std::runtime_error naming the
// path and the offending key (unknown format, newer major version, missing or bad fields).
LoadedPointing load_pointing_calibration(const std::string& path);
// Same from an already parsed document (`where` names the source in error messages).
LoadedPointing pointing_from_json(const nlohmann::json& doc, const std::string& where);

}  // namespace ptz::calibration
