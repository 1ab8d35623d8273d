#include "daemon/rig_models.hpp"

#include <fstream>
#include <memory>
#include <vector>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "calibration/intrinsics_session.hpp"
#include "calibration/pointing_file.hpp"
#include "calibration/session_common.hpp"
#include "calibration/zoom_lens_file.hpp"

namespace ptz::daemon {

PipelineModels load_pipeline_models(const Config& config) {
  const std::string& file = config.calibration_file;
  const nlohmann::json doc = calibration::read_json_file(file);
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
    models.slave_zoom_lens = calibration::load_zoom_lens(config.slave_zoom_lens_file);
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
