#include "calibration/zoom_lens_file.hpp"

#include <stdexcept>
#include <vector>

#include "calibration/json_reader.hpp"
#include "calibration/session_common.hpp"

namespace ptz::calibration {

nlohmann::json zoom_lens_to_json(const core::ZoomLens& lens) {
  nlohmann::json steps = nlohmann::json::array();
  for (const auto& s : lens.steps()) {
    steps.push_back({{"zoom_encoder", s.zoom_encoder},
                     {"fx", s.pinhole.fx},
                     {"fy", s.pinhole.fy},
                     {"cx", s.pinhole.cx},
                     {"cy", s.pinhole.cy},
                     {"skew", s.pinhole.skew},
                     {"k1", s.distortion.k1},
                     {"k2", s.distortion.k2},
                     {"k3", s.distortion.k3},
                     {"p1", s.distortion.p1},
                     {"p2", s.distortion.p2},
                     {"focus_encoder", s.focus_encoder},
                     {"focal_per_focus", s.focal_per_focus}});
  }
  return {{"format", "ptztrack-zoom-lens"},
          {"version", 1},
          {"width", lens.width()},
          {"height", lens.height()},
          {"interpolation", "PCHIP; focal lengths in log f"},
          {"steps", steps}};
}

std::shared_ptr<const core::ZoomLens> load_zoom_lens(const std::string& file) {
  const nlohmann::json doc = read_json_file(file);
  const JsonReader rd(file);
  if (!doc.is_object() || doc.value("format", "") != "ptztrack-zoom-lens") {
    rd.fail("format", "expected \"ptztrack-zoom-lens\" (ptztrack-calib zoom's zoom_lens.json)");
  }
  if (!doc.contains("version") || !doc["version"].is_number_integer() || doc["version"] != 1) {
    rd.fail("version", "expected 1");
  }
  const int width = rd.integer(doc, "width", ""), height = rd.integer(doc, "height", "");
  const nlohmann::json& steps_j = rd.array(doc, "steps", "");
  std::vector<core::ZoomStep> steps;
  for (size_t i = 0; i < steps_j.size(); ++i) {
    const nlohmann::json& j = steps_j[i];
    const std::string where = "steps[" + std::to_string(i) + "].";
    // In the plausible ranges of a calibration file's camera: damage that leaves a number
    // (1e308, a lost digit's sign) is refused, not read.
    core::ZoomStep z;
    int step_width = 0, step_height = 0;  // the file's, range-checked with the intrinsics
    z.zoom_encoder = rd.num(j, "zoom_encoder", where);
    z.pinhole = rd.pinhole(doc, j, "", where, &step_width, &step_height);
    z.distortion.k1 = rd.coefficient(j, "k1", where, true);
    z.distortion.k2 = rd.coefficient(j, "k2", where, true);
    z.distortion.k3 = rd.coefficient(j, "k3", where, true);
    z.distortion.p1 = rd.coefficient(j, "p1", where, true);
    z.distortion.p2 = rd.coefficient(j, "p2", where, true);
    z.focus_encoder = rd.num_or(j, "focus_encoder", where, 0.0);
    // Focal change per focus count: a coefficient's range.
    z.focal_per_focus = rd.coefficient(j, "focal_per_focus", where, true);
    steps.push_back(z);
  }
  try {
    return std::make_shared<const core::ZoomLens>(width, height, std::move(steps));
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(file + ": " + e.what());
  }
}

}  // namespace ptz::calibration
