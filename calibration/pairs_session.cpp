#include "calibration/pairs_session.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <thread>
#include <utility>

#include "calibration/json_reader.hpp"
#include "calibration/plot.hpp"
#include "calibration/session_common.hpp"
#include "core/angles.hpp"
#include "core/statistics.hpp"
#include "drivers/axis_recovery.hpp"

namespace ptz::calibration {
namespace {

using core::median;

constexpr double kNsPerS = 1e9;
constexpr int kFineSearchPx = 8;       // fine search half window around the coarse match (slave px)
constexpr int kMaxFineRadiusPx = 110;  // cap of the slave-scale template half size
constexpr int kCorrectionWindow = 40;  // pairs in the running-median model correction
constexpr double kMaxGuessRangeM = 5000;   // ground intersections farther than this use the default
constexpr int kPeakExclusionPx = 4;        // coarse scale: a second peak must lie farther than this
constexpr double kAmbiguityMargin = 0.04;  // ... and be this much lower in NCC
// A second local maximum counts as a distinct peak only if the NCC between it and the best peak
// (along the straight segment) dips this far below it; else it is a ripple on the best peak's
// ridge (a texture with a dominant gradient), not a repeated structure.
constexpr double kValleyDepth = 0.02;
constexpr int kMaxPeakCandidates = 64;     // local maxima examined for the ambiguity test
constexpr double kRewriteIntervalS = 0.5;  // set-points sent again while an axis is not at rest

std::string deg(double rad) {
  char b[32];
  std::snprintf(b, sizeof b, "%.3f deg", core::rad_to_deg(rad));
  return b;
}

// Sub-pixel peak of a correlation surface by 1-D parabolas through the peak and its neighbours.
cv::Point2d subpixel_peak(const cv::Mat& r, cv::Point p) {
  auto parabola = [](double a, double b, double c) {
    const double d = a - 2 * b + c;
    return std::abs(d) < 1e-12 ? 0.0 : std::clamp(0.5 * (a - c) / d, -0.5, 0.5);
  };
  double dx = 0, dy = 0;
  if (p.x > 0 && p.x < r.cols - 1)
    dx = parabola(r.at<float>(p.y, p.x - 1), r.at<float>(p.y, p.x), r.at<float>(p.y, p.x + 1));
  if (p.y > 0 && p.y < r.rows - 1)
    dy = parabola(r.at<float>(p.y - 1, p.x), r.at<float>(p.y, p.x), r.at<float>(p.y + 1, p.x));
  return {p.x + dx, p.y + dy};
}

// A second, distinct correlation peak within kAmbiguityMargin of the best one `best_p` (value
// `best_v`) among the pixels `mask` allows: a local maximum (3x3) farther than kPeakExclusionPx
// from the best one, separated from it by a valley of at least kValleyDepth (non-maximum
// suppression; a ridge through the best peak is not a second peak).
bool has_second_peak(const cv::Mat& r, const cv::Mat& mask, cv::Point best_p, double best_v) {
  cv::Mat dilated;
  cv::dilate(r, dilated, cv::Mat::ones(3, 3, CV_8U));
  struct Candidate {
    float v;
    cv::Point p;
  };
  std::vector<Candidate> candidates;
  const float floor_v = static_cast<float>(best_v - kAmbiguityMargin);
  for (int y = 0; y < r.rows; ++y) {
    const float* rv = r.ptr<float>(y);
    const float* dv = dilated.ptr<float>(y);
    const std::uint8_t* mv = mask.empty() ? nullptr : mask.ptr<std::uint8_t>(y);
    for (int x = 0; x < r.cols; ++x) {
      if (rv[x] <= floor_v || rv[x] < dv[x] || (mv && mv[x] == 0)) continue;
      const int dx = x - best_p.x, dy = y - best_p.y;
      if (dx * dx + dy * dy <= kPeakExclusionPx * kPeakExclusionPx) continue;
      candidates.push_back({rv[x], {x, y}});
    }
  }
  std::sort(candidates.begin(), candidates.end(),
            [](const Candidate& a, const Candidate& b) { return a.v > b.v; });
  if (candidates.size() > static_cast<size_t>(kMaxPeakCandidates))
    candidates.resize(kMaxPeakCandidates);
  for (const auto& c : candidates) {
    const cv::Point d = c.p - best_p;
    const int steps = std::max(std::abs(d.x), std::abs(d.y));
    float lowest = c.v;
    for (int k = 1; k < steps; ++k) {
      const double t = static_cast<double>(k) / steps;
      const int x = static_cast<int>(std::lround(best_p.x + t * d.x));
      const int y = static_cast<int>(std::lround(best_p.y + t * d.y));
      lowest = std::min(lowest, r.at<float>(y, x));
    }
    if (lowest < c.v - kValleyDepth) return true;
  }
  return false;
}

// True if the peak `p` lies on the border of the correlation surface (its position is then the
// search window's limit, not a maximum).
bool on_border(const cv::Mat& r, cv::Point p) {
  return p.x == 0 || p.y == 0 || p.x == r.cols - 1 || p.y == r.rows - 1;
}

}  // namespace

void RigDevices::check() const {
  const std::pair<const void*, const char*> need[] = {
      {master_camera, "master camera"}, {slave_camera, "slave camera"},
      {master_pan, "master pan axis"},  {master_tilt, "master tilt axis"},
      {slave_pan, "slave pan axis"},    {slave_tilt, "slave tilt axis"}};
  for (const auto& [p, name] : need) {
    if (!p) throw SessionError(std::string("pairs: no ") + name);
  }
  if (!now_ns) throw SessionError("pairs: no clock");
}

void RigNominal::check() const {
  if (master_width <= 0 || master_height <= 0 || !(master_pinhole.fx > 0) ||
      !(master_pinhole.fy > 0))
    throw SessionError("rig: master camera size and focal length must be > 0");
  if (slave_width <= 0 || slave_height <= 0 || !(slave_pinhole.fx > 0) || !(slave_pinhole.fy > 0))
    throw SessionError("rig: slave camera size and focal length must be > 0 (slave intrinsics)");
  if (!slave_base_m.allFinite() || slave_base_m.norm() < 1e-3)
    throw SessionError("rig: slave base position (survey) must be finite and non-zero");
  if (!(default_range_m > 0)) throw SessionError("rig: default_range_m must be > 0");
}

namespace {
nlohmann::json pinhole_json(const core::Pinhole& p) {
  return {{"fx", p.fx}, {"fy", p.fy}, {"cx", p.cx}, {"cy", p.cy}, {"skew", p.skew}};
}
nlohmann::json distortion_json(const core::BrownConrady& d) {
  return {{"k1", d.k1}, {"k2", d.k2}, {"k3", d.k3}, {"p1", d.p1}, {"p2", d.p2}};
}
}  // namespace

nlohmann::json RigNominal::to_json() const {
  return {{"name", rig_name},
          {"master_camera",
           {{"width", master_width},
            {"height", master_height},
            {"pinhole", pinhole_json(master_pinhole)},
            {"distortion", distortion_json(master_distortion)}}},
          {"slave_camera",
           {{"width", slave_width},
            {"height", slave_height},
            {"pinhole", pinhole_json(slave_pinhole)},
            {"distortion", distortion_json(slave_distortion)},
            {"zoom", slave_zoom}}},
          {"slave_base_m", {slave_base_m.x(), slave_base_m.y(), slave_base_m.z()}},
          {"master_height_above_ground_m", master_height_above_ground_m},
          {"default_range_m", default_range_m}};
}

RigNominal RigNominal::from_json(const nlohmann::json& j, const std::string& where) {
  const JsonReader rd(where);
  RigNominal n;
  const nlohmann::json& name = rd.at(j, "name", "rig.");
  if (!name.is_string()) rd.fail("rig.name", "not a string");
  n.rig_name = name.get<std::string>();
  auto camera = [&](const char* key, int* width, int* height, core::Pinhole* pinhole,
                    core::BrownConrady* distortion) {
    const std::string at = std::string("rig.") + key + ".";
    const nlohmann::json& c = rd.at(j, key, "rig.");
    *pinhole = rd.pinhole(c, rd.at(c, "pinhole", at), at, at + "pinhole.", width, height);
    const nlohmann::json& d = rd.at(c, "distortion", at);
    const std::string pd = at + "distortion.";
    distortion->k1 = rd.coefficient(d, "k1", pd, true);
    distortion->k2 = rd.coefficient(d, "k2", pd, true);
    distortion->k3 = rd.coefficient(d, "k3", pd, true);
    distortion->p1 = rd.coefficient(d, "p1", pd, true);
    distortion->p2 = rd.coefficient(d, "p2", pd, true);
  };
  camera("master_camera", &n.master_width, &n.master_height, &n.master_pinhole,
         &n.master_distortion);
  camera("slave_camera", &n.slave_width, &n.slave_height, &n.slave_pinhole, &n.slave_distortion);
  n.slave_zoom = rd.num_or(rd.at(j, "slave_camera", "rig."), "zoom", "rig.slave_camera.", 0.0);
  n.slave_base_m = rd.vec3(j, "slave_base_m", "rig.");
  if (!(n.slave_base_m.cwiseAbs().maxCoeff() <= 1e5)) {
    rd.fail("rig.slave_base_m", "more than 100 km from the master");
  }
  n.master_height_above_ground_m = rd.num_or(j, "master_height_above_ground_m", "rig.", 0.0);
  if (!(std::abs(n.master_height_above_ground_m) <= 1e4)) {
    rd.fail("rig.master_height_above_ground_m", "beyond +-10 km");
  }
  n.default_range_m = rd.num_or(j, "default_range_m", "rig.", 300.0);
  if (!(n.default_range_m <= 1e7)) rd.fail("rig.default_range_m", "beyond 1e7 m");
  try {
    n.check();
  } catch (const SessionError& e) {
    throw SessionError(where + ": " + e.what());
  }
  return n;
}

void PairsOptions::check() const {
  try {
    grid.check();
  } catch (const std::exception& e) {
    throw SessionError(std::string("pairs: grid: ") + e.what());
  }
  if (features_per_node < 1 || cells_x * cells_y < features_per_node)
    throw SessionError("pairs: features_per_node must be in 1..cells_x*cells_y");
  if (template_radius_px < 4) throw SessionError("pairs: template_radius_px must be >= 4");
  if (!(tolerance_px > 0) || max_iterations < 1) throw SessionError("pairs: tolerance/iterations");
  if (max_drive_recoveries < 0) throw SessionError("pairs: max_drive_recoveries must be >= 0");
  if (!(slew_timeout_s > 0) || !(frame_timeout_s > 0) || !(axis_timeout_s >= 0))
    throw SessionError("pairs: timeouts must be > 0");
  if (out_dir.empty()) throw SessionError("pairs: --out is required");
}

std::vector<Correspondence> PairsResult::correspondences() const {
  std::vector<Correspondence> out;
  for (const auto& p : pairs) out.push_back(p.c);
  return out;
}

std::vector<Eigen::Vector2d> pick_features(const cv::Mat& grey, const PairsOptions& o) {
  const int w = grey.cols, h = grey.rows;
  const int margin =
      std::max(static_cast<int>(o.border_fraction * std::min(w, h)), o.template_radius_px + 2);
  const cv::Rect inner(margin, margin, w - 2 * margin, h - 2 * margin);
  if (inner.width <= 0 || inner.height <= 0) return {};
  // Per cell, the strongest corners *of that cell* (a global quality threshold would leave the
  // weakly textured ground to the skyline's corners), first one with enough texture wins.
  std::vector<Eigen::Vector2d> out;
  const int r = o.template_radius_px;
  for (int cy = 0; cy < o.cells_y; ++cy) {
    for (int cx = 0; cx < o.cells_x; ++cx) {
      const cv::Rect cell(inner.x + cx * inner.width / o.cells_x,
                          inner.y + cy * inner.height / o.cells_y, inner.width / o.cells_x,
                          inner.height / o.cells_y);
      // Keep the template inside the cell's neighbourhood: shrink by a quarter template.
      const cv::Rect roi(cell.x + r / 2, cell.y + r / 2, cell.width - r, cell.height - r);
      if (roi.width <= 8 || roi.height <= 8) continue;
      std::vector<cv::Point2f> corners;
      cv::goodFeaturesToTrack(grey(roi), corners, 8, 0.05, 8.0, cv::noArray(), 7);
      for (const auto& c0 : corners) {
        const cv::Point2f c(c0.x + roi.x, c0.y + roi.y);
        const cv::Rect patch(static_cast<int>(c.x) - r, static_cast<int>(c.y) - r, 2 * r + 1,
                             2 * r + 1);
        if ((patch & cv::Rect(0, 0, w, h)) != patch) continue;
        cv::Scalar mean, stddev;
        cv::meanStdDev(grey(patch), mean, stddev);
        if (stddev[0] < o.min_texture_stddev) continue;
        out.emplace_back(std::round(c.x), std::round(c.y));
        break;
      }
    }
  }
  return out;
}

// ---- measurement -----------------------------------------------------------------------------

struct PairMeasurer::Impl {
  RigDevices* d;
  RigNominal n;
  PairsOptions o;
  std::unique_ptr<core::BrownConradyCamera> master_model, slave_model;
  drivers::Frame frame;
  std::map<drivers::Axis*, double> setpoints;  // last set-point of each axis (for recoveries)
  int recoveries = 0;
  std::vector<std::string> recovery_notes;

