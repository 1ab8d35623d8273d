// Slave locator accuracy on the full-size static_master sequence, measured exactly as the
// benchmark does (bench/tracking_tracker.cpp, slave_locator.rms_offset_err_slave_px): templates
// from the default detector with its background estimate, slave views (640x480, 5 deg) of every
// detected target on every 6th frame after the warm-up, pointing errors uniform in +-0.4 deg per
// axis (same seed), a failed location counted with the boresight's error. Goal: RMS <= 1 slave px.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <opencv2/imgproc.hpp>

#include "sim/sequence/synthetic_sequence.hpp"
#include "tracking/detector.hpp"
#include "tracking/slave_locator.hpp"

namespace ptz::tracking {
namespace {

constexpr double kSlaveErrorMaxRad = core::deg_to_rad(0.4);
constexpr int kSlaveViewStride = 6;
constexpr double kMatchSlackPx = 4.0;

TEST(SlaveLocatorOnSequence, BenchmarkRmsAtMostOnePixel) {
  const sim::SequenceSpec spec = sim::standard_sequence("static_master");
  const sim::SyntheticSequence seq(spec);
  const core::CameraModel& master = seq.camera();
  Detector detector(master, {spec.width, spec.height}, PixelFormat::kMono8, DetectorOptions{});
  const SlaveLocator locator(SlaveLocatorOptions{});
  cv::RNG rng(0x51A7E);
  double sum2 = 0.0, worst = 0.0;
  int n = 0, failed = 0;
  cv::Mat mask_full;
  for (int i = 0; i < spec.frames; ++i) {
    const sim::SequenceFrame f = seq.frame(i);
    const auto& dets = detector.process({f.image, PixelFormat::kMono8, f.time_ns, f.world_from_camera});
    if (i < spec.warmup_frames || (i - spec.warmup_frames) % kSlaveViewStride != 0) continue;
    cv::resize(detector.blob_mask(), mask_full, f.image.size(), 0, 0, cv::INTER_NEAREST);
    cv::Mat background;
    detector.background_full(&background);
    for (const sim::TruthTarget& t : f.targets) {
      if (!t.visible) continue;
      const Detection* best = nullptr;
      const double radius = 0.5 * std::max(t.box_px.width, t.box_px.height) + kMatchSlackPx;
      for (const auto& d : dets) {
        if ((d.centroid_px - t.centre_px).norm() <= radius &&
            (best == nullptr || d.area_px > best->area_px)) {
          best = &d;
        }
      }
      if (best == nullptr) continue;
      const TargetTemplate tpl =
          make_target_template(f.image, mask_full, best->box_px, master.pinhole().fx, background);
      const double ex = rng.uniform(-kSlaveErrorMaxRad, kSlaveErrorMaxRad);
      const double ey = rng.uniform(-kSlaveErrorMaxRad, kSlaveErrorMaxRad);
      const sim::SlaveView v = seq.slave_view(i, t.id, ex, ey);
      if (!v.target_visible) continue;
      const SlaveLocation loc = locator.locate(v.image, seq.slave_camera(), tpl, v.boresight_px);
      const Eigen::Vector2d est = loc.ok() ? loc.pixel : v.boresight_px;
      const double e = (est - v.target_px).norm();
      if (std::getenv("PTZ_LOCATOR_VERBOSE") != nullptr) {
        std::printf("frame %d target %d err %.3f px (%+.3f, %+.3f) %s conf %.3f det box %.0f,%.0f "
                    "%.0fx%.0f truth box %d,%d %dx%d sil %dx%d\n",
                    i, t.id, e, est.x() - v.target_px.x(), est.y() - v.target_px.y(),
                    to_string(loc.status), loc.confidence, best->box_px.x, best->box_px.y,
                    best->box_px.width, best->box_px.height, t.box_px.x, t.box_px.y,
                    t.box_px.width, t.box_px.height, loc.silhouette_rect.width,
                    loc.silhouette_rect.height);
      }
      failed += loc.ok() ? 0 : 1;
      worst = std::max(worst, e);
      sum2 += e * e;
      ++n;
    }
  }
  ASSERT_GT(n, 20);
  const double rms = std::sqrt(sum2 / n);
  std::printf("slave locator: rms %.3f px over %d views (worst %.2f px, %d failed)\n", rms, n, worst,
              failed);
  EXPECT_LE(rms, 1.0);
}

}  // namespace
}  // namespace ptz::tracking
