#include "daemon/truth_compare.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iterator>
#include <limits>
#include <stdexcept>

#include "core/angles.hpp"

namespace ptz::daemon {
namespace {

constexpr double kGateRad = 0.01;  // a TRACK matches a truth target within 10 mrad (as virtual_run)
constexpr double kDegToRad = 3.14159265358979323846 / 180.0;

Eigen::Vector3d vec3(const nlohmann::json& j) {
  return {j.at(0).get<double>(), j.at(1).get<double>(), j.at(2).get<double>()};
}

}  // namespace

TruthIndex::TruthIndex(const std::string& path, int slave_width, int slave_height)
    : path_(path), width_(slave_width), height_(slave_height) {
  std::ifstream in(path_);
  if (!in) throw std::runtime_error(path_ + ": cannot open the truth file");
  refresh();
}

void TruthIndex::refresh() {
  std::ifstream in(path_);
  if (!in) return;
  in.seekg(offset_);
  std::string line;
  while (true) {
    const std::streamoff start = in.tellg();
    if (!std::getline(in, line)) break;
    if (in.eof()) {  // a line without its newline is still being written: read it next time
      offset_ = start;
      return;
    }
    parse_line(line);
    offset_ = in.tellg();
  }
}

void TruthIndex::parse_line(const std::string& line) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(line);
    if (j.value("type", "") != "frame") return;
    TruthFrame f;
    f.camera = j.at("camera").get<std::string>();
    f.exposure_mid_ns = j.at("exposure_mid_ns").get<std::int64_t>();
    f.master_camera_m = vec3(j.at("gimbals").at("master").at("camera_position_m"));
    for (const auto& t : j.at("targets")) {
      TruthTarget target;
      target.name = t.at("name").get<std::string>();
      target.position_m = vec3(t.at("position_m"));
      target.in_front = t.at("in_front").get<bool>();
      target.in_image = t.at("in_image").get<bool>();
      // No centre_px when the target is not in front of the camera: no projection, never central.
      if (const auto c = t.find("centre_px"); c != t.end()) {
        target.centre_px = {c->at(0).get<double>(), c->at(1).get<double>()};
        target.has_centre = true;
      } else {
        target.in_front = false;
      }
      f.targets.push_back(target);
    }
    if (first_frame_ns_ < 0) first_frame_ns_ = f.exposure_mid_ns;
    if (f.camera == "master") {
      const bool visible = std::any_of(f.targets.begin(), f.targets.end(),
                                       [](const TruthTarget& t) { return t.in_image; });
      if (visible && first_master_target_ns_ < 0) first_master_target_ns_ = f.exposure_mid_ns;
    } else if (f.camera == "slave") {
      slave_frames_[f.exposure_mid_ns] = std::move(f);
    }
  } catch (const nlohmann::json::exception&) {
    ++skipped_;
  }
}

std::optional<ScoredTrack> TruthIndex::score(const nlohmann::json& track) const {
  if (!track.contains("mono_ns") || !track.contains("az_deg") || !track.contains("el_deg")) {
    return std::nullopt;
  }
  ScoredTrack s;
  s.mono_ns = track["mono_ns"].get<std::int64_t>();
  // The daemon's exposure time comes from the camera timestamp through a clock conversion: the
  // nearest truth frame within 2 ms (a third of a 30 fps period would still be unambiguous).
  constexpr std::int64_t kMatchNs = 2'000'000;
  auto it = slave_frames_.lower_bound(s.mono_ns - kMatchNs);
  if (it == slave_frames_.end() || std::abs(it->first - s.mono_ns) > kMatchNs) return std::nullopt;
  if (auto next = std::next(it);
      next != slave_frames_.end() && std::abs(next->first - s.mono_ns) < std::abs(it->first - s.mono_ns)) {
    it = next;
  }
  const TruthFrame& f = it->second;
  const Eigen::Vector3d dir = core::direction_from_az_el(track["az_deg"].get<double>() * kDegToRad,
                                                         track["el_deg"].get<double>() * kDegToRad);
  const TruthTarget* best = nullptr;
  double best_angle = kGateRad;
  for (const auto& t : f.targets) {
    const double a = core::angle_between(t.position_m - f.master_camera_m, dir);
    if (a < best_angle) {
      best_angle = a;
      best = &t;
    }
  }
  s.has_range = track.contains("range_m") && track.contains("range_sigma_m");
  if (s.has_range) {
    s.range_m = track["range_m"].get<double>();
    s.range_sigma_m = track["range_sigma_m"].get<double>();
  }
  if (best != nullptr) {
    s.matched = true;
    s.target = best->name;
    s.true_range_m = (best->position_m - f.master_camera_m).norm();
    s.in_central_quarter = best->in_front && in_central_quarter(best->centre_px, width_, height_);
    s.pointing_error_px = pointing_error_px(best->centre_px, best->has_centre, width_, height_);
  }
  return s;
}

TruthScore TruthIndex::score_run(const std::vector<nlohmann::json>& tracks) const {
  TruthScore out;
  std::vector<ScoredTrack> scored;
  for (const auto& t : tracks) {
    if (auto s = score(t)) scored.push_back(*s);
  }
  if (first_master_target_ns_ >= 0) {
    out.target_first_in_master_s = 1e-9 * static_cast<double>(first_master_target_ns_ - first_frame_ns_);
  }
  std::int64_t acquired_ns = -1;
  std::string followed;
  std::vector<double> errors;
  for (const auto& s : scored) {
    if (acquired_ns < 0 && s.matched && s.in_central_quarter) {
      acquired_ns = s.mono_ns;
      followed = s.target;
    }
    if (acquired_ns < 0 || !s.matched) continue;
    if (s.has_range) {
      ++out.range_samples;
      if (std::abs(s.range_m - s.true_range_m) <= 2.0 * s.range_sigma_m) ++out.range_within_2sigma;
    }
  }
  if (acquired_ns >= 0) {
    out.acquired_s = 1e-9 * static_cast<double>(acquired_ns - first_frame_ns_);
    // Every slave frame after acquisition counts, also those the daemon did not report on, with
    // the target acquired wherever it is (a TRACK that strays from it still counts against it).
    const std::int64_t last_ns = scored.empty() ? acquired_ns : scored.back().mono_ns;
    for (auto it = slave_frames_.lower_bound(acquired_ns); it != slave_frames_.end() && it->first <= last_ns;
         ++it) {
      ++out.slave_frames_after_acquisition;
      double error_px = std::numeric_limits<double>::infinity();  // not in this frame's truth
      for (const auto& t : it->second.targets) {
        if (t.name != followed) continue;
        if (t.in_front && t.has_centre && in_central_quarter(t.centre_px, width_, height_)) {
          ++out.in_central_quarter;
        }
        error_px = pointing_error_px(t.centre_px, t.has_centre, width_, height_);
      }
      errors.push_back(error_px);
    }
  }
  std::sort(errors.begin(), errors.end());
  if (!errors.empty()) {
    out.pointing_error_p50_px = errors[errors.size() / 2];
    out.pointing_error_p95_px = errors[(errors.size() - 1) * 95 / 100];
  }
  return out;
}

}  // namespace ptz::daemon