  double now_s() const { return static_cast<double>(d->now_ns()) / kNsPerS; }

  void to_grey(const drivers::Frame& f, cv::Mat* grey) const {
    cv::Mat raw(f.height, f.width, CV_8U, const_cast<std::uint8_t*>(f.data.data()));
    if (f.format == drivers::PixelFormat::kBayerRG8) {
      cv::cvtColor(raw, *grey, cv::COLOR_BayerBG2GRAY);  // OpenCV's BG = RGGB sensors
    } else {
      raw.copyTo(*grey);
    }
  }

  void take(drivers::Camera* cam, const char* what) {
    for (int failures = 0;;) {
      const auto r =
          cam->take_latest(&frame, static_cast<drivers::TimeNs>(o.frame_timeout_s * kNsPerS));
      if (r.is_ok() && frame.status != drivers::FrameStatus::kFailed && !frame.data.empty()) return;
      if (++failures >= o.max_frame_failures || r.status == drivers::CycleStatus::kDeactivate) {
        throw SessionError(std::string(what) + " (" + cam->name() + "): no frame after " +
                           std::to_string(failures) + " tries of " +
                           std::to_string(o.frame_timeout_s) +
                           " s: " + (r.error.empty() ? "incomplete frames" : r.error));
      }
    }
  }

