#include "calibration/app_sim_devices.hpp"

#include <Eigen/SVD>
#include <cmath>
#include <iterator>
#include <stdexcept>

#include "core/angles.hpp"
#include "sim/render.hpp"

namespace ptz::calibration {

SimLatestFrameCamera::SimLatestFrameCamera(sim::RigSim& rig, const std::string& name)
    : rig_(&rig), name_(name) {}

void SimLatestFrameCamera::configure() {
  index_ = rig_->camera_index(name_);
  if (index_ < 0) throw std::runtime_error("simulated camera " + name_ + ": not in the scenario");
}

drivers::CycleResult SimLatestFrameCamera::take_latest(drivers::Frame* frame,
                                                       drivers::TimeNs timeout_ns) {
  if (index_ < 0) return drivers::CycleResult::fail(name_ + ": not configured");
  if (!active_) return drivers::CycleResult::fail(name_ + ": not streaming");
  if (dead_) {
    std::lock_guard lock(rig_->mutex());
    rig_->advance_to(rig_->time() + static_cast<double>(timeout_ns) * 1e-9);
    ++counters_.underruns;
    return drivers::CycleResult::fail(name_ + ": timeout, no frame");
  }
  const sim::CameraSpec& spec = rig_->scenario().cameras[static_cast<size_t>(index_)];
  std::lock_guard lock(rig_->mutex());
  // Newest frame whose exposure [k/fps, k/fps + exposure] has ended; else wait for the next.
  std::int64_t k = static_cast<std::int64_t>(
      std::floor((rig_->time() - spec.exposure_s) * spec.frame_rate_hz + 1e-9));
  if (k < next_frame_) k = next_frame_;
  const double t_mid = sim::frame_mid_time(spec, static_cast<std::uint64_t>(k));
  rig_->advance_to(t_mid + 0.5 * spec.exposure_s);
  frame->data.resize(static_cast<size_t>(spec.width) * static_cast<size_t>(spec.height));
  rig_->render(static_cast<size_t>(index_), t_mid, static_cast<std::uint64_t>(k),
               frame->data.data(), &truth_);
  frame->frame_id = static_cast<std::uint64_t>(k);
  frame->width = spec.width;
  frame->height = spec.height;
  frame->format = spec.pixel_format;
  frame->status = drivers::FrameStatus::kComplete;
  frame->exposure_mid_ns = sim::virtual_ns(t_mid);
  frame->device_timestamp_ns = sim::virtual_ns(t_mid - 0.5 * spec.exposure_s);
  frame->received_ns = sim::virtual_ns(rig_->time());
  counters_.missing_frames += static_cast<std::uint64_t>(k - next_frame_);
  next_frame_ = k + 1;
  ++counters_.completed;
  ++counters_.delivered;
  return drivers::CycleResult::ok();
}

SimRigDevices::SimRigDevices(const sim::Scenario& scenario)
    : rig_(std::make_unique<sim::RigSim>(scenario)) {
  master_cam_ = std::make_unique<SimLatestFrameCamera>(*rig_, "master");
  slave_cam_ = std::make_unique<SimLatestFrameCamera>(*rig_, "slave");
  for (auto* c : {master_cam_.get(), slave_cam_.get()}) {
    c->configure();
    c->activate();
  }
  for (auto role : {sim::GimbalRole::kMaster, sim::GimbalRole::kSlave}) {
    for (auto joint : {sim::Joint::kPan, sim::Joint::kTilt}) {
      const sim::DriveSpec* d = scenario.drive_for(role, joint);
      if (!d) {
        throw std::runtime_error(std::string("scenario ") + scenario.source +
                                 ": no drive for the " + sim::to_string(role) + " " +
                                 sim::to_string(joint));
      }
      axes_.push_back(std::make_unique<sim::InProcessAxis>(*rig_, d->name));
      axes_.back()->configure();
      axes_.back()->activate();
      axes_.back()->set_mode(drivers::AxisMode::kProfilePosition);
    }
  }
}

RigDevices SimRigDevices::devices() {
  RigDevices d;
  d.master_camera = master_cam_.get();
  d.slave_camera = slave_cam_.get();
  d.master_pan = axes_[0].get();
  d.master_tilt = axes_[1].get();
  d.slave_pan = axes_[2].get();
  d.slave_tilt = axes_[3].get();
  sim::RigSim* rig = rig_.get();
  d.now_ns = [rig] { return sim::virtual_ns(rig->time()); };
  return d;
}

RigNominal sim_nominal(const sim::Scenario& s, const SimNominalOptions& o) {
  RigNominal n;
  n.rig_name = "ptztrack-sim " + s.source;
  const sim::CameraSpec* m = s.camera("master");
  const sim::CameraSpec* sl = s.camera("slave");
  if (!m || !sl) throw std::runtime_error(s.source + ": needs cameras master and slave");
  n.master_width = m->width;
  n.master_height = m->height;
  n.master_pinhole = {o.master_focal_guess_px, o.master_focal_guess_px, 0.5 * (m->width - 1),
                      0.5 * (m->height - 1), 0.0};
  n.slave_width = sl->width;
  n.slave_height = sl->height;
  const auto model = sim::CameraRenderer::make_model(*sl, sl->lens.zoom);
  n.slave_pinhole = model->pinhole();
  if (const auto* bc = dynamic_cast<const core::BrownConradyCamera*>(model.get()))
    n.slave_distortion = bc->distortion();
  n.slave_zoom = sl->lens.zoom;
  // Survey: slave gimbal centre relative to the master's, in the master base frame (yaw applied).
  const Eigen::Vector3d enu = s.slave.position_m - s.master.position_m;
  const double c = std::cos(s.master.base_yaw_rad), sn = std::sin(s.master.base_yaw_rad);
  // Base frame rotated clockwise by yaw from ENU: x_base = R^T x_enu with R = Rz(-yaw).
  n.slave_base_m =
      Eigen::Vector3d(c * enu.x() - sn * enu.y(), sn * enu.x() + c * enu.y(), enu.z()) +
      o.survey_error_m;
  n.master_height_above_ground_m = s.master.position_m.z() - s.world.ground_height_m;
  n.default_range_m = 0.5 * (s.world.backdrop_min_range_m + s.world.backdrop_max_range_m);
  return n;
}

namespace {

Eigen::Vector3d rotation_vector(const Eigen::Matrix3d& r) {
  const Eigen::AngleAxisd aa(r);
  return aa.axis() * aa.angle();
}

core::GimbalOffsets gauge_offsets(core::GimbalOffsets o, bool slave) {
  o.pan_zero_rad = 0;
  o.pan_axis_tilt_x_rad = o.pan_axis_tilt_y_rad = 0;
  if (slave) o.camera_roll_rad = 0;  // does not move the boresight; fixed in the fit
  return o;
}

}  // namespace

namespace {
// The slave's boresight (rms, max) and camera centre (max) errors over its joint range (pan
// -0.8...2.2 rad, tilt -0.2...0.1 rad), the fitted camera mapped by `fitted_to_ref` and the true
// one by `true_to_ref` into one frame.
struct SlaveSweep {
  double rms_rad = 0, max_rad = 0, centre_max_m = 0;
  int joints = 0;
};
SlaveSweep slave_sweep(const core::GimbalKinematics& fitted, const core::GimbalKinematics& truth,
                       const Eigen::Isometry3d& fitted_to_ref,
                       const Eigen::Isometry3d& true_to_ref) {
  SlaveSweep out;
  double sum2 = 0;
  for (double pan = -0.8; pan <= 2.2; pan += 0.3) {
    for (double tilt : {-0.2, -0.1, 0.0, 0.1}) {
      const core::JointAngles js{pan, tilt};
      const Eigen::Isometry3d f = fitted_to_ref * fitted.world_from_camera(js);
      const Eigen::Isometry3d t = true_to_ref * truth.world_from_camera(js);
      const Eigen::Vector3d a = f.linear().col(2), b = t.linear().col(2);
      const double err = std::atan2(a.cross(b).norm(), a.dot(b));
      out.max_rad = std::max(out.max_rad, err);
      sum2 += err * err;
      ++out.joints;
      out.centre_max_m = std::max(out.centre_max_m, (f.translation() - t.translation()).norm());
    }
  }
  out.rms_rad = std::sqrt(sum2 / out.joints);
  return out;
}
}  // namespace

nlohmann::json compare_with_scenario(const core::RigModel& fitted, const sim::Scenario& scenario) {
  auto truth_kin = [&](const sim::GimbalSpec& g) {
    Eigen::Isometry3d wb = Eigen::Isometry3d::Identity();
    wb.translation() = g.position_m;
    wb.linear() = Eigen::AngleAxisd(-g.base_yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    return core::GimbalKinematics(wb, g.offsets);
  };
  // Effective truth: static scenery is rendered from the gimbal centre -> camera offsets zero.
  auto effective = [](core::GimbalOffsets o) {
    o.camera_offset_m.setZero();
    return o;
  };
  const core::GimbalKinematics master_t = truth_kin(scenario.master);
  const core::GimbalKinematics slave_t = truth_kin(scenario.slave);
  const core::GimbalKinematics master_te(master_t.world_from_base(), effective(master_t.offsets()));
  const core::GimbalKinematics slave_te(slave_t.world_from_base(), effective(slave_t.offsets()));
  // world(ENU) from the fit's frame F: master_te(e) = world_from_F * master_gauge(e).
  const core::GimbalKinematics master_g(Eigen::Isometry3d::Identity(),
                                        gauge_offsets(master_te.offsets(), false));
  const core::JointAngles e0{0.1, -0.05};
  const Eigen::Isometry3d world_from_f =
      master_te.world_from_camera(e0) * master_g.world_from_camera(e0).inverse();
  const core::GimbalKinematics slave_g(Eigen::Isometry3d::Identity(),
                                       gauge_offsets(slave_te.offsets(), true));
  const Eigen::Isometry3d f_from_slave_base = world_from_f.inverse() *
                                              slave_te.world_from_camera(e0) *
                                              slave_g.world_from_camera(e0).inverse();

  const core::Rig& fit = fitted.rig();
  const auto& mo = fit.master.offsets();
  const auto& so = fit.slave.offsets();
  const auto& mt = master_t.offsets();
  const auto& st = slave_t.offsets();
  const Eigen::Vector3d slave_rot_err = rotation_vector(
      fit.slave.world_from_base().linear().transpose() * f_from_slave_base.linear());
  const Eigen::Vector3d slave_pos_err =
      fit.slave.world_from_base().translation() - f_from_slave_base.translation();

  // The slave's pan zero as the boresight sees it: the azimuth error of the slave's boresight at
  // true tilt 0 (fitted kinematics vs truth, both in the fit's frame), averaged over pan. The fit
  // splits an azimuth offset between the base yaw and the camera yaw, which differ only by
  // (1/cos(tilt) - 1) of it; this sum is what points the slave.
  double boresight_az_err = 0.0;
  {
    const double pans[] = {-0.5, 0.0, 0.5};
    for (double pan : pans) {
      const core::JointAngles e{pan, scenario.slave.offsets.tilt_zero_rad};
      const Eigen::Vector3d bf = fit.slave.world_from_camera(e).linear().col(2);
      const Eigen::Vector3d bt =
          (world_from_f.inverse() * slave_te.world_from_camera(e)).linear().col(2);
      boresight_az_err += core::angle_diff(std::atan2(bf.x(), bf.y()), std::atan2(bt.x(), bt.y()));
    }
    boresight_az_err /= static_cast<double>(std::size(pans));
  }

  // Boresight rays of the image centre (fitted master camera vs true lens) over the master's range.
  const sim::CameraSpec* mc = scenario.camera("master");
  const auto true_cam = sim::CameraRenderer::make_model(*mc, mc->lens.zoom);
  const core::Pinhole& tp = true_cam->pinhole();
  const core::Pinhole& fp = fitted.master_camera().pinhole();
  double ray_worst = 0, ray_sum2 = 0;
  int rays = 0;
  std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> ray_pairs;  // (fitted, true), fit frame
  double world_worst = 0, world_sum2 = 0;  // fitted rays against the true ones in ENU
  for (double pan : {-0.6, 0.0, 0.6}) {
    for (double tilt : {-0.15, 0.0, 0.1}) {
      for (double u : {0.1, 0.5, 0.9}) {
        for (double v : {0.1, 0.5, 0.9}) {
          const Eigen::Vector2d px(u * mc->width, v * mc->height);
          const auto a = fitted.master_camera().unproject(px);
          const auto b = true_cam->unproject(px);
          if (!a.ok() || !b.ok()) continue;
          const core::JointAngles j{pan, tilt};
          const Eigen::Vector3d ra = fit.master.world_from_camera(j).linear() * a.dir_in_camera;
          const Eigen::Vector3d rb = master_g.world_from_camera(j).linear() * b.dir_in_camera;
          const double err = std::atan2(ra.cross(rb).norm(), ra.dot(rb));
          ray_worst = std::max(ray_worst, err);
          ray_sum2 += err * err;
          ++rays;
          ray_pairs.emplace_back(ra, rb);
          const Eigen::Vector3d rw = master_te.world_from_camera(j).linear() * b.dir_in_camera;
          const double ew = std::atan2(ra.cross(rw).norm(), ra.dot(rw));
          world_worst = std::max(world_worst, ew);
          world_sum2 += ew * ew;
        }
      }
    }
  }
  auto mm = [](const Eigen::Vector3d& v) {
    return std::vector<double>{v.x() * 1e3, v.y() * 1e3, v.z() * 1e3};
  };
  nlohmann::json j;
  j["frame"] = "fit gauge: master base with the master's pan zero and pan-axis tilt removed";
  j["master_focal_px"] = {{"fitted_fx", fp.fx},
                          {"fitted_fy", fp.fy},
                          {"true", tp.fx},
                          {"error_fraction_fx", fp.fx / tp.fx - 1.0},
                          {"error_fraction_fy", fp.fy / tp.fy - 1.0}};
  j["master_principal_point_px"] = {{"fitted", {fp.cx, fp.cy}}, {"true", {tp.cx, tp.cy}}};
  j["encoder_zeros_mrad"] = {
      {"master_tilt_zero_error", (mo.tilt_zero_rad - mt.tilt_zero_rad) * 1e3},
      {"slave_tilt_zero_error", (so.tilt_zero_rad - st.tilt_zero_rad) * 1e3},
      {"slave_pan_zero_error", slave_rot_err.z() * 1e3},
      {"slave_pan_zero_boresight_error", boresight_az_err * 1e3},
      {"slave_pan_zero_boresight_note",
       "azimuth error of the slave boresight at tilt 0: base yaw and camera yaw together"},
      {"master_pan_zero", "gauge (defines the world frame's north)"},
      {"master_tilt_zero_fitted", mo.tilt_zero_rad * 1e3},
      {"master_tilt_zero_true", mt.tilt_zero_rad * 1e3},
      {"slave_tilt_zero_fitted", so.tilt_zero_rad * 1e3},
      {"slave_tilt_zero_true", st.tilt_zero_rad * 1e3}};
  j["slave_base_rotation_error_mrad"] = {slave_rot_err.x() * 1e3, slave_rot_err.y() * 1e3,
                                         slave_rot_err.z() * 1e3};
  j["slave_base_position_error_mm"] = mm(slave_pos_err);
  j["slave_base_position_error_norm_mm"] = slave_pos_err.norm() * 1e3;
  j["camera_offsets_mm"] = {
      {"master_fitted", mm(mo.camera_offset_m)},
      {"slave_fitted", mm(so.camera_offset_m)},
      {"effective_truth", "0 0 0 (the simulator renders the static scene from the gimbal centre)"},
      {"master_error_norm_mm", mo.camera_offset_m.norm() * 1e3},
      {"slave_error_norm_mm", so.camera_offset_m.norm() * 1e3},
      {"scenario_master", mm(mt.camera_offset_m)},
      {"scenario_slave", mm(st.camera_offset_m)}};
  j["axis_errors_mrad"] = {
      {"master_tilt_axis_skew", (mo.tilt_axis_skew_rad - mt.tilt_axis_skew_rad) * 1e3},
      {"slave_tilt_axis_skew", (so.tilt_axis_skew_rad - st.tilt_axis_skew_rad) * 1e3},
      {"master_camera_roll", (mo.camera_roll_rad - mt.camera_roll_rad) * 1e3},
      {"master_camera_yaw", (mo.camera_yaw_rad - mt.camera_yaw_rad) * 1e3},
      {"slave_camera_yaw", (so.camera_yaw_rad - st.camera_yaw_rad) * 1e3}};
  j["master_ray_error_mrad"] = {{"rms", rays ? std::sqrt(ray_sum2 / rays) * 1e3 : 0.0},
                                {"max", ray_worst * 1e3},
                                {"rays", rays}};

  // Taken as ENU (what the daemon's azimuths, positions and lat/lon assume): right only when the
  // fit was given a heading (--landmark); otherwise off by the master's pan zero and level.
  // Positions relative to the master's pan/tilt axis intersection (the fit's origin).
  {
    const Eigen::Vector3d origin = master_te.world_from_base().translation();
    const SlaveSweep sweep = slave_sweep(fit.slave, slave_te, Eigen::Isometry3d::Identity(),
                                         Eigen::Isometry3d(Eigen::Translation3d(-origin)));
    const Eigen::Vector3d base_err = fit.slave.world_from_base().translation() -
                                     (slave_te.world_from_base().translation() - origin);
    // The bases' rotations against the truth's in ENU: z of the master's is its pan zero error,
    // x and y its pan-axis tilt; z of the slave's its pan zero error (camera yaw aside).
    const Eigen::Vector3d master_rot =
        rotation_vector(fit.master.world_from_base().linear().transpose() * world_from_f.linear());
    const Eigen::Vector3d slave_rot =
        rotation_vector(fit.slave.world_from_base().linear().transpose() *
                        (world_from_f.linear() * f_from_slave_base.linear()));
    auto mrad = [](const Eigen::Vector3d& v) {
      return std::vector<double>{v.x() * 1e3, v.y() * 1e3, v.z() * 1e3};
    };
    // Azimuth and elevation errors at encoder (0, 0) of the master's image-centre ray and the
    // slave's boresight: the encoder zero and the camera yaw (pitch) together, which a few
    // degrees of tilt spread cannot tell apart (and, for the master, the principal point).
    auto az_el_error = [](const Eigen::Vector3d& fitted_dir, const Eigen::Vector3d& true_dir) {
      const double az = core::wrap_pi(std::atan2(fitted_dir.x(), fitted_dir.y()) -
                                      std::atan2(true_dir.x(), true_dir.y()));
      const double el = std::asin(std::clamp(fitted_dir.z(), -1.0, 1.0)) -
                        std::asin(std::clamp(true_dir.z(), -1.0, 1.0));
      return std::vector<double>{az * 1e3, el * 1e3};
    };
    const core::JointAngles zero{0.0, 0.0};
    const Eigen::Vector2d centre_px(0.5 * mc->width, 0.5 * mc->height);
    const auto fitted_centre = fitted.master_camera().unproject(centre_px);
    const auto true_centre = true_cam->unproject(centre_px);
    const Eigen::Vector3d centre_fitted =
        fitted_centre.ok() ? fitted_centre.dir_in_camera : Eigen::Vector3d::UnitZ();
    const Eigen::Vector3d centre_true =
        true_centre.ok() ? true_centre.dir_in_camera : Eigen::Vector3d::UnitZ();
    j["world_frame"] = {
        {"master_centre_ray_az_el_error_mrad",
         az_el_error(fit.master.world_from_camera(zero).linear() * centre_fitted,
                     master_te.world_from_camera(zero).linear() * centre_true)},
        {"slave_boresight_az_el_error_mrad",
         az_el_error(fit.slave.world_from_camera(zero).linear().col(2),
                     slave_te.world_from_camera(zero).linear().col(2))},
        {"master_base_rotation_error_mrad", mrad(master_rot)},
        {"master_pan_zero_error_mrad", master_rot.z() * 1e3},
        {"slave_base_rotation_error_mrad", mrad(slave_rot)},
        {"slave_pan_zero_error_mrad", slave_rot.z() * 1e3},
        {"master_ray_error_mrad",
         {{"rms", rays ? std::sqrt(world_sum2 / rays) * 1e3 : 0.0}, {"max", world_worst * 1e3}}},
        {"slave_boresight_error_mrad",
         {{"rms", sweep.rms_rad * 1e3}, {"max", sweep.max_rad * 1e3}}},
        {"slave_camera_centre_error_max_mm", sweep.centre_max_m * 1e3},
        {"slave_base_position_error_mm", mm(base_err)},
        {"slave_base_position_error_norm_mm", base_err.norm() * 1e3}};
  }

  // The same comparison after the rotation of the fit's frame that best aligns its master rays
  // with the true ones (Wahba, SVD). The gauge fixes the master's pan zero and pan-axis tilt,
  // but the fit can trade them against the camera yaw and tilt zero, which differ from them only
  // through the spread of tilts (a few degrees here): the frame the fit chose is then rotated
  // against the gauge frame by an amount no image measures (the heading, docs/calibration.md).
  // Aligned, the master's rays show what the fit got wrong, and the slave base is compared in the
  // frame the fitted master actually defines. Only master rays set the rotation.
  if (!ray_pairs.empty()) {
    Eigen::Matrix3d b = Eigen::Matrix3d::Zero();
    for (const auto& [fitted_ray, true_ray] : ray_pairs) b += true_ray * fitted_ray.transpose();
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(b, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d fix = Eigen::Matrix3d::Identity();
    fix(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
    const Eigen::Matrix3d align =
        svd.matrixU() * fix * svd.matrixV().transpose();  // true <- fitted
    double worst = 0, sum2 = 0;
    for (const auto& [fitted_ray, true_ray] : ray_pairs) {
      const Eigen::Vector3d ra = align * fitted_ray;
      const double err = std::atan2(ra.cross(true_ray).norm(), ra.dot(true_ray));
      worst = std::max(worst, err);
      sum2 += err * err;
    }
    const Eigen::Vector3d rot_err = rotation_vector(
        (align * fit.slave.world_from_base().linear()).transpose() * f_from_slave_base.linear());
    const Eigen::Vector3d pos_err =
        align * fit.slave.world_from_base().translation() - f_from_slave_base.translation();
    // The slave's boresight and camera centre over its joint range (what ranging and pointing
    // use), fitted (aligned) against true in the fit frame.
    Eigen::Isometry3d align_pose = Eigen::Isometry3d::Identity();
    align_pose.linear() = align;
    const SlaveSweep sweep = slave_sweep(fit.slave, slave_te, align_pose, world_from_f.inverse());
    const Eigen::Vector3d frame = rotation_vector(align);
    j["aligned"] = {
        {"frame_rotation_mrad", {frame.x() * 1e3, frame.y() * 1e3, frame.z() * 1e3}},
        {"master_ray_error_mrad",
         {{"rms", std::sqrt(sum2 / static_cast<double>(ray_pairs.size())) * 1e3},
          {"max", worst * 1e3}}},
        {"slave_base_rotation_error_mrad",
         {rot_err.x() * 1e3, rot_err.y() * 1e3, rot_err.z() * 1e3}},
        {"slave_pan_zero_error_mrad", rot_err.z() * 1e3},
        {"slave_base_position_error_mm", mm(pos_err)},
        {"slave_base_position_error_norm_mm", pos_err.norm() * 1e3},
        {"slave_boresight_error_mrad",
         {{"rms", sweep.rms_rad * 1e3}, {"max", sweep.max_rad * 1e3}, {"joints", sweep.joints}}},
        {"slave_camera_centre_error_max_mm", sweep.centre_max_m * 1e3}};
  }
  return j;
}

namespace {
// The kinematics the simulator's images show: the scenario's gimbal with its camera offset zero
// (static scenery is rendered from the gimbal centre).
core::GimbalKinematics rendered_kinematics(const sim::GimbalSpec& g) {
  Eigen::Isometry3d wb = Eigen::Isometry3d::Identity();
  wb.translation() = g.position_m;
  wb.linear() = Eigen::AngleAxisd(-g.base_yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  core::GimbalOffsets o = g.offsets;
  o.camera_offset_m.setZero();
  return core::GimbalKinematics(wb, o);
}
}  // namespace

std::optional<core::JointAngles> centre_slave_on(const sim::Scenario& scenario,
                                                 const Eigen::Vector3d& enu_m,
                                                 const core::JointAngles& near) {
  const core::InverseResult r = rendered_kinematics(scenario.slave).point_at(enu_m, near);
  if (!r.ok()) return std::nullopt;
  return r.joints;
}

namespace {

// Where a gimbal's camera (true rig and lens at its scenario zoom) sees a world point.
std::optional<Eigen::Vector2d> sight_point(const sim::Scenario& scenario,
                                           const sim::GimbalSpec& gimbal, const char* camera,
                                           const core::JointAngles& joints,
                                           const Eigen::Vector3d& enu_m) {
  const Eigen::Isometry3d wc = rendered_kinematics(gimbal).world_from_camera(joints);
  const sim::CameraSpec* mc = scenario.camera(camera);
  if (mc == nullptr) return std::nullopt;
  const auto cam = sim::CameraRenderer::make_model(*mc, mc->lens.zoom);
  const Eigen::Vector3d in_camera = wc.inverse() * enu_m;
  const std::optional<Eigen::Vector2d> px = cam->project(in_camera);
  if (!px || px->x() < 0 || px->y() < 0 || px->x() > mc->width || px->y() > mc->height) {
    return std::nullopt;
  }
  return px;
}

}  // namespace

std::optional<Eigen::Vector2d> sight_landmark(const sim::Scenario& scenario,
                                              const core::JointAngles& master,
                                              const Eigen::Vector3d& enu_m) {
  return sight_point(scenario, scenario.master, "master", master, enu_m);
}

std::optional<Eigen::Vector2d> sight_in_slave(const sim::Scenario& scenario,
                                              const core::JointAngles& slave,
                                              const Eigen::Vector3d& enu_m) {
  return sight_point(scenario, scenario.slave, "slave", slave, enu_m);
}

}  // namespace ptz::calibration
