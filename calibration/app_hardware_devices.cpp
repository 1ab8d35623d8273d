#include "calibration/app_hardware_devices.hpp"

#include <algorithm>
#include <chrono>

#include "calibration/intrinsics_session.hpp"
#include "calibration/session_common.hpp"

namespace ptz::calibration {
namespace {
constexpr double kSessionBusRateHz = 50.0;  // CANopen SYNC and Modbus polls per second
}  // namespace

HardwareRig::HardwareRig(const std::string& config_file, const HardwareNominalOptions& o,
                         int realtime_priority) {
  try {
    config_ = daemon::load_config(config_file, daemon::ConfigUse::kCalibrationSession);
  } catch (const std::exception& e) {
    throw SessionError(std::string("--config ") + config_file + ": " + e.what());
  }
  if (o.slave_base_m) {
    nominal_.slave_base_m = *o.slave_base_m;
  } else if (config_.slave_base_survey_m) {
    const auto& b = *config_.slave_base_survey_m;
    nominal_.slave_base_m = {b[0], b[1], b[2]};
  } else {
    throw SessionError("--slave-base X,Y,Z or calibration.slave_base_survey_m in " + config_file +
                       " is required (m, survey of the slave gimbal in the master base frame)");
  }
  nominal_.master_height_above_ground_m =
      o.master_height_above_ground_m.value_or(config_.master_height_above_ground_m.value_or(0.0));
  try {
    daemon::HardwareOptions ho;
    // The session only waits for the drives to settle: a SYNC / poll rate far below the
    // daemon's control rate is enough and keeps the request/response Modbus link unhurried.
    ho.control_rate_hz = std::min(config_.service.control_rate_hz, kSessionBusRateHz);
    ho.realtime_priority = realtime_priority;
    hw_ = daemon::open_rig_hardware(config_, ho);
  } catch (const std::exception& e) {
    throw SessionError(std::string("--config ") + config_file + ": " + e.what());
  }
  nominal_.rig_name = config_file;
  nominal_.master_width = config_.master.camera.width;
  nominal_.master_height = config_.master.camera.height;
  if (!o.master_intrinsics.empty()) {
    const IntrinsicsFile f = read_intrinsics_yaml(o.master_intrinsics);
    nominal_.master_pinhole = f.pinhole;
    nominal_.master_distortion = f.distortion;
  } else {
    if (!(o.master_focal_guess_px > 0)) {
      throw SessionError(
          "pairs --config: --master-focal-guess PX or --master-intrinsics FILE is required");
    }
    nominal_.master_pinhole = {o.master_focal_guess_px, o.master_focal_guess_px,
                               0.5 * (nominal_.master_width - 1),
                               0.5 * (nominal_.master_height - 1), 0};
  }
  const std::string slave_intrinsics =
      o.slave_intrinsics.empty() ? config_.slave_intrinsics_file : o.slave_intrinsics;
  if (slave_intrinsics.empty()) {
    throw SessionError("--slave-intrinsics FILE or calibration.slave_intrinsics in " +
                       config_file + " is required (the slave camera at its working zoom)");
  }
  const IntrinsicsFile s = read_intrinsics_yaml(slave_intrinsics);
  nominal_.slave_width = s.width;
  nominal_.slave_height = s.height;
  nominal_.slave_pinhole = s.pinhole;
  nominal_.slave_distortion = s.distortion;
  nominal_.check();
  auto guard = [](const std::string& what, auto&& fn) {
    try {
      fn();
    } catch (const std::exception& e) {
      throw SessionError(what + ": does not answer: " + e.what());
    }
  };
  guard("master camera", [&] { hw_.master.camera->configure(); });
  guard("slave camera", [&] { hw_.slave.camera->configure(); });
  for (drivers::Axis* a : hw_.axes()) {
    guard("axis " + a->name(), [&] {
      a->configure();
      a->activate();
      const auto r = a->set_mode(drivers::AxisMode::kProfilePosition);
      if (!r.is_ok()) throw std::runtime_error(r.error);
    });
  }
  guard("master camera", [&] { hw_.master.camera->activate(); });
  guard("slave camera", [&] { hw_.slave.camera->activate(); });
}

HardwareRig::~HardwareRig() {
  if (hw_.master.camera) hw_.master.camera->deactivate();
  if (hw_.slave.camera) hw_.slave.camera->deactivate();
  for (drivers::Axis* a : hw_.axes()) a->deactivate();
}

RigDevices HardwareRig::devices() {
  RigDevices d;
  d.master_camera = hw_.master.camera.get();
  d.slave_camera = hw_.slave.camera.get();
  d.master_pan = hw_.master.pan.get();
  d.master_tilt = hw_.master.tilt.get();
  d.slave_pan = hw_.slave.pan.get();
  d.slave_tilt = hw_.slave.tilt.get();
  d.now_ns = [] {
    return static_cast<drivers::TimeNs>(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                            std::chrono::steady_clock::now().time_since_epoch())
                                            .count());
  };
  return d;
}

}  // namespace ptz::calibration