  // A failed read is tried again after the next frame of `cam` (the wait: a frame period on a
  // rig, an advance of the virtual clock in the simulator), until at least max_frame_failures
  // tries and axis_timeout_s since the first failure: a fieldbus reply lost on a loaded machine
  // (Modbus: 50 ms response timeout) is not a drive that does not answer.
  drivers::AxisState read(drivers::Axis* a, drivers::Camera* cam, const char* what) {
    drivers::AxisState s;
    double first_failure_s = -1.0;
    for (int failures = 0;;) {
      const auto r = a->read(&s);
      if (r.is_ok()) return s;
      if (s.drive_state == drivers::DriveState::kFault && recover(a, r.error)) continue;
      const double now = now_s();
      if (first_failure_s < 0) first_failure_s = now;
      ++failures;
      // (kDeactivate included: a Modbus link marked down reconnects within milliseconds.)
      if (failures >= o.max_frame_failures && now - first_failure_s >= o.axis_timeout_s) {
        char b[96];
        std::snprintf(b, sizeof b, " (%d tries in %.2f s)", failures, now - first_failure_s);
        throw SessionError(std::string(what) + " (" + a->name() + "): does not answer: " + r.error +
                           b);
      }
      take(cam, what);
    }
  }

  // A drive that faulted (a CANopen drive that missed the master heartbeat on a loaded machine:
  // EMCY 0x8130) is reset, enabled and given its set-point again, at most
  // PairsOptions::max_drive_recoveries times per session; each recovery is reported.
  bool recover(drivers::Axis* a, const std::string& why) {
    if (recoveries >= o.max_drive_recoveries) return false;
    ++recoveries;
    recovery_notes.push_back(a->name() + ": " + why + ": fault reset and re-enabled");
    try {
      drivers::reenable_axis(*a, drivers::AxisMode::kProfilePosition);
      const auto it = setpoints.find(a);
      if (it != setpoints.end()) {
        const auto w = a->write_position(it->second);
        if (!w.is_ok()) throw std::runtime_error(w.error);
      }
    } catch (const std::exception& e) {
      throw SessionError(a->name() + ": drive fault (" + why + "), recovery failed: " + e.what());
    }
    return true;
  }

  // Returns false if a set-point is outside the axis's soft limits (feature unreachable).
  bool slew(drivers::Axis* pan, drivers::Axis* tilt, drivers::Camera* cam, const char* who,
            const core::JointAngles& target, cv::Mat* grey, core::JointAngles* measured) {
    const std::pair<drivers::Axis*, double> cmd[] = {{pan, target.pan_rad},
                                                     {tilt, target.tilt_rad}};
    for (const auto& [axis, value] : cmd) {
      const auto& lim = axis->limits();
      if (value < lim.min_rad || value > lim.max_rad) return false;
      setpoints[axis] = value;
      // A lost reply (Modbus response timeout) is tried again after a frame, like a failed read;
      // a set-point outside the limits is refused by the driver every time.
      for (int failures = 0;;) {
        const auto r = axis->write_position(value);
        if (r.is_ok()) break;
        if (++failures >= o.max_frame_failures || r.status == drivers::CycleStatus::kDeactivate) {
          throw SessionError(std::string(who) + " (" + axis->name() + "): set-point " + deg(value) +
                             " refused (" + std::to_string(failures) + " tries): " + r.error);
        }
        take(cam, who);
      }
    }
    const double t0 = now_s();
    // Only samples measured after the set-points went out count (an axis polled on its own thread
    // returns its newest sample, which may predate the command).
    const drivers::TimeNs commanded_at = d->now_ns();
    double last_write_s = now_s();
    drivers::TimeNs settled_at = 0;
    while (true) {
      take(cam, who);
      const auto sp = read(pan, cam, who), st = read(tilt, cam, who);
      const bool fresh = sp.measured_at_ns > commanded_at && st.measured_at_ns > commanded_at;
      const bool rest = fresh && std::abs(sp.velocity_rad_s) < o.settle_velocity_rad_s &&
                        std::abs(st.velocity_rad_s) < o.settle_velocity_rad_s &&
                        std::abs(sp.position_rad - target.pan_rad) < o.settle_position_rad &&
                        std::abs(st.position_rad - target.tilt_rad) < o.settle_position_rad;
      if (rest && settled_at == 0) {
        settled_at = std::max(sp.measured_at_ns, st.measured_at_ns);
        measured->pan_rad = sp.position_rad;
        measured->tilt_rad = st.position_rad;
      }
      if (settled_at != 0 && frame.exposure_mid_ns > settled_at) break;
      // Not there yet: the set-points again now and then (an axis polled on its own thread
      // reports a set-point whose write was lost only with the next write; the drives take a
      // repeated target as the same move).
      if (!rest && now_s() - last_write_s > kRewriteIntervalS) {
        for (const auto& [axis, value] : cmd) axis->write_position(value);
        last_write_s = now_s();
      }
      if (now_s() - t0 > o.slew_timeout_s) {
        throw SessionError(std::string(who) + ": did not settle within " +
                           std::to_string(o.slew_timeout_s) + " s at pan " + deg(target.pan_rad) +
                           ", tilt " + deg(target.tilt_rad) + " (reads pan " +
                           deg(sp.position_rad) + ", tilt " + deg(st.position_rad) + ")");
      }
    }
    // Encoder reading at rest, after the frame (the drives hold position).
    const auto sp = read(pan, cam, who), st = read(tilt, cam, who);
    measured->pan_rad = sp.position_rad;
    measured->tilt_rad = st.position_rad;
    to_grey(frame, grey);
    return true;
  }

