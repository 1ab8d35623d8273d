#include "calibration/zoom_lens_file.hpp"

#include <stdexcept>
#include <vector>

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
  auto fail = [&](const std::string& key, const std::string& why) -> void {
    throw std::runtime_error(file + ": " + key + ": " + why);
  };
  if (!doc.is_object() || doc.value("format", "") != "ptztrack-zoom-lens") {
    fail("format", "expected \"ptztrack-zoom-lens\" (ptztrack-calib zoom's zoom_lens.json)");
  }
  if (!doc.contains("version") || !doc["version"].is_number_integer() || doc["version"] != 1) {
    fail("version", "expected 1");
  }
  for (const char* k : {"width", "height"}) {
    if (!doc.contains(k) || !doc[k].is_number_integer()) fail(k, "expected an integer");
  }
  if (!doc.contains("steps") || !doc["steps"].is_array()) fail("steps", "expected an array");
  std::vector<core::ZoomStep> steps;
  for (size_t i = 0; i < doc["steps"].size(); ++i) {
    const nlohmann::json& j = doc["steps"][i];
    const std::string where = "steps[" + std::to_string(i) + "]";
    auto num = [&](const char* k, bool required) {
      if (!j.is_object() || !j.contains(k)) {
        if (required) fail(where + "." + k, "missing");
        return 0.0;
      }
      if (!j[k].is_number()) fail(where + "." + k, "expected a number");
      return j[k].get<double>();
    };
    core::ZoomStep z;
    z.zoom_encoder = num("zoom_encoder", true);
    z.pinhole.fx = num("fx", true);
    z.pinhole.fy = num("fy", true);
    z.pinhole.cx = num("cx", true);
    z.pinhole.cy = num("cy", true);
    z.pinhole.skew = num("skew", false);
    z.distortion.k1 = num("k1", false);
    z.distortion.k2 = num("k2", false);
    z.distortion.k3 = num("k3", false);
    z.distortion.p1 = num("p1", false);
    z.distortion.p2 = num("p2", false);
    z.focus_encoder = num("focus_encoder", false);
    z.focal_per_focus = num("focal_per_focus", false);
    steps.push_back(z);
  }
  try {
    return std::make_shared<const core::ZoomLens>(doc["width"].get<int>(), doc["height"].get<int>(),
                                                  std::move(steps));
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(file + ": " + e.what());
  }
}

}  // namespace ptz::calibration
