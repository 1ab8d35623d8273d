#include "calibration/heading.hpp"

#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <cmath>
#include <sstream>

#include "calibration/session_common.hpp"
#include "core/angles.hpp"

namespace ptz::calibration {
namespace {

std::vector<double> numbers(const std::string& text, const std::string& part, size_t want,
                            const std::string& whole) {
  std::vector<double> out;
  std::stringstream ss(part);
  std::string item;
  while (std::getline(ss, item, ',')) {
    try {
      size_t used = 0;
      const double v = std::stod(item, &used);
      if (used != item.size() || !std::isfinite(v)) throw std::invalid_argument(item);
      out.push_back(v);
    } catch (const std::exception&) {
      throw SessionError("--landmark " + whole + ": '" + item + "' in " + text +
                         " is not a number");
    }
  }
  if (out.size() != want) {
    throw SessionError("--landmark " + whole + ": " + text + " needs " + std::to_string(want) +
                       " comma-separated numbers, got " + std::to_string(out.size()));
  }
  return out;
}

Eigen::Matrix3d yaw(double a) {
  return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ()).toRotationMatrix();
}

// "A@B@C" -> {"A", "B", "C"}.
std::vector<std::string> at_parts(const std::string& text) {
  std::vector<std::string> parts;
  std::stringstream ss(text);
  std::string part;
  while (std::getline(ss, part, '@')) parts.push_back(part);
  return parts;
}

}  // namespace

LandmarkSighting parse_landmark(const std::string& text) {
  const std::vector<std::string> parts = at_parts(text);
  if (parts.size() != 3 && parts.size() != 4) {
    throw SessionError(
        "--landmark " + text +
        ": expected E,N,U@PAN_DEG,TILT_DEG@U_PX,V_PX[@SLAVE_PAN_DEG,SLAVE_TILT_DEG]");
  }
  const auto enu = numbers("E,N,U", parts[0], 3, text);
  const auto joints = numbers("PAN_DEG,TILT_DEG", parts[1], 2, text);
  const auto px = numbers("U_PX,V_PX", parts[2], 2, text);
  LandmarkSighting s;
  s.enu_m = {enu[0], enu[1], enu[2]};
  s.master = {core::deg_to_rad(joints[0]), core::deg_to_rad(joints[1])};
  s.pixel = {px[0], px[1]};
  if (parts.size() == 4) {
    const auto slave = numbers("SLAVE_PAN_DEG,SLAVE_TILT_DEG", parts[3], 2, text);
    s.slave = core::JointAngles{core::deg_to_rad(slave[0]), core::deg_to_rad(slave[1])};
  }
  return s;
}

LandmarkTarget parse_landmark_target(const std::string& text) {
  const std::vector<std::string> parts = at_parts(text);
  if (parts.size() != 2 && parts.size() != 3) {
    throw SessionError("--landmark " + text + ": expected E,N,U@PAN_DEG,TILT_DEG[@U_PX,V_PX]");
  }
  const auto enu = numbers("E,N,U", parts[0], 3, text);
  const auto joints = numbers("PAN_DEG,TILT_DEG", parts[1], 2, text);
  LandmarkTarget t;
  t.enu_m = {enu[0], enu[1], enu[2]};
  t.master = {core::deg_to_rad(joints[0]), core::deg_to_rad(joints[1])};
  if (parts.size() == 3) {
    const auto px = numbers("U_PX,V_PX", parts[2], 2, text);
    t.pixel = Eigen::Vector2d(px[0], px[1]);
  }
  return t;
}

std::vector<double> landmark_ray_errors_mrad(const core::RigModel& model,
                                             std::span<const LandmarkSighting> landmarks) {
  std::vector<double> out;
  for (const LandmarkSighting& l : landmarks) {
    Eigen::Vector3d origin, dir;
    out.push_back(model.master_ray(l.master, l.pixel, &origin, &dir)
                      ? core::angle_between(dir, l.enu_m - origin) * 1e3
                      : std::nan(""));
  }
  return out;
}

