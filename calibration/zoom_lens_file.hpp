// zoom_lens.json, the slave's zoom lens model (core::ZoomLens): written by `ptztrack-calib zoom`
// (and by ptztrack-sim-calibration for the simulator's lens, as slave_zoom_lens.json), read by the
// daemon. Format "ptztrack-zoom-lens", version 1, width, height, steps [{zoom_encoder, fx, fy, cx,
// cy, skew?, k1?, k2?, k3?, p1?, p2?, focus_encoder?, focal_per_focus?}] (docs/calibration.md).
#pragma once

#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "core/zoom_lens.hpp"

namespace ptz::calibration {

nlohmann::json zoom_lens_to_json(const core::ZoomLens& lens);

// Throws std::runtime_error "FILE: key: reason".
std::shared_ptr<const core::ZoomLens> load_zoom_lens(const std::string& file);

}  // namespace ptz::calibration