  // Master pixel of a slave pixel for the current (nominal) model. `warp`: kRotation, rotations
  // only (a far scene: the baseline is negligible); kGroundPlane, the slave ray meets the ground
  // plane (master height below the master, survey position of the slave) and that point is seen
  // by the master: the plane-induced map, which carries the near ground's parallax between the
  // two gimbals (a shear of b / h across the patch: tens of per cent for a 3 m baseline on an
  // 8 m mast).
  bool master_pixel_of(const core::JointAngles& master, const core::JointAngles& slave,
                       const Eigen::Vector2d& slave_px, TemplateWarp warp,
                       Eigen::Vector2d* out) const {
    const auto u = slave_model->unproject(slave_px);
    if (!u.ok()) return false;
    const Eigen::Vector3d slave_dir = core::nominal_base_from_camera(slave) * u.dir_in_camera;
    Eigen::Vector3d dir = slave_dir;  // in the master base frame
    if (warp == TemplateWarp::kGroundPlane) {
      const double h = n.master_height_above_ground_m;
      const Eigen::Vector3d& c = n.slave_base_m;
      if (!(h > 0) || !(slave_dir.z() < 0)) return false;
      const double t = (-h - c.z()) / slave_dir.z();
      if (!(t > 0) || t > kMaxGuessRangeM) return false;
      dir = c + t * slave_dir;
    }
    const auto p = master_model->project(core::nominal_base_from_camera(master).transpose() * dir);
    if (!p) return false;
    *out = *p;
    return true;
  }

  // d(master px) / d(slave px) at slave pixel `at`.
  bool jacobian(const core::JointAngles& master, const core::JointAngles& slave,
                const Eigen::Vector2d& at, TemplateWarp warp, Eigen::Matrix2d* j) const {
    Eigen::Vector2d a, b, c, e;
    const double h = 2.0;
    if (!master_pixel_of(master, slave, at + Eigen::Vector2d(h, 0), warp, &a) ||
        !master_pixel_of(master, slave, at - Eigen::Vector2d(h, 0), warp, &b) ||
        !master_pixel_of(master, slave, at + Eigen::Vector2d(0, h), warp, &c) ||
        !master_pixel_of(master, slave, at - Eigen::Vector2d(0, h), warp, &e))
      return false;
    j->col(0) = (a - b) / (2 * h);
    j->col(1) = (c - e) / (2 * h);
    return true;
  }

  struct Located {
    bool ok = false, ambiguous = false;
    Eigen::Vector2d found{0, 0};
    double ncc = 0.0, coarse_ncc = 0.0;
  };

  // Finds the master patch at `pixel` (mf: the master image as float) in the slave image (sf),
  // the template warped by `j` (slave px -> master px). `expected`: where the feature should be in
  // the slave image; `radius`: how far it may be (slave px). A second, distinct correlation peak
  // nearly as high as the best (repeated texture: windows, rows of trees) makes the match
  // ambiguous: rejected. A fine peak on its search window's border is returned with ncc 0 (good
  // enough to re-point, not to record).
  Located locate(const cv::Mat& mf, const Eigen::Vector2d& pixel, const Eigen::Matrix2d& j,
                 const cv::Mat& sf, const Eigen::Vector2d& expected, double radius) const {
    Located out;
    // Coarse: slave image reduced to the master's scale, whole image.
    const double scale = std::sqrt(std::abs(j.determinant()));  // master px per slave px
    cv::Mat reduced;
    cv::resize(sf, reduced, cv::Size(), scale, scale, cv::INTER_AREA);
    const double rx = static_cast<double>(reduced.cols) / sf.cols,
                 ry = static_cast<double>(reduced.rows) / sf.rows;
    const int r = o.template_radius_px;
    auto make_template = [&](const Eigen::Matrix2d& lin, int radius, cv::Mat* t) {
      const Eigen::Vector2d off = pixel - lin * Eigen::Vector2d(radius, radius);
      const cv::Matx23d a(lin(0, 0), lin(0, 1), off.x(), lin(1, 0), lin(1, 1), off.y());
      cv::warpAffine(mf, *t, a, cv::Size(2 * radius + 1, 2 * radius + 1),
                     cv::INTER_LINEAR | cv::WARP_INVERSE_MAP, cv::BORDER_REPLICATE);
    };
    Eigen::Matrix2d lin_coarse = j;
    lin_coarse.col(0) /= rx;
    lin_coarse.col(1) /= ry;
    cv::Mat t;
    make_template(lin_coarse, r, &t);
    if (reduced.cols <= t.cols || reduced.rows <= t.rows) return out;
    cv::Mat res;
    cv::matchTemplate(reduced, t, res, cv::TM_CCOEFF_NORMED);
    // Search window: result index = reduced centre - r.
    const cv::Point2d e((expected.x() + 0.5) * rx - 0.5 - r, (expected.y() + 0.5) * ry - 0.5 - r);
    const double rr = std::max(2.0, radius * rx);
    cv::Mat window_mask = cv::Mat::zeros(res.size(), CV_8U);
    cv::circle(window_mask,
               cv::Point(static_cast<int>(std::round(e.x)), static_cast<int>(std::round(e.y))),
               static_cast<int>(std::ceil(rr)), cv::Scalar(255), cv::FILLED);
    double max_v;
    cv::Point max_p;
    cv::minMaxLoc(res, nullptr, &max_v, nullptr, &max_p, window_mask);
    out.coarse_ncc = max_v;
    if (max_v < o.min_coarse_ncc || window_mask.at<std::uint8_t>(max_p) == 0) return out;
    if (has_second_peak(res, window_mask, max_p, max_v)) {
      out.ambiguous = true;
      return out;
    }
    const cv::Point2d cp = subpixel_peak(res, max_p);
    const Eigen::Vector2d coarse((cp.x + r + 0.5) / rx - 0.5, (cp.y + r + 0.5) / ry - 0.5);
    // Fine: slave scale, around the coarse position.
    const int rf = std::min(kMaxFineRadiusPx, static_cast<int>(std::round(r / scale)));
    cv::Mat tf;
    make_template(j, rf, &tf);
    const int x0 = static_cast<int>(std::round(coarse.x())) - rf - kFineSearchPx;
    const int y0 = static_cast<int>(std::round(coarse.y())) - rf - kFineSearchPx;
    const cv::Rect roi(x0, y0, 2 * (rf + kFineSearchPx) + 1, 2 * (rf + kFineSearchPx) + 1);
    out.ok = true;
    if ((roi & cv::Rect(0, 0, sf.cols, sf.rows)) != roi) {
      out.found = coarse;  // near the border: good enough to re-point
      return out;
    }
    cv::matchTemplate(sf(roi), tf, res, cv::TM_CCOEFF_NORMED);
    cv::minMaxLoc(res, nullptr, &max_v, nullptr, &max_p);
    const cv::Point2d fp = subpixel_peak(res, max_p);
    out.found = Eigen::Vector2d(x0 + fp.x + rf, y0 + fp.y + rf);
    out.ncc = on_border(res, max_p) ? 0.0 : max_v;
    return out;
  }

