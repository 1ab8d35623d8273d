// What the daemon knows of its rig from calibration files: the pointing calibration written by
// `ptztrack-calib fit` (the selected pointing model, plus the RigModel whose gimbal kinematics and
// master camera give the rays for ranging) and the slave camera's intrinsics at its working zoom
// (OpenCV FileStorage YAML, read by calibration::read_intrinsics_yaml); with the zoom loop also the
// slave's zoom lens model (zoom_lens.json, PipelineModels::slave_zoom_lens).
#pragma once

#include <memory>
#include <string>

#include "daemon/config.hpp"
#include "daemon/pipeline.hpp"

namespace ptz::daemon {

// Throws std::runtime_error naming the file and the offending key.
PipelineModels load_pipeline_models(const Config& config);

}  // namespace ptz::daemon
