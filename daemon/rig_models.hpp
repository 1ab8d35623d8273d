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

// zoom_lens.json (`ptztrack-calib zoom`, docs/calibration.md; ptztrack-sim-calibration writes the
// simulator's as slave_zoom_lens.json): format "ptztrack-zoom-lens", version 1, width, height,
// steps [{zoom_encoder, fx, fy, cx, cy, skew?, k1?, k2?, k3?, p1?, p2?, focus_encoder?,
// focal_per_focus?}]. Throws std::runtime_error "FILE: key: reason".
std::shared_ptr<const core::ZoomLens> load_zoom_lens(const std::string& file);

}  // namespace ptz::daemon
