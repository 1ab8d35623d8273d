#include "sim/truth.hpp"

#include <nlohmann/json.hpp>
#include <cstring>
#include <stdexcept>

namespace ptz::sim {
namespace {

nlohmann::json vec(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

nlohmann::json pose_json(const RigSim& rig, GimbalRole g, const core::JointAngles& j) {
  const Eigen::Isometry3d p = rig.kinematics(g).world_from_camera(j);
  const Eigen::Quaterniond q(p.rotation());
  return {{"pan_rad", j.pan_rad},
          {"tilt_rad", j.tilt_rad},
          {"camera_position_m", vec(p.translation())},
          {"world_from_camera_wxyz", {q.w(), q.x(), q.y(), q.z()}}};
}

}  // namespace

std::uint64_t fnv1a64(const std::uint8_t* data, size_t size) {
  std::uint64_t h = 0xCBF29CE484222325ull;
  for (size_t i = 0; i < size; ++i) {
    h ^= data[i];
    h *= 0x100000001B3ull;
  }
  return h;
}

std::uint64_t frame_hash(const std::uint8_t* data, size_t size) {
  std::uint64_t h = 0xCBF29CE484222325ull;
  size_t i = 0;
  for (; i + 8 <= size; i += 8) {
    std::uint64_t word;
    std::memcpy(&word, data + i, 8);
    h ^= word;
    h *= 0x100000001B3ull;
    h ^= h >> 29;  // fold high bits down: a word-wise FNV step alone mixes poorly
  }
  for (; i < size; ++i) {
    h ^= data[i];
    h *= 0x100000001B3ull;
  }
  return h;
}

TruthWriter::TruthWriter(const std::string& path, const Scenario& scenario)
    : scenario_(&scenario), out_(path, std::ios::trunc) {
  if (!out_) throw std::runtime_error("truth file " + path + ": cannot open for writing");
  nlohmann::json h = {{"type", "header"},
                      {"version", kTruthFormatVersion},
                      {"scenario", scenario.source},
                      {"seed", scenario.seed},
                      {"duration_s", scenario.duration_s}};
  nlohmann::json targets = nlohmann::json::array();
  for (const auto& t : scenario.targets) {
    targets.push_back({{"name", t.name},
                       {"kind", t.kind == TargetKind::kGround ? "ground" : "aerial"},
                       {"size_m", vec(t.size_m)}});
  }
  h["targets"] = targets;
  out_ << h.dump() << '\n';
}

std::array<core::JointAngles, 2> sample_gimbal_joints(const RigSim& rig, double t_s) {
  return {rig.joints_at(GimbalRole::kMaster, t_s), rig.joints_at(GimbalRole::kSlave, t_s)};
}

std::optional<double> sample_slave_zoom(const RigSim& rig, double t_s) {
  if (rig.scenario().drive_for(GimbalRole::kSlave, Joint::kZoom) == nullptr) return std::nullopt;
  return rig.zoom_at(GimbalRole::kSlave, t_s);
}

void TruthWriter::write_frame(const FrameTruthRecord& f, const RigSim& rig) {
  nlohmann::json j = {{"type", "frame"},
                      {"camera", f.camera},
                      {"frame", f.frame_index},
                      {"frame_id", f.frame_id},
                      {"t_s", f.t_mid_s},
                      {"exposure_mid_ns", f.exposure_mid_ns},
                      {"exposure_s", f.exposure_s},
                      {"hash", f.hash}};
  j["gimbals"] = {{"master", pose_json(rig, GimbalRole::kMaster, f.gimbal_joints[0])},
                  {"slave", pose_json(rig, GimbalRole::kSlave, f.gimbal_joints[1])}};
  if (f.slave_zoom) j["slave_zoom"] = *f.slave_zoom;
  nlohmann::json targets = nlohmann::json::array();
  for (const auto& t : f.targets) {
    nlohmann::json o = {{"name", scenario_->targets[static_cast<size_t>(t.target_index)].name},
                        {"position_m", vec(t.centre_m)},
                        {"in_front", t.in_front},
                        {"in_image", t.in_image},
                        {"visible_px", t.visible_px}};
    if (t.in_front) {
      o["centre_px"] = {t.centre_px.x(), t.centre_px.y()};
      o["box_px"] = {t.box_x0, t.box_y0, t.box_x1, t.box_y1};
    }
    if (!t.mask.empty()) {
      nlohmann::json runs = nlohmann::json::array();
      for (const auto& r : t.mask) runs.push_back({r.y, r.x, r.length});
      o["mask_runs"] = runs;
    }
    targets.push_back(o);
  }
  j["targets"] = targets;
  const std::string line = j.dump();
  std::lock_guard lock(mutex_);
  out_ << line << '\n';
}

void TruthWriter::write_drive(const std::string& drive, double t_s, double true_rad,
                              double encoder_rad, double velocity_rad_s) {
  const std::string line = nlohmann::json{{"type", "drive"},
                                          {"drive", drive},
                                          {"t_s", t_s},
                                          {"true_rad", true_rad},
                                          {"encoder_rad", encoder_rad},
                                          {"velocity_rad_s", velocity_rad_s}}
                               .dump();
  std::lock_guard lock(mutex_);
  out_ << line << '\n';
}

void TruthWriter::write_event(double t_s, const std::string& what) {
  const std::string line = nlohmann::json{{"type", "event"}, {"t_s", t_s}, {"what", what}}.dump();
  std::lock_guard lock(mutex_);
  out_ << line << '\n';
}

void TruthWriter::flush() {
  std::lock_guard lock(mutex_);
  out_.flush();
}

}  // namespace ptz::sim
