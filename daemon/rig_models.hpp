// What the daemon knows of its rig from calibration files: the pointing calibration written by
// `ptztrack-calib fit` (the selected pointing model, plus the RigModel whose gimbal kinematics and
// master camera give the rays for ranging) and the slave camera's intrinsics at its working zoom
// (OpenCV FileStorage YAML: camera_matrix, distortion_coefficients, image_width, image_height).
#pragma once

#include <string>

#include "core/camera.hpp"
#include "daemon/config.hpp"
#include "daemon/pipeline.hpp"

namespace ptz::daemon {

// Throws std::runtime_error naming the file and the offending key.
PipelineModels load_pipeline_models(const Config& config);

// OpenCV-YAML intrinsics (Brown-Conrady, OpenCV's k1 k2 p1 p2 k3 order).
core::BrownConradyCamera read_intrinsics_yaml(const std::string& path);
// Atomic write (temporary file + rename). Throws std::runtime_error naming the path.
void write_intrinsics_yaml(const std::string& path, const core::BrownConradyCamera& camera);

}  // namespace ptz::daemon
