#include "daemon/rig_models.hpp"

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <stdexcept>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/core/persistence.hpp>

#include "calibration/pointing_file.hpp"

namespace ptz::daemon {

core::BrownConradyCamera read_intrinsics_yaml(const std::string& path) {
  cv::FileStorage fs;
  try {
    if (!fs.open(path, cv::FileStorage::READ)) throw std::runtime_error("cannot open");
  } catch (const cv::Exception& e) {
    throw std::runtime_error(path + ": not an OpenCV YAML file (" + e.msg + ")");
  } catch (const std::runtime_error&) {
    throw std::runtime_error(path + ": cannot open");
  }
  cv::Mat k, d;
  int width = 0, height = 0;
  try {
    fs["camera_matrix"] >> k;
    fs["distortion_coefficients"] >> d;
    fs["image_width"] >> width;
    fs["image_height"] >> height;
  } catch (const cv::Exception& e) {
    throw std::runtime_error(path + ": " + e.msg);
  }
  if (k.rows != 3 || k.cols != 3) throw std::runtime_error(path + ": camera_matrix: missing or not 3x3");
  if (d.total() != 4 && d.total() != 5 && d.total() != 8) {
    throw std::runtime_error(path + ": distortion_coefficients: expected 4, 5 or 8 values");
  }
  if (width <= 0 || height <= 0) throw std::runtime_error(path + ": image_width/image_height: missing");
  k.convertTo(k, CV_64F);
  d = d.reshape(1, 1);
  d.convertTo(d, CV_64F);
  core::Pinhole p;
  p.fx = k.at<double>(0, 0);
  p.fy = k.at<double>(1, 1);
  p.cx = k.at<double>(0, 2);
  p.cy = k.at<double>(1, 2);
  p.skew = k.at<double>(0, 1);
  core::BrownConrady bc;
  bc.k1 = d.at<double>(0);
  bc.k2 = d.at<double>(1);
  bc.p1 = d.at<double>(2);
  bc.p2 = d.at<double>(3);
  bc.k3 = d.total() > 4 ? d.at<double>(4) : 0.0;
  if (d.total() == 8 && (d.at<double>(5) != 0.0 || d.at<double>(6) != 0.0 || d.at<double>(7) != 0.0)) {
    throw std::runtime_error(path + ": distortion_coefficients: rational terms k4..k6 are not modelled");
  }
  try {
    return core::BrownConradyCamera(width, height, p, bc);
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(path + ": " + e.what());
  }
}

void write_intrinsics_yaml(const std::string& path, const core::BrownConradyCamera& camera) {
  const std::string tmp = path + ".tmp.yaml";
  {
    cv::FileStorage fs(tmp, cv::FileStorage::WRITE);
    if (!fs.isOpened()) throw std::runtime_error(path + ": cannot create " + tmp);
    const core::Pinhole& p = camera.pinhole();
    const core::BrownConrady& d = camera.distortion();
    const cv::Mat k = (cv::Mat_<double>(3, 3) << p.fx, p.skew, p.cx, 0, p.fy, p.cy, 0, 0, 1);
    const cv::Mat dist = (cv::Mat_<double>(1, 5) << d.k1, d.k2, d.p1, d.p2, d.k3);
    fs << "image_width" << camera.width() << "image_height" << camera.height();
    fs << "camera_matrix" << k << "distortion_coefficients" << dist;
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) throw std::runtime_error(path + ": rename failed: " + ec.message());
}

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
  models.slave_camera =
      std::make_shared<core::BrownConradyCamera>(read_intrinsics_yaml(config.slave_intrinsics_file));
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
