#include "calibration/zoom_session.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>

#include "calibration/intrinsics_session.hpp"
#include "calibration/plot.hpp"
#include "calibration/session_common.hpp"
#include "calibration/zoom_lens_file.hpp"

namespace ptz::calibration {
namespace {

std::string step_dir(const std::string& out, const char* kind, double enc) {
  char b[64];
  std::snprintf(b, sizeof b, "/%s_%g", kind, enc);
  return out + b;
}

IntrinsicsResult calibrate_step(const ZoomSessionOptions& o,
                                const std::pair<double, std::string>& s, const char* kind) {
  IntrinsicsOptions io;
  io.images_dir = s.second;
  io.board_cols = o.board_cols;
  io.board_rows = o.board_rows;
  io.square_size = o.square_size;
  io.out_dir = step_dir(o.out_dir, kind, s.first);
  try {
    return run_intrinsics_session(io);
  } catch (const SessionError& e) {
    char b[64];
    std::snprintf(b, sizeof b, "zoom %s %g: ", kind, s.first);
    throw SessionError(b + std::string(e.what()));
  }
}

}  // namespace

void ZoomSessionOptions::check() const {
  if (out_dir.empty()) throw SessionError("zoom: --out is required");
  if (steps.size() < 2) {
    throw SessionError("zoom: " + std::to_string(steps.size()) +
                       " --step given, at least 2 zoom steps are needed for a zoom lens model");
  }
}

ZoomSessionResult run_zoom_session(const ZoomSessionOptions& o) {
  o.check();
  ensure_directory(o.out_dir);
  std::vector<std::pair<double, std::string>> steps = o.steps;
  std::sort(steps.begin(), steps.end());
  std::vector<core::ZoomStep> zs;
  nlohmann::json fitted = nlohmann::json::array();
  int width = 0, height = 0;
  for (const auto& s : steps) {
    const IntrinsicsResult r = calibrate_step(o, s, "step");
    if (width == 0) width = r.width, height = r.height;
    if (r.width != width || r.height != height) {
      throw SessionError("zoom: step " + std::to_string(s.first) +
                         ": image size differs from the first step's");
    }
    core::ZoomStep z;
    z.zoom_encoder = s.first;
    z.pinhole = r.pinhole();
    z.distortion = r.distortion();
    zs.push_back(z);
    fitted.push_back({{"zoom_encoder", s.first},
                      {"fx", z.pinhole.fx},
                      {"fy", z.pinhole.fy},
                      {"cx", z.pinhole.cx},
                      {"cy", z.pinhole.cy},
                      {"rms_px", r.rms_px},
                      {"sigma", r.report["sigma"]},
                      {"views_used", r.report["views_used"]}});
  }
  ZoomSessionResult res;
  try {
    res.lens = std::make_shared<core::ZoomLens>(width, height, zs);
  } catch (const std::invalid_argument& e) {
    throw SessionError(std::string("zoom: the steps do not make a zoom lens model: ") + e.what());
  }
  nlohmann::json held = nlohmann::json::array();
  std::vector<double> hx, hfx;
  for (const auto& s : o.holdout) {
    const IntrinsicsResult r = calibrate_step(o, s, "holdout");
    const auto zi = res.lens->intrinsics_at(s.first);
    const core::Pinhole& m = zi->pinhole;
    const core::Pinhole meas = r.pinhole();
    // Reprojection of the held-out views with the interpolated model (pose re-estimated per view).
    cv::Mat k = (cv::Mat_<double>(3, 3) << m.fx, m.skew, m.cx, 0, m.fy, m.cy, 0, 0, 1);
    cv::Mat d = (cv::Mat_<double>(1, 5) << zi->distortion.k1, zi->distortion.k2, zi->distortion.p1,
                 zi->distortion.p2, zi->distortion.k3);
    double s2 = 0;
    size_t n = 0;
    for (size_t v = 0; v < r.image_points.size(); ++v) {
      cv::Mat rvec, tvec;
      cv::solvePnP(r.object_points[v], r.image_points[v], k, d, rvec, tvec);
      std::vector<cv::Point2f> proj;
      cv::projectPoints(r.object_points[v], rvec, tvec, k, d, proj);
      for (size_t i = 0; i < proj.size(); ++i) {
        const cv::Point2f e = proj[i] - r.image_points[v][i];
        s2 += e.dot(e);
        ++n;
      }
    }
    const double rms = n ? std::sqrt(s2 / n) : 0.0;
    held.push_back(
        {{"zoom_encoder", s.first},
         {"model", {{"fx", m.fx}, {"fy", m.fy}, {"cx", m.cx}, {"cy", m.cy}}},
         {"measured", {{"fx", meas.fx}, {"fy", meas.fy}, {"cx", meas.cx}, {"cy", meas.cy}}},
         {"fx_error_fraction", m.fx / meas.fx - 1.0},
         {"fy_error_fraction", m.fy / meas.fy - 1.0},
         {"principal_point_error_px", std::hypot(m.cx - meas.cx, m.cy - meas.cy)},
         {"reprojection_rms_px", rms},
         {"own_calibration_rms_px", r.rms_px},
         {"clamped", zi->clamped}});
    hx.push_back(s.first);
    hfx.push_back(meas.fx);
  }
  const nlohmann::json lens_json = zoom_lens_to_json(*res.lens);
  res.report = {{"session", "zoom"},
                {"created_utc", utc_now_iso8601()},
                {"steps", fitted},
                {"held_out", held},
                {"zoom_lens", "zoom_lens.json"},
                {"outputs", {"zoom_lens.json", "report.json", "zoom.png"}}};
  {
    Plot p;
    p.title = "Zoom lens: focal length against the zoom encoder";
    p.x_label = "zoom encoder";
    p.y_label = "fx (px)";
    PlotSeries model, st, ho;
    model.label = "model (PCHIP in log f)";
    model.line = true;
    const double z0 = res.lens->min_zoom_encoder(), z1 = res.lens->max_zoom_encoder();
    for (int i = 0; i <= 100; ++i) {
      const double z = z0 + (z1 - z0) * i / 100.0;
      model.x.push_back(z);
      model.y.push_back(res.lens->intrinsics_at(z)->pinhole.fx);
    }
    st.label = "calibrated steps";
    st.colour = 1;
    for (const auto& z : zs) {
      st.x.push_back(z.zoom_encoder);
      st.y.push_back(z.pinhole.fx);
    }
    ho.label = "held-out steps (measured)";
    ho.colour = 2;
    ho.x = hx, ho.y = hfx;
    p.series = {model, st, ho};
    p.save_png(o.out_dir + "/zoom.png");
  }
  write_json_atomic(o.out_dir + "/zoom_lens.json", lens_json);
  write_json_atomic(o.out_dir + "/report.json", res.report);
  return res;
}

}  // namespace ptz::calibration