  core::JointAngles centring_joints(const core::JointAngles& slave,
                                    const Eigen::Vector2d& px) const {
    const auto u = slave_model->unproject(px);
    if (!u.ok()) return slave;
    const Eigen::Vector3d dir = core::nominal_base_from_camera(slave) * u.dir_in_camera;
    core::JointAngles j = core::nominal_joints(dir);
    j.pan_rad = slave.pan_rad + core::angle_diff(j.pan_rad, slave.pan_rad);
    return j;
  }
};

PairMeasurer::PairMeasurer(RigDevices& devices, const RigNominal& nominal,
                           const PairsOptions& options)
    : impl_(std::make_shared<Impl>()) {
  devices.check();
  nominal.check();
  impl_->d = &devices;
  impl_->n = nominal;
  impl_->o = options;
  impl_->master_model =
      std::make_unique<core::BrownConradyCamera>(nominal.master_width, nominal.master_height,
                                                 nominal.master_pinhole, nominal.master_distortion);
  impl_->slave_model = std::make_unique<core::BrownConradyCamera>(
      nominal.slave_width, nominal.slave_height, nominal.slave_pinhole, nominal.slave_distortion);
}

double PairMeasurer::now_s() const { return impl_->now_s(); }

const std::vector<std::string>& PairMeasurer::drive_recoveries() const {
  return impl_->recovery_notes;
}

void PairMeasurer::master_to(const core::JointAngles& target, cv::Mat* grey,
                             core::JointAngles* measured) {
  auto& m = *impl_;
  if (!m.slew(m.d->master_pan, m.d->master_tilt, m.d->master_camera, "master", target, grey,
              measured)) {
    throw SessionError("master: grid node pan " + deg(target.pan_rad) + ", tilt " +
                       deg(target.tilt_rad) + " is outside the axes' soft limits");
  }
}

std::optional<Eigen::Vector2d> PairMeasurer::same_direction_pixel(
    const core::JointAngles& from, const Eigen::Vector2d& pixel,
    const core::JointAngles& to) const {
  const auto& m = *impl_;
  const auto u = m.master_model->unproject(pixel);
  if (!u.ok()) return std::nullopt;
  const Eigen::Vector3d in_base = core::nominal_base_from_camera(from) * u.dir_in_camera;
  return m.master_model->project(core::nominal_base_from_camera(to).transpose() * in_base);
}

core::JointAngles PairMeasurer::predict_nominal(const core::JointAngles& master,
                                                const Eigen::Vector2d& pixel) const {
  const auto& m = *impl_;
  const auto u = m.master_model->unproject(pixel);
  const Eigen::Vector3d dir = core::nominal_base_from_camera(master) * u.dir_in_camera;
  double range = m.n.default_range_m;
  if (m.n.master_height_above_ground_m > 0 && dir.z() < -1e-3) {
    const double g = m.n.master_height_above_ground_m / -dir.z();
    if (g < kMaxGuessRangeM) range = g;
  }
  return core::nominal_joints(dir * range - m.n.slave_base_m);
}

std::optional<PairRecord> PairMeasurer::measure(const cv::Mat& master_grey,
                                                const core::JointAngles& master,
                                                const Eigen::Vector2d& pixel,
                                                const core::JointAngles& slave_guess,
                                                std::string* why, cv::Mat* slave_image) {
  auto& m = *impl_;
  const double t0 = m.now_s();
  const Eigen::Vector2d pp(m.n.slave_pinhole.cx, m.n.slave_pinhole.cy);
  core::JointAngles target = slave_guess, measured;
  cv::Mat slave_grey, mf;
  master_grey.convertTo(mf, CV_32F);
  PairRecord rec;
  for (int it = 1; it <= m.o.max_iterations; ++it) {
    if (!m.slew(m.d->slave_pan, m.d->slave_tilt, m.d->slave_camera, "slave", target, &slave_grey,
                &measured)) {
      *why = "slave set-point outside its soft limits";
      return std::nullopt;
    }
    // Both template warps where the slave looks at the ground (the rotation-only one for the far
    // backdrop, the ground-plane one for the near ground); the better fine match decides.
    cv::Mat sf;
    slave_grey.convertTo(sf, CV_32F);
    const double radius = it == 1 ? m.o.first_search_radius_px : m.o.search_radius_px;
    Impl::Located best;
    TemplateWarp best_warp = TemplateWarp::kRotation;
    bool any_map = false, any_ambiguous = false;
    double best_coarse = 0.0;
    for (const TemplateWarp warp : {TemplateWarp::kRotation, TemplateWarp::kGroundPlane}) {
      Eigen::Matrix2d j;
      if (!m.jacobian(master, measured, pp, warp, &j)) continue;
      any_map = true;
      const Impl::Located l = m.locate(mf, pixel, j, sf, pp, radius);
      best_coarse = std::max(best_coarse, l.coarse_ncc);
      any_ambiguous = any_ambiguous || l.ambiguous;
      if (!l.ok) continue;
      const bool better =
          !best.ok || l.ncc > best.ncc || (l.ncc == best.ncc && l.coarse_ncc > best.coarse_ncc);
      if (better) {
        best = l;
        best_warp = warp;
      }
    }
    if (!any_map) {
      *why = "master/slave pixel map not computable (lens model)";
      return std::nullopt;
    }
    if (!best.ok) {
      char b[128];
      std::snprintf(
          b, sizeof b, "%s (best NCC %.2f, pointing %d)",
          any_ambiguous ? "ambiguous match (repeated texture)" : "not found in the slave image",
          best_coarse, it);
      *why = b;
      return std::nullopt;
    }
    const Eigen::Vector2d found = best.found;
    const double ncc = best.ncc;
    const Eigen::Vector2d offset = found - pp;
    if (it == 1) rec.first_offset_px = offset.norm();
    if (offset.norm() < m.o.tolerance_px && ncc > 0) {
      if (ncc < m.o.min_quality) {
        char b[96];
        std::snprintf(b, sizeof b, "match too weak: NCC %.2f < %.2f", ncc, m.o.min_quality);
        *why = b;
        return std::nullopt;
      }
      rec.c.master = master;
      rec.c.master_pixel = pixel;
      rec.c.slave = measured;
      rec.c.slave_offset_px = offset;
      rec.c.zoom = m.n.slave_zoom;
      rec.c.quality = std::clamp(ncc, 1e-3, 1.0);
      rec.warp = best_warp;
      rec.iterations = it;
      rec.seconds = m.now_s() - t0;
      if (slave_image != nullptr) *slave_image = slave_grey;
      return rec;
    }
    target = m.centring_joints(measured, found);
  }
  *why = "offset still above " + std::to_string(m.o.tolerance_px) + " px after " +
         std::to_string(m.o.max_iterations) + " pointings";
  return std::nullopt;
}

int PairMeasurer::link_nodes(const std::vector<NodeImage>& images, std::vector<PairRecord>* pairs) {
  const auto& m = *impl_;
  const int r = m.o.template_radius_px;
  const double search = m.o.link_search_radius_px;
  const size_t primary = pairs->size();
  int linked = 0;
  std::map<int, const NodeImage*> by_node;
  for (const auto& im : images) by_node[im.node] = &im;
  for (size_t k = 0; k < primary; ++k) {
    (*pairs)[k].c.point_id = static_cast<int>(k);
    // A copy: the push_back below may reallocate the vector (a reference would dangle).
    const PairRecord p = (*pairs)[k];
    const NodeImage* src = by_node.at(p.node);
    const auto u = m.master_model->unproject(p.c.master_pixel);
    if (!u.ok()) continue;
    const Eigen::Vector3d dir = core::nominal_base_from_camera(src->master) * u.dir_in_camera;
    for (const auto& dst : images) {
      if (dst.node == p.node) continue;
      auto to_src = [&](const Eigen::Vector2d& q, Eigen::Vector2d* out) {
        const auto v = m.master_model->unproject(q);
        if (!v.ok()) return false;
        const Eigen::Vector3d d = core::nominal_base_from_camera(src->master).transpose() *
                                  (core::nominal_base_from_camera(dst.master) * v.dir_in_camera);
        const auto px = m.master_model->project(d);
        if (!px) return false;
        *out = *px;
        return true;
      };
      const auto q =
          m.master_model->project(core::nominal_base_from_camera(dst.master).transpose() * dir);
      if (!q) continue;
      const double margin = r + search + 2;
      if (q->x() < margin || q->y() < margin || q->x() > dst.grey.cols - 1 - margin ||
          q->y() > dst.grey.rows - 1 - margin)
        continue;
      Eigen::Vector2d a, b, c, e;
      if (!to_src(*q + Eigen::Vector2d(2, 0), &a) || !to_src(*q - Eigen::Vector2d(2, 0), &b) ||
          !to_src(*q + Eigen::Vector2d(0, 2), &c) || !to_src(*q - Eigen::Vector2d(0, 2), &e))
        continue;
      Eigen::Matrix2d j;
      j.col(0) = (a - b) / 4.0;
      j.col(1) = (c - e) / 4.0;
      cv::Mat sf, df, t;
      src->grey.convertTo(sf, CV_32F);
      dst.grey.convertTo(df, CV_32F);
      const Eigen::Vector2d off = p.c.master_pixel - j * Eigen::Vector2d(r, r);
      cv::warpAffine(sf, t, cv::Matx23d(j(0, 0), j(0, 1), off.x(), j(1, 0), j(1, 1), off.y()),
                     cv::Size(2 * r + 1, 2 * r + 1), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP,
                     cv::BORDER_REPLICATE);
      const int s = static_cast<int>(search);
      const cv::Rect roi(static_cast<int>(std::round(q->x())) - r - s,
                         static_cast<int>(std::round(q->y())) - r - s, 2 * (r + s) + 1,
                         2 * (r + s) + 1);
      cv::Mat res;
      cv::matchTemplate(df(roi), t, res, cv::TM_CCOEFF_NORMED);
      double best;
      cv::Point at;
      cv::minMaxLoc(res, nullptr, &best, nullptr, &at);
      if (best < m.o.min_quality) continue;
      if (has_second_peak(res, cv::Mat(), at, best)) continue;
      if (on_border(res, at)) continue;
      const cv::Point2d sp = subpixel_peak(res, at);
      PairRecord l = p;
      l.node = dst.node;
      l.c.master = dst.master;
      l.c.master_pixel = Eigen::Vector2d(roi.x + sp.x + r, roi.y + sp.y + r);
      l.c.quality = std::min(p.c.quality, best);
      l.iterations = 0;
      l.first_offset_px = 0;
      l.seconds = 0;
      pairs->push_back(l);
      ++linked;
    }
  }
  return linked;
}

// ---- files -----------------------------------------------------------------------------------

nlohmann::json pairs_to_json(const std::vector<PairRecord>& pairs, const RigNominal& nominal,
                             const core::LutGrid& g,
                             const std::vector<LandmarkSighting>& landmarks) {
  nlohmann::json list = nlohmann::json::array();
  for (const auto& p : pairs) {
    nlohmann::json j = correspondence_json(p.c);
    j.update({{"node", p.node},
              {"quality", p.c.quality},
              {"point_id", p.c.point_id},
              {"iterations", p.iterations},
              {"warp", p.warp == TemplateWarp::kGroundPlane ? "ground_plane" : "rotation"},
              {"picked", p.operator_added ? "operator" : "detector"},
              {"first_offset_px", p.first_offset_px},
              {"seconds", p.seconds}});
    list.push_back(std::move(j));
  }
  nlohmann::json sighted = nlohmann::json::array();
  for (const auto& l : landmarks) {
    nlohmann::json j = {{"enu_m", {l.enu_m.x(), l.enu_m.y(), l.enu_m.z()}},
                        {"master", joints_json(l.master)},
                        {"master_pixel", {l.pixel.x(), l.pixel.y()}}};
    if (l.slave) j["slave"] = joints_json(*l.slave);
    sighted.push_back(j);
  }
  return {{"format", "ptztrack-calibration-pairs"},
          {"version", 1},
          {"created_utc", utc_now_iso8601()},
          {"rig", nominal.to_json()},
          {"grid",
           {{"pan_min_rad", g.pan_min_rad},
            {"pan_step_rad", g.pan_step_rad},
            {"pan_count", g.pan_count},
            {"tilt_min_rad", g.tilt_min_rad},
            {"tilt_step_rad", g.tilt_step_rad},
            {"tilt_count", g.tilt_count}}},
          {"pairs", list},
          {"landmarks", sighted}};
}

PairsFile read_pairs_file(const std::string& path) {
  const nlohmann::json doc = read_json_file(path);
  const JsonReader rd(path);
  PairsFile f;
  if (rd.string_or(doc, "format", "", "") != "ptztrack-calibration-pairs")
    rd.fail("format", "not ptztrack-calibration-pairs");
  if (rd.integer_or(doc, "version", "", 0) > 1) rd.fail("version", "newer than 1");
  f.nominal = RigNominal::from_json(rd.at(doc, "rig", ""), path);
  f.grid = rd.grid(rd.at(doc, "grid", ""), "grid.");
  const nlohmann::json& pairs = rd.array(doc, "pairs", "");
  for (size_t k = 0; k < pairs.size(); ++k) {
    const nlohmann::json& p = pairs[k];
    const std::string at = "pairs[" + std::to_string(k) + "].";
    PairRecord r;
    r.c = rd.correspondence(p, at);
    r.node = rd.integer_or(p, "node", at, 0);
    if (r.node < 0 || r.node >= f.grid.node_count()) {
      rd.fail(at + "node", std::to_string(r.node) + " is not a node of the grid (0.." +
                               std::to_string(f.grid.node_count() - 1) + ")");
    }
    r.c.zoom = rd.num_or(p, "zoom", at, 0.0);
    r.c.quality = rd.num_or(p, "quality", at, 1.0);
    if (!(r.c.quality > 0.0 && r.c.quality <= 1.0)) rd.fail(at + "quality", "not in (0, 1]");
    r.c.point_id = rd.integer_or(p, "point_id", at, -1);
    if (r.c.point_id < -1) rd.fail(at + "point_id", "below -1");
    r.iterations = rd.integer_or(p, "iterations", at, 0);
    if (r.iterations < 0) rd.fail(at + "iterations", "negative");
    const std::string warp = rd.string_or(p, "warp", at, "rotation");
    if (warp != "rotation" && warp != "ground_plane")
      rd.fail(at + "warp", "'" + warp + "' is not rotation or ground_plane");
    r.warp = warp == "ground_plane" ? TemplateWarp::kGroundPlane : TemplateWarp::kRotation;
    const std::string picked = rd.string_or(p, "picked", at, "detector");
    if (picked != "detector" && picked != "operator")
      rd.fail(at + "picked", "'" + picked + "' is not detector or operator");
    r.operator_added = picked == "operator";
    r.first_offset_px = rd.num_or(p, "first_offset_px", at, 0.0);
    if (!(r.first_offset_px >= 0.0 && r.first_offset_px <= JsonReader::kMaxPixel)) {
      rd.fail(at + "first_offset_px", "not in [0, 1e6] px");
    }
    r.seconds = rd.num_or(p, "seconds", at, 0.0);
    if (!(r.seconds >= 0.0)) rd.fail(at + "seconds", "negative");
    f.pairs.push_back(r);
  }
  if (doc.contains("landmarks")) {
    const nlohmann::json& landmarks = rd.array(doc, "landmarks", "");
    for (size_t k = 0; k < landmarks.size(); ++k) {
      const nlohmann::json& l = landmarks[k];
      const std::string at = "landmarks[" + std::to_string(k) + "].";
      LandmarkSighting s;
      s.enu_m = rd.vec3(l, "enu_m", at);
      if (!(s.enu_m.cwiseAbs().maxCoeff() <= 1e6)) rd.fail(at + "enu_m", "beyond 1000 km");
      s.master = rd.joints(l, "master", at);
      s.pixel = rd.vec2(l, "master_pixel", at);
      if (l.contains("slave")) s.slave = rd.joints(l, "slave", at);
      f.landmarks.push_back(s);
    }
  }
  return f;
}

// ---- the session -------------------------------------------------------------------------------

PairsResult run_pairs_session(RigDevices& devices, const RigNominal& nominal, const PairsOptions& o,
                              FeatureReviewer* reviewer) {
  o.check();
  PairMeasurer measurer(devices, nominal, o);
  ensure_directory(o.out_dir);
  const auto wall0 = std::chrono::steady_clock::now();
  PairsResult result;
  const double t0 = measurer.now_s();
  std::vector<double> corr_pan, corr_tilt;  // running model correction (measured - nominal)
  // First slave pointing for a master pixel: the nominal model plus the running correction.
  auto first_guess = [&](const core::JointAngles& master, const Eigen::Vector2d& pixel) {
    core::JointAngles guess = measurer.predict_nominal(master, pixel);
    guess.pan_rad += median(corr_pan);
    guess.tilt_rad += median(corr_tilt);
    return guess;
  };
  std::vector<NodeImage> node_images;
  int nodes_done = 0;
  int reviewed = 0, review_dropped = 0, review_added = 0, review_skipped = 0;
  std::string review_stop;  // why the operator's review ended the grid, if it did
  std::vector<int> order;
  for (int j = 0; j < o.grid.tilt_count; ++j) {
    for (int i = 0; i < o.grid.pan_count; ++i) {
      const int ii = (j % 2 == 0) ? i : o.grid.pan_count - 1 - i;  // serpentine
      order.push_back(o.grid.index(ii, j));
    }
  }
  for (int node : order) {
    if (o.max_nodes > 0 && nodes_done >= o.max_nodes) break;
    ++nodes_done;
    const int i = node % o.grid.pan_count, j = node / o.grid.pan_count;
    const core::JointAngles target{o.grid.pan_of(i), o.grid.tilt_of(j)};
    cv::Mat grey;
    core::JointAngles master;
    measurer.master_to(target, &grey, &master);
    node_images.push_back({node, master, grey});
    FeatureReviewRequest request;
    request.node = node;
    request.master = master;
    request.grey = grey;
    request.candidates = pick_features(grey, o);
    request.template_radius_px = o.template_radius_px;
    request.min_texture_stddev = o.min_texture_stddev;
    if (nodes_done == 1) {
      cv::imwrite(o.out_dir + "/first_node_features.png", draw_candidates(request));
    }
    std::vector<ReviewedFeature> features;
    for (const auto& c : request.candidates) features.push_back({c, false});
    if (reviewer != nullptr) {
      const FeatureReview review = reviewer->review(request);
      ++reviewed;
      review_dropped += review.dropped;
      if (review.stop) {
        review_stop = review.note + " at node " + std::to_string(node);
        result.warnings.push_back("manual: " + review_stop + "; nodes after it not visited");
        break;
      }
      if (review.skip_node) {
        ++review_skipped;
        result.warnings.push_back("node " + std::to_string(node) + ": skipped by the operator");
        continue;
      }
      features = review.features;
      for (const auto& f : features) review_added += f.operator_added ? 1 : 0;
    }
    if (static_cast<int>(features.size()) < o.features_per_node) {
      result.warnings.push_back("node " + std::to_string(node) + " (pan " + deg(target.pan_rad) +
                                ", tilt " + deg(target.tilt_rad) + "): only " +
                                std::to_string(features.size()) + " textured features");
    }
    // Visit in rows, serpentine, to keep slave slews short.
    std::sort(features.begin(), features.end(), [&](const auto& fa, const auto& fb) {
      const Eigen::Vector2d &a = fa.pixel, &b = fb.pixel;
      const int ra = static_cast<int>(a.y() / (grey.rows / o.cells_y));
      const int rb = static_cast<int>(b.y() / (grey.rows / o.cells_y));
      if (ra != rb) return ra < rb;
      return (ra % 2 == 0) ? a.x() < b.x() : a.x() > b.x();
    });
    for (const auto& reviewed_feature : features) {
      const Eigen::Vector2d& f = reviewed_feature.pixel;
      ++result.features_tried;
      const core::JointAngles nominal_guess = measurer.predict_nominal(master, f);
      const core::JointAngles guess = first_guess(master, f);
      std::string why;
      auto rec = measurer.measure(grey, master, f, guess, &why);
      if (!rec) {
        ++result.features_rejected;
        char b[64];
        std::snprintf(b, sizeof b, " pixel (%.0f, %.0f): ", f.x(), f.y());
        result.warnings.push_back("node " + std::to_string(node) + b + why);
        continue;
      }
      rec->node = node;
      rec->operator_added = reviewed_feature.operator_added;
      const core::JointAngles centred =
          centred_slave_joints(rec->c, nominal.slave_pinhole.fx, OffsetUse::kFold);
      corr_pan.push_back(core::angle_diff(centred.pan_rad, nominal_guess.pan_rad));
      corr_tilt.push_back(centred.tilt_rad - nominal_guess.tilt_rad);
      if (corr_pan.size() > kCorrectionWindow) {
        corr_pan.erase(corr_pan.begin());
        corr_tilt.erase(corr_tilt.begin());
      }
      result.pairs.push_back(*rec);
    }
  }
  // Surveyed landmarks: the master looks, the pixel is given or picked, the slave is measured.
  int landmarks_clicked_in_slave = 0;
  for (size_t k = 0; k < o.landmarks.size(); ++k) {
    const LandmarkTarget& target = o.landmarks[k];
    const std::string name = "landmark " + std::to_string(k + 1);
    // The operator's click in one view (master: template rules of an added feature).
    auto pick = [&](LandmarkView view, const core::JointAngles& joints, const cv::Mat& image) {
      LandmarkPickRequest r;
      r.index = static_cast<int>(k + 1);
      r.view = view;
      r.enu_m = target.enu_m;
      r.joints = joints;
      r.grey = image;
      r.template_radius_px = o.template_radius_px;
      r.min_texture_stddev = o.min_texture_stddev;
      return reviewer->pick_landmark(r);
    };
    cv::Mat grey;
    core::JointAngles master;
    measurer.master_to(target.master, &grey, &master);
    std::optional<Eigen::Vector2d> pixel = target.pixel;
    if (!pixel && reviewer != nullptr) pixel = pick(LandmarkView::kMaster, master, grey);
    if (!pixel) {
      result.warnings.push_back(name + ": no master pixel (given or picked); not sighted");
      continue;
    }
    std::string why;
    cv::Mat slave_grey;
    const auto rec =
        measurer.measure(grey, master, *pixel, first_guess(master, *pixel), &why, &slave_grey);
    if (!rec) {
      result.warnings.push_back(name + ": the slave did not find it: " + why);
      continue;
    }
    Correspondence sighted = rec->c;
    if (reviewer != nullptr) {
      // The operator places the mark in the slave's zoomed image (finer than the master click).
      if (const auto click = pick(LandmarkView::kSlave, rec->c.slave, slave_grey)) {
        sighted.slave_offset_px =
            *click - Eigen::Vector2d(nominal.slave_pinhole.cx, nominal.slave_pinhole.cy);
        ++landmarks_clicked_in_slave;
      }
    }
    LandmarkSighting sighting;
    sighting.enu_m = target.enu_m;
    sighting.master = master;
    sighting.pixel = *pixel;
    sighting.slave = centred_slave_joints(sighted, nominal.slave_pinhole.fx, OffsetUse::kFold);
    result.landmarks.push_back(sighting);
  }
  result.total_seconds = measurer.now_s() - t0;
  for (const auto& note : measurer.drive_recoveries()) result.warnings.push_back(note);
  const size_t primary = result.pairs.size();
  if (o.link_nodes) result.linked = measurer.link_nodes(node_images, &result.pairs);
  result.compute_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  if (result.pairs.empty() && result.features_tried == 0 && reviewed == 0) {
    throw SessionError("pairs: no textured features found in any master image (" +
                       std::to_string(nodes_done) + " nodes)");
  }
  if (primary < 4) {
    throw SessionError("pairs: only " + std::to_string(primary) + " correspondences of " +
                       std::to_string(result.features_tried) + " features (at least 4 needed)" +
                       (result.warnings.empty() ? "" : "; last: " + result.warnings.back()));
  }
  result.seconds_per_correspondence = result.total_seconds / static_cast<double>(primary);

  // ---- report and plots
  std::vector<double> iters, first, final_off, quality;
  int ground_plane_warps = 0;
  for (size_t k = 0; k < primary; ++k) {
    const auto& p = result.pairs[k];
    if (p.warp == TemplateWarp::kGroundPlane) ++ground_plane_warps;
    iters.push_back(p.iterations);
    first.push_back(p.first_offset_px);
    final_off.push_back(p.c.slave_offset_px.norm());
    quality.push_back(p.c.quality);
  }
  auto mean = [](const std::vector<double>& v) {
    double s = 0;
    for (double x : v) s += x;
    return v.empty() ? 0.0 : s / v.size();
  };
  result.report = {
      {"session", "pairs"},
      {"created_utc", utc_now_iso8601()},
      {"rig", nominal.rig_name},
      {"nodes", nodes_done},
      {"features_tried", result.features_tried},
      {"features_rejected", result.features_rejected},
      {"correspondences", primary},
      {"linked_observations", result.linked},
      {"landmarks_given", o.landmarks.size()},
      {"landmarks_sighted", result.landmarks.size()},
      {"landmarks_placed_in_slave_image", landmarks_clicked_in_slave},
      {"ground_plane_warps", ground_plane_warps},
      {"records", result.pairs.size()},
      {"seconds_total", result.total_seconds},
      {"seconds_per_correspondence", result.seconds_per_correspondence},
      {"seconds_goal", 2.0},
      {"compute_seconds", result.compute_seconds},
      {"drive_recoveries", measurer.drive_recoveries().size()},
      {"iterations_mean", mean(iters)},
      {"iterations_max", iters.empty() ? 0.0 : *std::max_element(iters.begin(), iters.end())},
      {"first_offset_px_median", median(first)},
      {"final_offset_px_mean", mean(final_off)},
      {"quality_mean", mean(quality)},
      {"tolerance_px", o.tolerance_px},
      {"warnings", result.warnings},
      {"outputs",
       {"pairs.json", "report.json", "master_pixels.png", "offsets.png",
        "first_node_features.png"}}};
  if (reviewer != nullptr) {
    result.report["manual"] = {
        {"nodes_reviewed", reviewed},
        {"candidates_dropped", review_dropped},
        {"pixels_added", review_added},
        {"nodes_skipped", review_skipped},
        {"ended", review_stop.empty() ? nlohmann::json(nullptr) : nlohmann::json(review_stop)}};
  }
  {
    Plot p = master_image_plot(
        "Correspondences over the master image",
        std::to_string(result.pairs.size()) + " pairs at " + std::to_string(nodes_done) + " nodes",
        nominal.master_width, nominal.master_height);
    PlotSeries s;
    for (const auto& r : result.pairs) {
      s.x.push_back(r.c.master_pixel.x());
      s.y.push_back(r.c.master_pixel.y());
    }
    p.series.push_back(s);
    p.save_png(o.out_dir + "/master_pixels.png");
  }
  {
    Plot p;
    p.title = "Slave offset: after the model's first pointing vs recorded";
    p.x_label = "correspondence";
    p.y_label = "|offset| from the slave principal point (px)";
    PlotSeries a, b;
    a.label = "first pointing";
    b.label = "recorded (residual)";
    b.colour = 1;
    for (size_t k = 0; k < primary; ++k) {
      a.x.push_back(k);
      a.y.push_back(first[k]);
      b.x.push_back(k);
      b.y.push_back(final_off[k]);
    }
    p.series = {a, b};
    p.save_png(o.out_dir + "/offsets.png");
  }
  write_json_atomic(o.out_dir + "/pairs.json",
                    pairs_to_json(result.pairs, nominal, o.grid, result.landmarks));
  write_json_atomic(o.out_dir + "/report.json", result.report);
  return result;
}

}  // namespace ptz::calibration
