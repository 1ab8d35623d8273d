#include "calibration/zoom_lens_file.hpp"

#include <limits>
#include <sstream>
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
    if (doc[k].get<long long>() < 1 || doc[k].get<long long>() > 100000) {
      fail(k, "outside [1, 100000] px");
    }
  }
  const double w = doc["width"].get<double>(), h = doc["height"].get<double>();
  if (!doc.contains("steps") || !doc["steps"].is_array()) fail("steps", "expected an array");
  std::vector<core::ZoomStep> steps;
  for (size_t i = 0; i < doc["steps"].size(); ++i) {
    const nlohmann::json& j = doc["steps"][i];
    const std::string where = "steps[" + std::to_string(i) + "]";
    // In its plausible range (the same as a calibration file's camera): damage that leaves a
    // number (1e308, a lost digit's sign) is refused, not read.
    auto num = [&](const char* k, bool required, double lo, double hi) {
      if (!j.is_object() || !j.contains(k)) {
        if (required) fail(where + "." + k, "missing");
        return 0.0;
      }
      if (!j[k].is_number()) fail(where + "." + k, "expected a number");
      const double v = j[k].get<double>();
      if (!(v >= lo && v <= hi)) {
        std::ostringstream why;
        why << v << " is outside [" << lo << ", " << hi << "]";
        fail(where + "." + k, why.str());
      }
      return v;
    };
    constexpr double kAny = std::numeric_limits<double>::max();
    constexpr double kCoefficient = 1e3;
    core::ZoomStep z;
    z.zoom_encoder = num("zoom_encoder", true, -kAny, kAny);
    z.pinhole.fx = num("fx", true, 1e-6, 1e7);
    z.pinhole.fy = num("fy", true, 1e-6, 1e7);
    z.pinhole.cx = num("cx", true, -w, 2 * w);
    z.pinhole.cy = num("cy", true, -h, 2 * h);
    z.pinhole.skew = num("skew", false, -1e7, 1e7);
    z.distortion.k1 = num("k1", false, -kCoefficient, kCoefficient);
    z.distortion.k2 = num("k2", false, -kCoefficient, kCoefficient);
    z.distortion.k3 = num("k3", false, -kCoefficient, kCoefficient);
    z.distortion.p1 = num("p1", false, -kCoefficient, kCoefficient);
    z.distortion.p2 = num("p2", false, -kCoefficient, kCoefficient);
    z.focus_encoder = num("focus_encoder", false, -kAny, kAny);
    z.focal_per_focus = num("focal_per_focus", false, -kCoefficient, kCoefficient);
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
