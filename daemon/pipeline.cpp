#include "daemon/pipeline.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

#include "core/angles.hpp"

namespace ptz::daemon {
namespace {

constexpr double kNsPerS = 1e9;
// Range assumed for the expected slave pixel before the first triangulation: far away.
constexpr double kFarRangeM = 1e4;
constexpr const char* kProfileEnv = "PTZ_MASTER_VISION_PROFILE";

std::string profile_path_from_env() {
  const char* path = std::getenv(kProfileEnv);
  return path != nullptr ? std::string(path) : std::string();
}

tracking::DetectorOptions with_stage_profile(tracking::DetectorOptions options, bool on) {
  options.measure_stage_cpu = options.measure_stage_cpu || on;
  return options;
}

}  // namespace

void PipelineOptions::check() const {
  detector.check();
  tracker.check();
  selection.check();
  locator.check();
  master_region.check();
  pointing.check("pipeline.pointing");
  triangulation.check();
  if (!(slave_locate_sigma_px > 0.0)) {
    throw std::invalid_argument("pipeline.slave_locate_sigma_px: must be > 0");
  }
  if (!(encoder_sigma_rad >= 0.0)) throw std::invalid_argument("pipeline.encoder_sigma: must be >= 0");
  if (feedback_max_master_misses < 0) {
    throw std::invalid_argument("pipeline.feedback_max_master_misses: must be >= 0");
  }
  cross_view.check();
  if (!(master_match_sigma_px > 0.0) || !(master_centroid_sigma_px > 0.0)) {
    throw std::invalid_argument("pipeline.master_match_sigma_px / master_centroid_sigma_px: must be > 0");
  }
  if (!(timestamp_sigma_s >= 0.0)) throw std::invalid_argument("pipeline.timestamp_sigma_s: must be >= 0");
  if (!(epipolar_gate_sigmas > 0.0)) throw std::invalid_argument("pipeline.epipolar_gate_sigmas: must be > 0");
  if (!(pair_max_dt_s >= 0.0)) throw std::invalid_argument("pipeline.pair_max_dt_s: must be >= 0");
  if (!(range_max_age_s > 0.0)) throw std::invalid_argument("pipeline.range_max_age_s: must be > 0");
  if (!(zoom_size_smoothing_s >= 0.0)) {
    throw std::invalid_argument("pipeline.zoom_size_smoothing_s: must be >= 0");
  }
}

// The pointing map as the controller needs it: a world direction (and range) becomes a master pixel
// at the master's latest pose, then a pointing-map query. No allocation.
class TrackingPipeline::Aim final : public control::SlaveAim {
 public:
  explicit Aim(const TrackingPipeline& pipeline) : p_(pipeline) {}
  void set_range_sigma(double sigma_m) { range_sigma_m_ = sigma_m; }
  bool slave_joints_for(const core::AzEl& target, double range_m,
                        core::JointAngles* slave_joints) const override {
    const PipelineModels& m = p_.models_;
    const Eigen::Isometry3d world_from_master =
        m.master_gimbal.world_from_camera(p_.last_master_joints_);
    const Eigen::Vector3d dir_in_world =
        core::direction_from_az_el(target.azimuth_rad, target.elevation_rad);
    const auto pixel = m.master_camera->project(world_from_master.rotation().transpose() * dir_in_world);
    if (!pixel) return false;
    core::PointingQuery query;
    query.master = p_.last_master_joints_;
    query.master_pixel = *pixel;
    query.slave_current = p_.last_slave_joints_;
    if (std::isfinite(range_m) && range_m > 0.0) {
      query.range = core::RangeEstimate{range_m, range_sigma_m_};
    }
    const core::PointingResult result = m.pointing_map->query(query);
    if (!result.usable()) return false;
    *slave_joints = result.slave;
    return true;
  }

