#include "daemon/virtual_run.hpp"

#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>

#include "daemon/hardware.hpp"
#include "daemon/truth_compare.hpp"
#include "drivers/camera.hpp"
#include "sim/inprocess.hpp"
#include "sim/rig_sim.hpp"
#include "sim/scenario.hpp"

namespace ptz::daemon {
namespace {

constexpr double kExposureEndMarginS = 0.006;  // a frame is processed once its exposure ended
constexpr double kTruthGateRad = 0.01;

// In-plane / across components of the angular error of `measured` against `truth`, for a ray from
// `origin` with the other camera at `other` (the epipolar plane holds the baseline and the ray).
Eigen::Vector2d ray_error(const Eigen::Vector3d& origin, const Eigen::Vector3d& other,
                          const Eigen::Vector3d& measured, const Eigen::Vector3d& target) {
  const Eigen::Vector3d u = (target - origin).normalized();
  const Eigen::Vector3d n = (other - origin).cross(u).normalized();
  const Eigen::Vector3d p = n.cross(u);
  const Eigen::Vector3d d = measured.normalized();
  return {d.dot(p), d.dot(n)};
}

double cpu_seconds() {
  rusage u{};
  ::getrusage(RUSAGE_SELF, &u);
  return u.ru_utime.tv_sec + u.ru_stime.tv_sec + 1e-6 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

}  // namespace

VirtualRunSummary run_virtual_pipeline(const VirtualRunOptions& options,
                                       const std::function<void(const VirtualSample&)>& on_sample) {
  const auto wall_start = std::chrono::steady_clock::now();
  const double cpu_start = cpu_seconds();
  const sim::Scenario scenario = sim::load_scenario(options.scenario_path);
  const double duration_s = std::min(options.duration_s, scenario.duration_s);
  sim::RigSim rig(scenario);
  sim::InProcessCamera master_cam(rig, "master"), slave_cam(rig, "slave");
  auto drive_name = [&](sim::GimbalRole g, sim::Joint j) {
    const sim::DriveSpec* spec = scenario.drive_for(g, j);
    if (spec == nullptr) {
      throw std::runtime_error(scenario.source + ": the " + sim::to_string(g) + " " +
                               sim::to_string(j) + " joint needs a drive for tracking");
    }
    return spec->name;
  };
  sim::InProcessAxis master_pan(rig, drive_name(sim::GimbalRole::kMaster, sim::Joint::kPan));
  sim::InProcessAxis master_tilt(rig, drive_name(sim::GimbalRole::kMaster, sim::Joint::kTilt));
  sim::InProcessAxis slave_pan(rig, drive_name(sim::GimbalRole::kSlave, sim::Joint::kPan));
  sim::InProcessAxis slave_tilt(rig, drive_name(sim::GimbalRole::kSlave, sim::Joint::kTilt));
  for (drivers::Axis* a : std::initializer_list<drivers::Axis*>{&master_pan, &master_tilt,
                                                                &slave_pan, &slave_tilt}) {
    a->configure();
    a->activate();
  }
  slave_pan.set_mode(drivers::AxisMode::kCyclicSynchronousPosition);
  slave_tilt.set_mode(drivers::AxisMode::kCyclicSynchronousPosition);
  for (sim::InProcessCamera* c : {&master_cam, &slave_cam}) {
    c->configure();
    c->activate();
  }

  const auto master_index = static_cast<size_t>(rig.camera_index("master"));
  const auto slave_index = static_cast<size_t>(rig.camera_index("slave"));
  PipelineModels models;
  models.master_camera = rig.renderer(master_index).model().clone();
  models.slave_camera = rig.renderer(slave_index).model().clone();
  models.master_gimbal = rig.kinematics(sim::GimbalRole::kMaster);
  models.slave_gimbal = rig.kinematics(sim::GimbalRole::kSlave);
  core::Plane ground;
  ground.normal = Eigen::Vector3d::UnitZ();
  ground.offset_m = 0.0;
  models.pointing_map = std::make_shared<core::RigModel>(
      core::Rig{models.master_gimbal, models.slave_gimbal}, models.master_camera, ground);

  PipelineOptions pipeline_options;
  pipeline_options.pointing.pan = limiter_options(slave_pan.limits());
  pipeline_options.pointing.tilt = limiter_options(slave_tilt.limits());
  const sim::CameraSpec& master_spec = *scenario.camera("master");
  const sim::CameraSpec& slave_spec = *scenario.camera("slave");
  // The master's frames as the camera sends them (a Bayer master debayered as in real time).
  TrackingPipeline pipeline(
      models, pipeline_options, cv::Size(master_spec.width, master_spec.height),
      tracking::pixel_format_from_string(drivers::to_string(master_spec.pixel_format)));

  VirtualRunSummary summary;
  // Diagnosis: PTZ_VIRTUAL_RESIDUALS=file.csv writes one line of residuals per ranged sample.
  std::FILE* residuals = nullptr;
  if (const char* path = std::getenv("PTZ_VIRTUAL_RESIDUALS"); path != nullptr && *path) {
    residuals = std::fopen(path, "w");
    if (residuals != nullptr) {
      std::fprintf(residuals,
                   "t_s,track,range_m,sigma_m,true_range_m,master_in_mrad,master_across_mrad,"
                   "slave_in_mrad,slave_across_mrad,master_pred_ms,slave_loc_dx_px,"
                   "slave_loc_dy_px,master_cent_dx_px,master_cent_dy_px,matched,score\n");
    }
  }
  std::vector<double> pointing_errors;
  int followed_index = -1;  // the truth target acquired (sim::TargetTruth::target_index)
  // A truth target in the slave's picture: in its central quarter; its distance from the picture
  // centre (infinite behind the slave camera).
  auto central = [&](const sim::TargetTruth& t) {
    return t.in_front && in_central_quarter(t.centre_px, slave_spec.width, slave_spec.height);
  };
  auto error_px_of = [&](const sim::TargetTruth& t) {
    return pointing_error_px(t.centre_px, t.in_front, slave_spec.width, slave_spec.height);
  };
  // The sample of the last slave frame stays open until the next slave frame: the pipeline pairs it
  // with the master frame exposed nearest in time, which may be processed after it (until then its
  // range is provisional, from the previous master frame).
  struct OpenSample {
    bool active = false;
    std::int64_t exposure_ns = 0;
    bool has_truth = false, after_acquisition = false;
    bool matched = false;
    double score = 0.0;
    sim::TargetTruth truth;
    VirtualSample sample;
  } open;
  std::uint64_t seen_serial = 0;
  auto finish_open = [&]() {
    if (!open.active) return;
    open.active = false;
    VirtualSample& sample = open.sample;
    if (open.has_truth && open.after_acquisition && sample.has_range) {
      ++summary.range_samples;
      if (std::abs(sample.range_m - sample.true_range_m) <= 2.0 * sample.range_sigma_m) {
        ++summary.range_within_2sigma;
      }
    }
    if (residuals != nullptr && sample.truth_matched && sample.has_range) {
      std::fprintf(residuals,
                   "%.4f,%llu,%.3f,%.3f,%.3f,%.4f,%.4f,%.4f,%.4f,%.4f,%.3f,%.3f,%.3f,%.3f,%d,%.3f\n",
                   sample.time_s, static_cast<unsigned long long>(sample.track_id), sample.range_m,
                   sample.range_sigma_m, sample.true_range_m, 1e3 * sample.master_err_in_plane_rad,
                   1e3 * sample.master_err_across_rad, 1e3 * sample.slave_err_in_plane_rad,
                   1e3 * sample.slave_err_across_rad, 1e3 * sample.master_prediction_s,
                   sample.slave_locate_err_px.x(), sample.slave_locate_err_px.y(),
                   sample.master_centroid_err_px, sample.master_centroid_err_y_px,
                   open.matched ? 1 : 0, open.score);
    }
    if (on_sample) on_sample(sample);
  };
  // Takes the pipeline's newest range if it belongs to the open sample, and closes it.
  auto take_range = [&]() {
    const TargetReport& report = pipeline.report();
    if (report.range_serial == seen_serial) return;
    seen_serial = report.range_serial;
    if (!open.active || report.range_time_ns != open.exposure_ns) return;
    VirtualSample& sample = open.sample;
    sample.has_range = report.has_range();
    sample.range_m = report.range_m;
    sample.range_sigma_m = report.range_sigma_m;
    sample.position_in_world = report.position_in_world;
    sample.master_prediction_s = report.master_prediction_s;
    if (open.has_truth && sample.has_range) {
      const Eigen::Vector3d& mo = report.master_ray.origin;
      const Eigen::Vector3d& so = report.slave_ray.origin;
      const Eigen::Vector2d em = ray_error(mo, so, report.master_ray.direction, open.truth.centre_m);
      const Eigen::Vector2d es = ray_error(so, mo, report.slave_ray.direction, open.truth.centre_m);
      sample.master_err_in_plane_rad = em.x();
      sample.master_err_across_rad = em.y();
      sample.slave_err_in_plane_rad = es.x();
      sample.slave_err_across_rad = es.y();
      sample.slave_locate_err_px = report.slave_pixel - open.truth.centre_px;
    }
    open.matched = report.master_matched;
    open.score = report.master_match_score;
    // Kept open: a provisional range is replaced when the nearer master frame arrives.
  };
  drivers::Frame frame;
  std::int64_t tick = 0;
  double master_busy_until_s = 0.0;
  Eigen::Vector2d master_centroid_err = Eigen::Vector2d::Zero();
  for (;;) {
    const double t_tick = static_cast<double>(tick) * options.control_period_s;
    const double t_master = master_cam.next_frame_time() + kExposureEndMarginS;
    const double t_slave = slave_cam.next_frame_time() + kExposureEndMarginS;
    const double t = std::min({t_tick, t_master, t_slave});
    if (t > duration_s) break;
    if (t == t_tick) {
      rig.advance_to(t_tick);
      drivers::AxisState mp, mt, sp, st;
      master_pan.read(&mp);
      master_tilt.read(&mt);
      slave_pan.read(&sp);
      slave_tilt.read(&st);
      pipeline.on_master_joints(mp.measured_at_ns, {mp.position_rad, mt.position_rad});
      pipeline.on_slave_joints(sp.measured_at_ns, {sp.position_rad, st.position_rad});
      const control::PointingCommand command =
          pipeline.control_step(sim::virtual_ns(t_tick), options.control_period_s);
      if (command.setpoint.pan_rad < slave_pan.limits().min_rad ||
          command.setpoint.pan_rad > slave_pan.limits().max_rad ||
          command.setpoint.tilt_rad < slave_tilt.limits().min_rad ||
          command.setpoint.tilt_rad > slave_tilt.limits().max_rad) {
        ++summary.setpoints_outside_limits;
      }
      slave_pan.write_position(command.setpoint.pan_rad);
      slave_tilt.write_position(command.setpoint.tilt_rad);
      if (const auto goal = pipeline.master_goal(); goal && t_tick >= master_busy_until_s) {
        master_pan.write_position(goal->pan_rad);
        master_tilt.write_position(goal->tilt_rad);
        master_busy_until_s = t_tick + options.master_move_interval_s;
      }
      ++tick;
      continue;
    }
    const bool is_master = t == t_master;
    sim::InProcessCamera& camera = is_master ? master_cam : slave_cam;
    if (!camera.take_latest(&frame, 0).is_ok()) continue;
    cv::Mat image(frame.height, frame.width, CV_8UC1, frame.data.data());
    const double t_s = static_cast<double>(frame.exposure_mid_ns) * 1e-9;
    if (is_master) {
      ++summary.master_frames;
      pipeline.on_master_frame(image, frame.exposure_mid_ns);
      pipeline.cut_master_template();
      take_range();
      // Centroid error of the selected track's detection against the truth in this frame.
      if (const auto sel = pipeline.selected()) {
        for (const auto& track : pipeline.tracks()) {
          if (track.id != *sel || track.detection_index < 0) continue;
          const auto& d = pipeline.detections()[static_cast<size_t>(track.detection_index)];
          double best_d = 1e9;
          for (const auto& truth : master_cam.last_truth()) {
            if (!truth.in_front) continue;
            const Eigen::Vector2d e = d.centroid_px - truth.centre_px;
            if (e.norm() < best_d) {
              best_d = e.norm();
              master_centroid_err = e;
            }
          }
        }
      }
      if (summary.target_first_in_master_s < 0) {
        for (const auto& truth : master_cam.last_truth()) {
          if (truth.in_image) summary.target_first_in_master_s = t_s;
        }
      }
      continue;
    }
    ++summary.slave_frames;
    finish_open();  // the previous slave frame's sample, with its final range (or none)
    // After acquisition a slave frame without a sample (no selected track, nothing to locate with)
    // still counts, with the acquired target wherever the slave then points.
    auto count_unsampled_frame = [&]() {
      if (followed_index < 0) return;
      ++summary.slave_frames_after_acquisition;
      double error_px = std::numeric_limits<double>::infinity();
      for (const auto& t : slave_cam.last_truth()) {
        if (t.target_index != followed_index) continue;
        summary.in_central_quarter += central(t) ? 1 : 0;
        error_px = error_px_of(t);
      }
      pointing_errors.push_back(error_px);
    };
    if (!pipeline.on_slave_frame(image, frame.exposure_mid_ns) || !pipeline.selected()) {
      count_unsampled_frame();
      continue;
    }
    const tracking::Track* selected = nullptr;
    for (const auto& track : pipeline.tracks()) {
      if (track.id == *pipeline.selected()) selected = &track;
    }
    if (selected == nullptr) {
      count_unsampled_frame();
      continue;
    }

    VirtualSample& sample = open.sample;
    sample = VirtualSample{};
    open.active = true;
    open.exposure_ns = frame.exposure_mid_ns;
    open.has_truth = false;
    sample.time_s = t_s;
    sample.track_id = selected->id;
    sample.direction = selected->filter.position();
    // The truth target nearest the track's direction, as seen from the master.
    const Eigen::Vector3d master_origin =
        rig.world_from_camera(sim::GimbalRole::kMaster, t_s).translation();
    const Eigen::Vector3d track_dir = core::direction_from_az_el(sample.direction.azimuth_rad,
                                                                 sample.direction.elevation_rad);
    // Until acquisition the truth target nearest the track's direction; from then on the target
    // acquired, in every slave frame: a track that strays from it (a coast behind a tree, a jump
    // to another target) still counts, against the target it should follow.
    const sim::TargetTruth* truth = nullptr;
    double best = kTruthGateRad;
    for (const auto& candidate : slave_cam.last_truth()) {
      if (followed_index >= 0) {
        if (candidate.target_index == followed_index) truth = &candidate;
        continue;
      }
      const double angle = core::angle_between(candidate.centre_m - master_origin, track_dir);
      if (angle < best) {
        best = angle;
        truth = &candidate;
      }
    }
    if (truth != nullptr) {
      open.has_truth = true;
      open.truth = *truth;
      sample.truth_matched = true;
      sample.true_range_m = (truth->centre_m - master_origin).norm();
      sample.in_central_quarter = central(*truth);
      sample.pointing_error_px = error_px_of(*truth);
      sample.master_centroid_err_px = master_centroid_err.x();
      sample.master_centroid_err_y_px = master_centroid_err.y();
      if (summary.acquired_s < 0 && sample.in_central_quarter) {
        summary.acquired_s = t_s;
        followed_index = truth->target_index;
      }
      open.after_acquisition = summary.acquired_s >= 0;
      if (open.after_acquisition) {
        ++summary.slave_frames_after_acquisition;
        summary.in_central_quarter += sample.in_central_quarter ? 1 : 0;
        pointing_errors.push_back(sample.pointing_error_px);
      }
    }
    take_range();  // paired at once when the master frame was already there
  }
  finish_open();
  if (residuals != nullptr) std::fclose(residuals);
  std::sort(pointing_errors.begin(), pointing_errors.end());
  if (!pointing_errors.empty()) {
    summary.pointing_error_p50_px = pointing_errors[pointing_errors.size() / 2];
    summary.pointing_error_p95_px = pointing_errors[(pointing_errors.size() - 1) * 95 / 100];
  }
  summary.ranges_gated = pipeline.ranges_gated();
  summary.wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  summary.cpu_s = cpu_seconds() - cpu_start;
  return summary;
}

}  // namespace ptz::daemon
