#include "daemon/rig_models.hpp"

#include <fstream>
#include <memory>
#include <vector>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "calibration/intrinsics_session.hpp"
#include "calibration/pointing_file.hpp"

namespace ptz::daemon {

namespace {

nlohmann::json read_json_file(const std::string& file) {
  std::ifstream in(file);
  if (!in) throw std::runtime_error(file + ": cannot open");
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(file + ": not JSON (" + e.what() + ")");
  }
}

}  // namespace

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

PipelineModels load_pipeline_models(const Config& config) {
  const std::string& file = config.calibration_file;
  const nlohmann::json doc = read_json_file(file);
  PipelineModels models;
  const calibration::LoadedPointing selected = calibration::pointing_from_json(doc, file);
  models.pointing_map = selected.map;
  // The rays for ranging need the gimbals and the master camera: the RigModel holds them.
  if (!doc.contains("models") || !doc["models"].is_object() || !doc["models"].contains("RigModel")) {
    throw std::runtime_error(file + ": models.RigModel: missing (ranging needs the gimbal "
                                    "kinematics; refit with ptztrack-calib fit)");
  }
  nlohmann::json rig_doc = doc;
  rig_doc["model"] = "RigModel";
  const calibration::LoadedPointing rig = calibration::pointing_from_json(rig_doc, file);
  const auto* rig_model = dynamic_cast<const core::RigModel*>(rig.map.get());
  if (rig_model == nullptr) throw std::runtime_error(file + ": models.RigModel: not a rig model");
  models.master_gimbal = rig_model->rig().master;
  models.slave_gimbal = rig_model->rig().slave;
  models.master_camera = rig_model->master_camera_ptr();
  const calibration::IntrinsicsFile slave = calibration::read_intrinsics_yaml(config.slave_intrinsics_file);
  try {
    models.slave_camera = std::make_shared<core::BrownConradyCamera>(slave.width, slave.height,
                                                                     slave.pinhole, slave.distortion);
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(config.slave_intrinsics_file + ": " + e.what());
  }
  const auto expect_size = [&](const core::CameraModel& cam, const CameraConfig& cc,
                               const std::string& what) {
    if (cam.width() != cc.width || cam.height() != cc.height) {
      throw std::runtime_error(what + ": calibrated for " + std::to_string(cam.width()) + "x" +
                               std::to_string(cam.height()) + ", configured " +
                               std::to_string(cc.width) + "x" + std::to_string(cc.height));
    }
  };
  expect_size(*models.master_camera, config.master.camera, file + ": master camera");
  expect_size(*models.slave_camera, config.slave.camera, config.slave_intrinsics_file);
  if (config.zoom_loop()) {
    models.slave_zoom_lens = load_zoom_lens(config.slave_zoom_lens_file);
    const core::ZoomLens& lens = *models.slave_zoom_lens;
    if (lens.width() != config.slave.camera.width || lens.height() != config.slave.camera.height) {
      throw std::runtime_error(config.slave_zoom_lens_file + ": calibrated for " +
                               std::to_string(lens.width()) + "x" + std::to_string(lens.height()) +
                               ", configured " + std::to_string(config.slave.camera.width) + "x" +
                               std::to_string(config.slave.camera.height));
    }
    const AxisConfig& axis = *config.slave.zoom;
    if (axis.max_rad < lens.min_zoom_encoder() || axis.min_rad > lens.max_zoom_encoder()) {
      throw std::runtime_error(config.slave_zoom_lens_file + ": zoom encoder range [" +
                               std::to_string(lens.min_zoom_encoder()) + ", " +
                               std::to_string(lens.max_zoom_encoder()) +
                               "] does not overlap slave.zoom's travel [" +
                               std::to_string(axis.min_rad) + ", " + std::to_string(axis.max_rad) +
                               "]");
    }
  }
  return models;
}

}  // namespace ptz::daemon
