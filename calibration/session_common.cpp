#include "calibration/session_common.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/angles.hpp"

namespace ptz::calibration {

void ensure_directory(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec || !std::filesystem::is_directory(dir)) {
    throw SessionError("--out " + dir + ": cannot create the folder: " + ec.message());
  }
}

void write_file_atomic(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp." + std::to_string(::getpid());
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw SessionError(path + ": cannot create " + tmp + ": " + std::strerror(errno));
  size_t done = 0;
  while (done < text.size()) {
    const ssize_t n = ::write(fd, text.data() + done, text.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      const std::string why = std::strerror(errno);
      ::close(fd);
      ::unlink(tmp.c_str());
      throw SessionError(path + ": write failed: " + why);
    }
    done += static_cast<size_t>(n);
  }
  if (::fsync(fd) != 0 || ::close(fd) != 0) {
    const std::string why = std::strerror(errno);
    ::unlink(tmp.c_str());
    throw SessionError(path + ": fsync/close failed: " + why);
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string why = std::strerror(errno);
    ::unlink(tmp.c_str());
    throw SessionError(path + ": rename failed: " + why);
  }
}

void write_json_atomic(const std::string& path, const nlohmann::json& doc) {
  write_file_atomic(path, doc.dump(2) + "\n");
}

nlohmann::json read_json_file(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw SessionError(path + ": cannot open");
  try {
    return nlohmann::json::parse(in);
  } catch (const std::exception& e) {
    throw SessionError(path + ": not valid JSON: " + e.what());
  }
}

nlohmann::json joints_json(const core::JointAngles& j) {
  return {{"pan_rad", j.pan_rad}, {"tilt_rad", j.tilt_rad}};
}

nlohmann::json correspondence_json(const Correspondence& c) {
  return {{"master", joints_json(c.master)},
          {"master_pixel", {c.master_pixel.x(), c.master_pixel.y()}},
          {"slave", joints_json(c.slave)},
          {"slave_offset_px", {c.slave_offset_px.x(), c.slave_offset_px.y()}},
          {"zoom", c.zoom}};
}

std::string utc_now_iso8601() {
  const std::time_t t = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

Plot master_image_plot(const std::string& title, const std::string& note, int master_width,
                       int master_height) {
  Plot p;
  p.title = title;
  p.note = note;
  p.x_label = "master u (px)";
  p.y_label = "master v (px)";
  p.fixed_range = true;
  p.x_min = -0.5, p.x_max = master_width - 0.5;
  p.y_min = -0.5, p.y_max = master_height - 0.5;
  p.y_down = true;
  return p;
}

RayPairRange ray_pair_range(const core::RigModel& rig, const core::JointAngles& master,
                            const Eigen::Vector2d& master_pixel,
                            const core::JointAngles& slave_centred) {
  constexpr double kParallel = 1e-12;  // 1 - cos^2 of the angle between the rays
  RayPairRange out;
  Eigen::Vector3d o1, d1;
  if (!rig.master_ray(master, master_pixel, &o1, &d1)) return out;
  const Eigen::Isometry3d wc = rig.rig().world_from_slave_camera(slave_centred);
  const Eigen::Vector3d o2 = wc.translation(), d2 = wc.linear().col(2), w = o1 - o2;
  const double b = d1.dot(d2), d = d1.dot(w), e = d2.dot(w), den = 1.0 - b * b;
  if (den < kParallel) return out;
  out.ok = true;
  out.master_m = (b * e - d) / den;
  out.slave_m = (e - b * d) / den;
  return out;
}

Eigen::Vector2d pointing_error_px(const core::JointAngles& pointed, const core::JointAngles& wanted,
                                  double slave_focal_px) {
  return {core::angle_diff(pointed.pan_rad, wanted.pan_rad) * std::cos(wanted.tilt_rad) *
              slave_focal_px,
          -(pointed.tilt_rad - wanted.tilt_rad) * slave_focal_px};
}

}  // namespace ptz::calibration
