// ptztrack-sim-calibration: writes the simulator's TRUE rig as calibration files, so that the
// daemon's loop can be measured apart from the calibration's own error (docs/demo.md). A real rig
// (and the calibration test) gets its files from `ptztrack-calib` instead.
//
//   ptztrack-sim-calibration --scenario FILE --out DIR
//     DIR/calibration.json       pointing calibration, RigModel over the true kinematics and lens
//     DIR/slave_intrinsics.yaml  the slave camera at the scenario's zoom (OpenCV YAML)
//     DIR/slave_zoom_lens.json   with a slave zoom drive: the slave's zoom lens as `ptztrack-calib
//                                zoom` writes it (zoom_lens.json), zoom in the drive's wire counts
//                                (docs/daemon.md#zoom)
#include <cmath>
#include <cstdio>
#include <fstream>
#include <stdexcept>
#include <vector>
#include <filesystem>
#include <memory>
#include <string>

#include "calibration/pointing_file.hpp"
#include "calibration/intrinsics_session.hpp"
#include "calibration/zoom_lens_file.hpp"
#include "core/zoom_lens.hpp"
#include "drivers/modbus/register_map.hpp"
#include "sim/modbus/modbus_rig.hpp"
#include "sim/rig_sim.hpp"
#include "sim/scenario.hpp"

int main(int argc, char** argv) {
  std::string scenario_path, out;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string k = argv[i];
    if (k == "--scenario") scenario_path = argv[i + 1];
    else if (k == "--out") out = argv[i + 1];
    else {
      std::fprintf(stderr, "ptztrack-sim-calibration: unknown option %s\n", k.c_str());
      return 64;
    }
  }
  if (scenario_path.empty() || out.empty() || argc % 2 == 0) {
    std::fprintf(stderr, "usage: ptztrack-sim-calibration --scenario FILE --out DIR\n");
    return 64;
  }
  try {
    const ptz::sim::Scenario scenario = ptz::sim::load_scenario(scenario_path);
    ptz::sim::RigSim rig(scenario);
    const auto master = static_cast<size_t>(rig.camera_index("master"));
    const auto slave = static_cast<size_t>(rig.camera_index("slave"));
    std::shared_ptr<const ptz::core::CameraModel> master_camera =
        rig.renderer(master).model().clone();
    const auto slave_camera = rig.renderer(slave).model().clone();
    const auto* slave_bc = dynamic_cast<const ptz::core::BrownConradyCamera*>(slave_camera.get());
    if (slave_bc == nullptr) {
      std::fprintf(stderr, "ptztrack-sim-calibration: %s: the slave lens must be brown_conrady\n",
                   scenario_path.c_str());
      return 65;
    }
    ptz::core::Plane ground;
    ground.normal = Eigen::Vector3d::UnitZ();
    ground.offset_m = 0.0;
    ptz::calibration::PointingCalibration cal;
    cal.rig_model = std::make_shared<ptz::core::RigModel>(
        ptz::core::Rig{rig.kinematics(ptz::sim::GimbalRole::kMaster),
                       rig.kinematics(ptz::sim::GimbalRole::kSlave)},
        master_camera, ground);
    cal.report.recommended = ptz::core::PointingModelKind::kRigModel;
    cal.report.reason = "simulator truth (ptztrack-sim-calibration), not a fit";
    std::filesystem::create_directories(out);
    ptz::calibration::save_pointing_calibration(cal, out + "/calibration.json");
    const ptz::core::Pinhole& p = slave_bc->pinhole();
    const ptz::core::BrownConrady& d = slave_bc->distortion();
    ptz::calibration::write_intrinsics_yaml(
        out + "/slave_intrinsics.yaml",
        (cv::Mat_<double>(3, 3) << p.fx, p.skew, p.cx, 0, p.fy, p.cy, 0, 0, 1),
        (cv::Mat_<double>(1, 5) << d.k1, d.k2, d.p1, d.p2, d.k3), slave_bc->width(),
        slave_bc->height());
    std::printf("%s/calibration.json\n%s/slave_intrinsics.yaml\n", out.c_str(), out.c_str());
    if (const ptz::sim::DriveSpec* zoom =
            scenario.drive_for(ptz::sim::GimbalRole::kSlave, ptz::sim::Joint::kZoom)) {
      // The zoom drive's position is the zoom table's `zoom`; on the wire it is counts: the Modbus
      // profile's counts per revolution (or 2^encoder_bits on CANopen) per 2 pi of the model.
      constexpr double kTwoPi = 6.283185307179586;
      double counts_per_unit = std::ldexp(1.0, zoom->encoder_bits) / kTwoPi;
      if (zoom->protocol == ptz::sim::DriveProtocol::kModbus) {
        const auto map = ptz::drivers::modbus::load_register_map(ptz::drivers::modbus::profile_path(
            ptz::sim::modbus::scenario_profile(zoom->modbus_profile)));
        counts_per_unit = static_cast<double>(map.counts_per_rev) / kTwoPi;
      }
      // The table is interpolated linearly in zoom by the renderer and in log f by core::ZoomLens:
      // dense steps over the drive's travel keep the two within a fraction of a pixel of focal.
      constexpr int kZoomSteps = 65;
      const ptz::sim::CameraSpec& cam = scenario.cameras[slave];
      std::vector<ptz::core::ZoomStep> steps;
      for (int i = 0; i < kZoomSteps; ++i) {
        const double z = zoom->min_rad + (zoom->max_rad - zoom->min_rad) * i / (kZoomSteps - 1);
        const auto model = ptz::sim::CameraRenderer::make_model(cam, z);
        const auto* bc = dynamic_cast<const ptz::core::BrownConradyCamera*>(model.get());
        if (bc == nullptr) throw std::runtime_error("the slave zoom lens must be brown_conrady");
        ptz::core::ZoomStep step;
        step.zoom_encoder = z * counts_per_unit;
        step.pinhole = bc->pinhole();
        step.distortion = bc->distortion();
        steps.push_back(step);
      }
      const ptz::core::ZoomLens lens(cam.width, cam.height, std::move(steps));
      std::ofstream(out + "/slave_zoom_lens.json") << ptz::calibration::zoom_lens_to_json(lens).dump(2) << "\n";
      std::printf("%s/slave_zoom_lens.json\n", out.c_str());
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "ptztrack-sim-calibration: %s\n", e.what());
    return 70;
  }
}