HeadingFit fit_heading(const core::RigModel& fitted, std::span<const LandmarkSighting> landmarks) {
  if (landmarks.empty()) throw SessionError("heading: no landmark given");
  struct Ray {
    Eigen::Vector3d origin, dir;  // fit frame
  };
  std::vector<Ray> rays;
  for (size_t k = 0; k < landmarks.size(); ++k) {
    Ray r;
    if (!fitted.master_ray(landmarks[k].master, landmarks[k].pixel, &r.origin, &r.dir)) {
      throw SessionError("heading: landmark " + std::to_string(k + 1) + ": pixel (" +
                         std::to_string(landmarks[k].pixel.x()) + ", " +
                         std::to_string(landmarks[k].pixel.y()) +
                         ") does not unproject through the fitted master camera");
    }
    if (!((landmarks[k].enu_m - r.origin).norm() > 1.0)) {
      throw SessionError("heading: landmark " + std::to_string(k + 1) +
                         " is within 1 m of the master camera");
    }
    rays.push_back(r);
  }
  if (landmarks.size() >= 2) {
    for (size_t i = 0; i < rays.size(); ++i) {
      for (size_t j = i + 1; j < rays.size(); ++j) {
        if (core::angle_between(rays[i].dir, rays[j].dir) < kMinLandmarkSeparationRad) {
          throw SessionError("heading: landmarks " + std::to_string(i + 1) + " and " +
                             std::to_string(j + 1) +
                             " are less than 5 deg apart seen from the "
                             "master: the rotation about them is free (give one of them, or "
                             "landmarks farther apart)");
        }
      }
    }
  }
  HeadingFit out;
  out.mode = landmarks.size() == 1 ? "yaw" : "rotation";
  // The surveyed direction depends on the camera centre's world position, which depends on the
  // rotation: a few passes (the centre is centimetres from the origin).
  Eigen::Matrix3d r = Eigen::Matrix3d::Identity();
  for (int pass = 0; pass < 3; ++pass) {
    if (landmarks.size() == 1) {
      const Eigen::Vector3d want = landmarks[0].enu_m - r * rays[0].origin;
      const double a =
          std::atan2(want.y(), want.x()) - std::atan2(rays[0].dir.y(), rays[0].dir.x());
      r = yaw(core::wrap_pi(a));
      continue;
    }
    Eigen::Matrix3d b = Eigen::Matrix3d::Zero();
    for (size_t k = 0; k < rays.size(); ++k) {
      b += (landmarks[k].enu_m - r * rays[k].origin).normalized() * rays[k].dir.transpose();
    }
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(b, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d fix = Eigen::Matrix3d::Identity();
    fix(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
    r = svd.matrixU() * fix * svd.matrixV().transpose();
  }
  out.world_from_fit = r;
  for (size_t k = 0; k < rays.size(); ++k) {
    out.before_mrad.push_back(
        core::angle_between(rays[k].dir, landmarks[k].enu_m - rays[k].origin) * 1e3);
    out.after_mrad.push_back(
        core::angle_between(r * rays[k].dir, landmarks[k].enu_m - r * rays[k].origin) * 1e3);
  }
  return out;
}

std::shared_ptr<core::RigModel> rotate_world(const core::RigModel& fitted,
                                             const Eigen::Matrix3d& world_from_fit,
                                             const std::optional<core::Plane>& world_plane) {
  Eigen::Isometry3d w = Eigen::Isometry3d::Identity();
  w.linear() = world_from_fit;
  const core::Rig& f = fitted.rig();
  core::Rig rig;
  rig.master =
      core::GimbalKinematics(w * f.master.world_from_base(), f.master.offsets(), f.master.limits());
  rig.slave =
      core::GimbalKinematics(w * f.slave.world_from_base(), f.slave.offsets(), f.slave.limits());
  core::Plane plane = fitted.plane();
  plane.normal = (world_from_fit * plane.normal).normalized();
  if (world_plane) plane = *world_plane;
  return std::make_shared<core::RigModel>(rig, fitted.master_camera_ptr(), plane,
                                          fitted.error_model());
}

}  // namespace ptz::calibration
