#include "daemon/rig_models.hpp"

#include <fstream>
#include <memory>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "calibration/intrinsics_session.hpp"
#include "calibration/pointing_file.hpp"

namespace ptz::daemon {

PipelineModels load_pipeline_models(const Config& config) {
  const std::string& file = config.calibration_file;
  nlohmann::json doc;
  {
    std::ifstream in(file);
    if (!in) throw std::runtime_error(file + ": cannot open");
    try {
      doc = nlohmann::json::parse(in);
    } catch (const nlohmann::json::exception& e) {
      throw std::runtime_error(file + ": not JSON (" + e.what() + ")");
    }
  }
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
  return models;
}

}  // namespace ptz::daemon