 private:
  // Joint angles read here are written by the control thread itself (on_*_joints).
  const TrackingPipeline& p_;
  double range_sigma_m_ = 0.0;
};

TrackingPipeline::TrackingPipeline(PipelineModels models, const PipelineOptions& options,
                                   cv::Size master_size, tracking::PixelFormat master_format)
    : models_(std::move(models)),
      options_(options),
      master_poses_(models_.master_gimbal),
      slave_poses_(models_.slave_gimbal),
      profile_path_(profile_path_from_env()),
      detector_(*models_.master_camera, master_size, master_format,
                with_stage_profile(options.detector, !profile_path_.empty())),
      master_format_(master_format),
      locator_(options.locator),
      controller_(options.pointing),
      aim_(std::make_unique<Aim>(*this)),
      tracker_(options.tracker),
      selector_(options.selection),
      range_gate_(options.range_gate) {
  if (!models_.master_camera || !models_.slave_camera || !models_.pointing_map) {
    throw std::invalid_argument("pipeline: master camera, slave camera and pointing map are required");
  }
  options_.check();
  if (!profile_path_.empty()) profile_.reserve(kProfileRows);
}

TrackingPipeline::~TrackingPipeline() {
  if (!profile_path_.empty()) write_profile();
}

void TrackingPipeline::write_profile() const {
  std::FILE* out = std::fopen(profile_path_.c_str(), "w");
  if (out == nullptr) {
    std::fprintf(stderr, "%s: cannot write %s\n", kProfileEnv, profile_path_.c_str());
    return;
  }
  std::fprintf(out,
               "exposure_ns,maps_rebuilt,input_us,maps_us,warp_us,model_us,labels_us,cleanup_us,"
               "blobs_us,detect_us,snapshot_us,track_us,total_us\n");
  const auto us = [](std::int64_t ns) { return 1e-3 * static_cast<double>(ns); };
  for (const MasterVisionProfileRow& r : profile_) {
    const tracking::DetectorStageCpu& st = r.stages;
    std::fprintf(out, "%lld,%d,%.1f,%.1f,%.1f,%.1f,%.1f,%.1f,%.1f,%.1f,%.1f,%.1f,%.1f\n",
                 static_cast<long long>(r.exposure_ns), st.maps_rebuilt ? 1 : 0, us(st.input_ns),
                 us(st.maps_ns), us(st.warp_ns), us(st.model_ns), us(st.labels_ns),
                 us(st.cleanup_ns), us(st.blobs_ns), us(r.detect_ns), us(r.snapshot_ns),
                 us(r.track_ns), us(r.total_ns));
  }
  std::fclose(out);
}

void TrackingPipeline::on_master_joints(std::int64_t measured_at_ns, const core::JointAngles& joints) {
  std::lock_guard lock(poses_mutex_);
  if (master_poses_.push({measured_at_ns, joints})) {
    last_master_joint_ns_ = measured_at_ns;
    last_master_joints_ = joints;
  }
}

void TrackingPipeline::on_slave_joints(std::int64_t measured_at_ns, const core::JointAngles& joints) {
  std::lock_guard lock(poses_mutex_);
  if (slave_poses_.push({measured_at_ns, joints})) {
    last_slave_joint_ns_ = measured_at_ns;
    last_slave_joints_ = joints;
  }
}

void TrackingPipeline::on_slave_zoom(std::int64_t measured_at_ns, double zoom_encoder) {
  std::lock_guard lock(poses_mutex_);
  if (zoom_count_ > 0 && measured_at_ns <= zoom_samples_[(zoom_count_ - 1) % kZoomSamples].t_ns) return;
  zoom_samples_[zoom_count_ % kZoomSamples] = {measured_at_ns, zoom_encoder};
  ++zoom_count_;
}

std::optional<double> TrackingPipeline::slave_zoom_at(std::int64_t t_ns) const {
  if (zoom_count_ == 0) return std::nullopt;
  const size_t n = std::min(zoom_count_, kZoomSamples);
  const size_t newest = zoom_count_ - 1;
  auto at = [&](size_t back) -> const ZoomSample& { return zoom_samples_[(newest - back) % kZoomSamples]; };
  if (t_ns >= at(0).t_ns) return at(0).zoom;
  for (size_t back = 1; back < n; ++back) {
    const ZoomSample& a = at(back);
    if (a.t_ns <= t_ns) {
      const ZoomSample& b = at(back - 1);
      const double w = static_cast<double>(t_ns - a.t_ns) / static_cast<double>(b.t_ns - a.t_ns);
      return a.zoom + w * (b.zoom - a.zoom);
    }
  }
  return at(n - 1).zoom;
}

ZoomInput TrackingPipeline::zoom_input() const {
  std::lock_guard lock(control_input_mutex_);
  return control_input_.zoom;
}

const tracking::Track* TrackingPipeline::selected_track() const {
  const auto id = selector_.selected();
  return id ? tracker_.find(*id) : nullptr;
}

bool TrackingPipeline::on_master_frame(const cv::Mat& image, std::int64_t exposure_ns) {
  const bool profile = !profile_path_.empty() && profile_.size() < kProfileRows;
  MasterVisionProfileRow row;
  const std::int64_t t_start = profile ? tracking::thread_cpu_ns() : 0;
  template_for_.reset();  // set below when the selected track is detected in this frame
  std::optional<Eigen::Matrix3d> world_from_camera;
  std::optional<core::JointAngles> joints;
  core::JointAngles master_now;
  {
    std::lock_guard lock(poses_mutex_);
    world_from_camera = master_poses_.world_from_camera_at(exposure_ns);
    joints = master_poses_.joints_at(exposure_ns);
    master_now = last_master_joints_;
  }
  if (!world_from_camera) return false;
  tracking::MasterFrame frame;
  frame.image = image;
  frame.exposure_ns = exposure_ns;
  frame.world_from_camera = *world_from_camera;
  detections_ = &detector_.process(frame);  // the heavy part: no lock
  const std::int64_t t_detected = profile ? tracking::thread_cpu_ns() : 0;

  // Grey at full resolution for the cross-view match (raw Bayer demosaiced; OpenCV names the
  // pattern by the second row), made before the lock and swapped in under it.
  bool grey_ok = false;
  if (joints) {
    switch (master_format_) {
      case tracking::PixelFormat::kMono8: image.copyTo(spare_snapshot_image_); break;
      case tracking::PixelFormat::kBayerRG8: cv::cvtColor(image, spare_snapshot_image_, cv::COLOR_BayerBG2GRAY); break;
      case tracking::PixelFormat::kBayerGR8: cv::cvtColor(image, spare_snapshot_image_, cv::COLOR_BayerGB2GRAY); break;
      case tracking::PixelFormat::kBayerGB8: cv::cvtColor(image, spare_snapshot_image_, cv::COLOR_BayerGR2GRAY); break;
      case tracking::PixelFormat::kBayerBG8: cv::cvtColor(image, spare_snapshot_image_, cv::COLOR_BayerRG2GRAY); break;
    }
    grey_ok = spare_snapshot_image_.type() == CV_8UC1;
  }
  const cv::Mat grey_full = grey_ok ? spare_snapshot_image_ : image;  // header: survives the swap
  const std::int64_t t_snapshot = profile ? tracking::thread_cpu_ns() : 0;

  tracking::MasterView view{models_.master_camera.get(), *world_from_camera};
  {
    std::lock_guard lock(state_mutex_);
    tracker_.update(exposure_ns, *detections_, &view);
    // The tracked targets stay out of the background's learning (a stopped car stays tracked).
    tracker_.hold_regions(&hold_regions_);
    detector_.hold(hold_regions_);
    last_master_exposure_ns_ = exposure_ns;
    selector_.update(tracker_.tracks());

    // Keep the frame (and its full pose) for the cross-view match of the slave frames around it.
    if (joints) {
      MasterSnapshot& snap = snapshots_[next_snapshot_];
      next_snapshot_ = (next_snapshot_ + 1) % snapshots_.size();
      cv::swap(snap.image, spare_snapshot_image_);
      snap.exposure_ns = exposure_ns;
      snap.world_from_camera = models_.master_gimbal.world_from_camera(*joints);
      snap.valid = grey_ok;
      // A slave frame waiting for this master frame (or one that will not get a nearer one).
      if (pending_.valid && snap.valid &&
          static_cast<double>(exposure_ns - pending_.exposure_ns) / kNsPerS >= -options_.pair_max_dt_s) {
        const MasterSnapshot* nearest = nearest_snapshot(pending_.exposure_ns);
        if (nearest != nullptr) triangulate_pending(*nearest, true);
      }
    }

    master_goal_.reset();
    if (const tracking::Track* track = selected_track()) {
      if (track->detection_index >= 0) {
        template_for_ = track->id;
        template_box_ = (*detections_)[static_cast<size_t>(track->detection_index)].box_px;
        // The zoom policy's target size: the blob's larger extent as an angle, smoothed in log.
        const double size = std::max(template_box_.width, template_box_.height) /
                            models_.master_camera->pinhole().fx;
        if (size_track_ != track->id || !std::isfinite(size_rad_) || !(size_rad_ > 0.0)) {
          size_rad_ = size;
        } else if (size > 0.0) {
          const double dt_s = static_cast<double>(exposure_ns - size_time_ns_) / kNsPerS;
          const double w = options_.zoom_size_smoothing_s > 0.0
                               ? 1.0 - std::exp(-std::max(dt_s, 0.0) / options_.zoom_size_smoothing_s)
                               : 1.0;
          size_rad_ = std::exp(std::log(size_rad_) + w * (std::log(size) - std::log(size_rad_)));
        }
        size_track_ = track->id;
        size_time_ns_ = exposure_ns;
      }
      const tracking::MoveRequest move = tracking::check_region(
          *track, *models_.master_camera, *world_from_camera, options_.master_region);
      if (move.needed) {
        const core::InverseResult goal =
            models_.master_gimbal.point_along(move.target_dir_in_world, master_now);
        if (goal.ok()) master_goal_ = goal.joints;
      }
    }
    publish_control_input();
  }
  template_source_ = grey_full;
  if (profile) {
    const std::int64_t t_end = tracking::thread_cpu_ns();
    row.exposure_ns = exposure_ns;
    row.stages = detector_.stage_cpu();
    row.detect_ns = t_detected - t_start;
    row.snapshot_ns = t_snapshot - t_detected;
    row.track_ns = t_end - t_snapshot;
    row.total_ns = t_end - t_start;
    profile_.push_back(row);
  }
  return true;
}

void TrackingPipeline::cut_master_template() {
  if (!template_for_) return;
  // From the last frame's blob mask and grey, outside the lock.
  cv::resize(detector_.blob_mask(), mask_full_, template_source_.size(), 0, 0, cv::INTER_NEAREST);
  tracking::TargetTemplate fresh = tracking::make_target_template(
      template_source_, mask_full_, template_box_, models_.master_camera->pinhole().fx);
  std::lock_guard lock(state_mutex_);
  template_ = std::move(fresh);
  template_track_ = *template_for_;
  template_for_.reset();
}

bool TrackingPipeline::on_slave_frame(const cv::Mat& slave_gray, std::int64_t exposure_ns) {
  // What locating needs, copied under the state lock (the template's pixels are shared, never
  // written: the master thread replaces the whole template).
  tracking::Track track;
  tracking::TargetTemplate target;
  bool recent_range = false;
  double last_range_m = 0.0;
  std::int64_t master_exposure_ns = 0;
  {
    std::lock_guard lock(state_mutex_);
    const tracking::Track* selected = selected_track();
    if (selected == nullptr || template_.patch.empty() || template_track_ != selected->id) return false;
    track = *selected;
    target = template_;
    recent_range =
        report_.has_range() && report_.track_id == track.id &&
        static_cast<double>(exposure_ns - report_.range_time_ns) / kNsPerS < options_.range_max_age_s;
    last_range_m = report_.range_m;
    master_exposure_ns = last_master_exposure_ns_;
  }
  std::optional<core::JointAngles> slave_joints, master_joints;
  std::optional<double> zoom;
  {
    std::lock_guard lock(poses_mutex_);
    slave_joints = slave_poses_.joints_at(exposure_ns);
    master_joints = master_poses_.joints_at(exposure_ns);
    if (models_.slave_zoom_lens) zoom = slave_zoom_at(exposure_ns);
  }
  if (!slave_joints || !master_joints) return false;
  // The slave's intrinsics for this frame: at the zoom measured at its exposure (zoom loop), else
  // the fixed calibration. camera_at builds the model on the stack (no heap).
  std::optional<core::BrownConradyCamera> zoomed;
  if (models_.slave_zoom_lens) {
    if (!zoom) return false;  // no zoom sample yet: the intrinsics are unknown
    zoomed = models_.slave_zoom_lens->camera_at(*zoom);
    if (!zoomed) return false;
  }
  const core::CameraModel& slave_camera = zoomed ? static_cast<const core::CameraModel&>(*zoomed)
                                                 : *models_.slave_camera;
  const Eigen::Isometry3d world_from_slave = models_.slave_gimbal.world_from_camera(*slave_joints);
  const Eigen::Isometry3d world_from_master =
      models_.master_gimbal.world_from_camera(*master_joints);

  // The master's view of the target, predicted to the slave's exposure (for the expected pixel).
  const double dt_s = static_cast<double>(exposure_ns - master_exposure_ns) / kNsPerS;
  const core::AzEl predicted = track.filter.position_at(dt_s);
  const Eigen::Vector3d master_dir =
      core::direction_from_az_el(predicted.azimuth_rad, predicted.elevation_rad);
  const Eigen::Vector3d master_origin = world_from_master.translation();
  const Eigen::Vector3d expected_point =
      master_origin + master_dir * (recent_range ? last_range_m : kFarRangeM);
  const auto expected_px = slave_camera.project(world_from_slave.inverse() * expected_point);
  const Eigen::Vector2d principal_point(slave_camera.pinhole().cx, slave_camera.pinhole().cy);
  const tracking::SlaveLocation location =
      locator_.locate(slave_gray, slave_camera, target, expected_px.value_or(principal_point));

  // The rest of the heavy part, still outside the lock: closed-loop offset, the slave ray and the
  // view for the cross-view match.
  Eigen::Vector3d slave_dir = Eigen::Vector3d::Zero();
  core::InverseResult needed;
  PendingSlave observation;
  if (location.ok()) {
    slave_dir = world_from_slave.rotation() * location.dir_in_slave_camera;
    // Closed loop: the joint change that would have put the target at the centre of the slave's
    // picture at this exposure. The principal point (the boresight) drifts with zoom, up to ~13 px
    // from the picture's centre on the simulator's lens: the target seen at the pixel moved by
    // (principal point - picture centre) lies on the boresight once the target is at the centre.
    const core::UnprojectResult centring = slave_camera.unproject(
        location.pixel +
        (principal_point - core::picture_centre_px(slave_gray.cols, slave_gray.rows)));
    needed = models_.slave_gimbal.point_along(
        world_from_slave.rotation() *
            (centring.ok() ? centring.dir_in_camera : location.dir_in_slave_camera),
        *slave_joints);
    // Range: the slave's measured ray (never the commanded direction) with the master ray to the
    // same point, from the master frame exposed nearest in time (now, or when it arrives).
    const double angular_rate = track.filter.angular_speed_rad_s(predicted);
    observation.valid = true;
    observation.track_id = track.id;
    observation.exposure_ns = exposure_ns;
    observation.view = tracking::make_slave_view(slave_gray, slave_camera, location,
                                                 models_.master_camera->pinhole().fx,
                                                 options_.cross_view);
    observation.ray = core::Ray{
        world_from_slave.translation(), slave_dir,
        std::sqrt(std::pow(options_.slave_locate_sigma_px / slave_camera.pinhole().fx, 2) +
                  std::pow(options_.encoder_sigma_rad, 2) +
                  std::pow(angular_rate * options_.timestamp_sigma_s, 2))};
  }

  std::lock_guard lock(state_mutex_);
  const double previous_range = report_.range_m, previous_sigma = report_.range_sigma_m;
  const auto previous_status = report_.triangulation;
  report_.track_id = track.id;
  report_.located = location.status;
  report_.slave_zoom = zoom.value_or(std::numeric_limits<double>::quiet_NaN());
  report_.slave_focal_px = slave_camera.pinhole().fx;
  report_.confidence = location.confidence;
  if (!location.ok()) {
    // Keep the last range for pointing while it is recent; the slave did not see the target now.
    report_.triangulation = recent_range ? previous_status : core::TriangulationStatus::kInvalidInput;
    report_.range_m = previous_range;
    report_.range_sigma_m = previous_sigma;
    publish_control_input();
    return true;
  }
  report_.time_ns = exposure_ns;
  report_.slave_pixel = location.pixel;
  if (needed.ok() && track.consecutive_misses <= options_.feedback_max_master_misses) {
    report_.offset_pan_rad = core::angle_diff(needed.joints.pan_rad, slave_joints->pan_rad);
    report_.offset_tilt_rad = needed.joints.tilt_rad - slave_joints->tilt_rad;
    last_offset_ = {report_.offset_pan_rad, report_.offset_tilt_rad, location.confidence,
                    exposure_ns};
    have_offset_ = true;
  }
  pending_ = std::move(observation);
  // Paired now when the master frame is there; otherwise a provisional range with the nearest kept
  // master frame (moved by the track's rate, its uncertainty in sigma), refined when it arrives.
  const MasterSnapshot* snapshot = nearest_snapshot(exposure_ns);
  if (snapshot != nullptr) {
    triangulate_pending(*snapshot,
                        std::abs(static_cast<double>(snapshot->exposure_ns - exposure_ns)) / kNsPerS <=
                            options_.pair_max_dt_s);
  }
  publish_control_input();
  return true;
}

const TrackingPipeline::MasterSnapshot* TrackingPipeline::nearest_snapshot(std::int64_t t_ns) const {
  const MasterSnapshot* best = nullptr;
  for (const MasterSnapshot& s : snapshots_) {
    if (!s.valid) continue;
    if (best == nullptr || std::abs(s.exposure_ns - t_ns) < std::abs(best->exposure_ns - t_ns)) {
      best = &s;
    }
  }
  return best;
}

void TrackingPipeline::triangulate_pending(const MasterSnapshot& snapshot, bool final) {
  if (final) pending_.valid = false;
  const tracking::Track* track = selected_track();
  if (track == nullptr || track->id != pending_.track_id) return;
  const double f_master = models_.master_camera->pinhole().fx;
  // From the master exposure to the slave exposure, and the filter's own time to the master's.
  const double dt_s = static_cast<double>(pending_.exposure_ns - snapshot.exposure_ns) / kNsPerS;
  const double track_dt_s =
      static_cast<double>(snapshot.exposure_ns - last_master_exposure_ns_) / kNsPerS;
  const Eigen::Vector2d rate = track->filter.velocity_rad_s();
  const Eigen::Matrix2d rate_cov = track->filter.covariance().bottomRightCorner<2, 2>();
  const double rate_sigma = std::sqrt(std::max(0.0, rate_cov.trace()));
  const core::AzEl at_master = track->filter.position_at(track_dt_s);
  const double angular_rate = track->filter.angular_speed_rad_s(at_master);

  // Master ray at the master exposure: the cross-view match if it succeeds, else the track.
  Eigen::Vector3d dir_at_master =
      core::direction_from_az_el(at_master.azimuth_rad, at_master.elevation_rad);
  double variance = std::pow(options_.encoder_sigma_rad, 2) +
                    std::pow(angular_rate * options_.timestamp_sigma_s, 2) +
                    std::pow(rate_sigma * dt_s, 2);
  bool matched = false;
  double score = 0.0;
  const Eigen::Matrix3d camera_from_world = snapshot.world_from_camera.rotation().transpose();
  const auto expected_px = models_.master_camera->project(camera_from_world * dir_at_master);
  tracking::CrossViewMatch match;
  if (expected_px && pending_.view.ok()) {
    match = tracking::match_slave_view(pending_.view, snapshot.image, *expected_px,
                                       options_.cross_view);
    score = match.score;
  }
  const core::UnprojectResult ray =
      match.ok ? models_.master_camera->unproject(match.master_px) : core::UnprojectResult{};
  if (ray.ok()) {
    dir_at_master = snapshot.world_from_camera.rotation() * ray.dir_in_camera;
    variance += std::pow(options_.master_match_sigma_px / f_master, 2);
    matched = true;
  } else {
    const double s = track->filter.position_sigma_rad();
    variance += s * s + std::pow(options_.master_centroid_sigma_px / f_master, 2);
  }
  // ... moved to the slave exposure by the track's rate.
  const core::AzEl ae = core::az_el_from_direction(dir_at_master);
  const Eigen::Vector3d master_dir = core::direction_from_az_el(
      ae.azimuth_rad + rate.x() * dt_s, ae.elevation_rad + rate.y() * dt_s);

  const core::Ray master_ray{snapshot.world_from_camera.translation(), master_dir,
                             std::sqrt(variance)};
  // Epipolar test: the slave ray's angle out of the plane of the baseline and the master ray.
  const Eigen::Vector3d baseline = pending_.ray.origin - master_ray.origin;
  const Eigen::Vector3d plane_normal = baseline.cross(master_dir).normalized();
  const double miss_rad = pending_.ray.direction.normalized().dot(plane_normal);
  const double miss_sigmas =
      std::abs(miss_rad) / std::hypot(master_ray.sigma_rad, pending_.ray.sigma_rad);
  const bool rejected = miss_sigmas > options_.epipolar_gate_sigmas;
  const bool have_this = report_.has_range() && report_.range_time_ns == pending_.exposure_ns;
  core::Triangulation t;
  if (!rejected && (matched || options_.range_without_match)) {
    t = core::triangulate(master_ray, pending_.ray, options_.triangulation);
  }
  // Refusals count once per exposure: at its final pairing.
  const bool gated =
      t.valid() &&
      !(final ? range_gate_.accepts(track->id, pending_.exposure_ns, t.range_m, t.range_sigma_m)
              : range_gate_.agrees(track->id, pending_.exposure_ns, t.range_m, t.range_sigma_m));
  if (!t.valid() || gated) {
    // No range from this pairing. A provisional range of this same exposure stays; otherwise the
    // last one stays usable for pointing while it is recent.
    if (have_this) return;
    const bool recent = report_.has_range() && report_.track_id == track->id &&
                        static_cast<double>(pending_.exposure_ns - report_.range_time_ns) / kNsPerS <
                            options_.range_max_age_s;
    report_.epipolar_rejected = rejected;
    report_.epipolar_miss_sigmas = miss_sigmas;
    report_.range_gated = gated;
    if (!recent) {
      report_.triangulation =
          t.status == core::TriangulationStatus::kValid ? core::TriangulationStatus::kInvalidInput
                                                        : t.status;
      report_.range_time_ns = pending_.exposure_ns;
      ++report_.range_serial;
    }
    return;
  }
  report_.triangulation = t.status;
  report_.range_time_ns = pending_.exposure_ns;
  report_.range_provisional = !final;
  report_.range_m = t.range_m;
  report_.range_sigma_m = t.range_sigma_m;
  report_.position_in_world = t.point;
  report_.covariance = t.covariance;
  report_.master_ray = master_ray;
  report_.slave_ray = pending_.ray;
  report_.master_matched = matched;
  report_.master_match_score = score;
  report_.master_prediction_s = dt_s;
  report_.epipolar_rejected = false;
  report_.epipolar_miss_sigmas = miss_sigmas;
  report_.range_gated = false;
  ++report_.range_serial;
  if (final) range_gate_.remember(track->id, pending_.exposure_ns, t.range_m, t.range_sigma_m);
}

void TrackingPipeline::publish_control_input() {
  ControlInput in;
  if (const tracking::Track* track = selected_track()) {
    in.has_track = true;
    in.track_id = track->id;
    in.estimate.direction = track->filter.position();
    const Eigen::Vector2d rate = track->filter.velocity_rad_s();
    in.estimate.azimuth_rate_rad_s = rate.x();
    in.estimate.elevation_rate_rad_s = rate.y();
    in.estimate.measured_at_ns = last_master_exposure_ns_;
    in.zoom.has_track = true;
    in.zoom.angular_size_rad =
        size_track_ == track->id ? size_rad_ : std::numeric_limits<double>::quiet_NaN();
    in.zoom.angular_sigma_rad = track->filter.position_sigma_rad();
  }
  in.has_range = report_.has_range();
  in.range_track_id = report_.track_id;
  in.range_time_ns = report_.range_time_ns;
  in.range_m = report_.range_m;
  in.range_sigma_m = report_.range_sigma_m;
  in.has_offset = have_offset_ && in.has_track && report_.track_id == in.track_id;
  in.offset = last_offset_;
  in.master_goal = master_goal_;
  std::lock_guard lock(control_input_mutex_);
  control_input_ = in;
}

control::PointingCommand TrackingPipeline::control_step(std::int64_t now_ns, double dt_s) {
  if (!controller_started_) {
    controller_.reset(last_slave_joints_);  // written by this thread (on_slave_joints)
    controller_started_ = true;
  }
  ControlInput in;
  {
    std::lock_guard lock(control_input_mutex_);
    in = control_input_;
  }
  control::TrackEstimate estimate = in.estimate;
  if (in.has_track && in.has_range && in.range_track_id == in.track_id &&
      static_cast<double>(now_ns - in.range_time_ns) / kNsPerS < options_.range_max_age_s) {
    estimate.range_m = in.range_m;
  }
  aim_->set_range_sigma(in.range_sigma_m);
  return controller_.step(now_ns, dt_s, in.has_track ? &estimate : nullptr,
                          in.has_offset ? &in.offset : nullptr, *aim_);
}

std::optional<core::JointAngles> TrackingPipeline::master_goal() const {
  std::lock_guard lock(control_input_mutex_);
  return control_input_.master_goal;
}

void TrackingPipeline::select(std::optional<std::uint64_t> track_id) {
  std::lock_guard lock(state_mutex_);
  selector_.set_operator_choice(track_id);
  publish_control_input();
}

std::optional<std::uint64_t> TrackingPipeline::selected() const {
  std::lock_guard lock(state_mutex_);
  return selector_.selected();
}

TargetReport TrackingPipeline::report_snapshot() const {
  std::lock_guard lock(state_mutex_);
  return report_;
}

std::uint64_t TrackingPipeline::range_serial() const {
  std::lock_guard lock(state_mutex_);
  return report_.range_serial;
}

std::uint64_t TrackingPipeline::ranges_gated() const {
  std::lock_guard lock(state_mutex_);
  return range_gate_.refused();
}

std::optional<tracking::Track> TrackingPipeline::selected_track_snapshot() const {
  std::lock_guard lock(state_mutex_);
  const tracking::Track* track = selected_track();
  return track != nullptr ? std::optional<tracking::Track>(*track) : std::nullopt;
}

}  // namespace ptz::daemon
