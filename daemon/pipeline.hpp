// The tracking pipeline of ptztrackd, free of clocks so that the same code runs in the real-time
// daemon and on the simulator's virtual clock. Three callers may run concurrently, one thread each:
// master vision (on_master_frame), slave vision (on_slave_frame) and control (on_*_joints, select,
// control_step, master_goal). The heavy work (detection, locating, template cuts) runs outside any
// lock; the shared state is updated under a short lock, and control reads a small published copy,
// so a control cycle never waits for a frame.
//
//   master frame + master pose at exposure -> Detector -> Tracker (world az/el) -> TargetSelector
//   slave frame + slave pose at exposure   -> SlaveLocator (template from the master) ->
//        slave ray; master ray (track predicted to the slave exposure) -> triangulation -> range
//   control tick -> PointingController (prediction, latency, feedback) over the PointingMap
//
// Times are steady-clock (or virtual) nanoseconds of *measurement*: exposure mid-points and encoder
// latch times. Angles in radians, world frame ENU.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "control/pointing_controller.hpp"
#include "core/camera.hpp"
#include "core/gimbal.hpp"
#include "core/pointing_map.hpp"
#include "core/triangulation.hpp"
#include "core/zoom_lens.hpp"
#include "daemon/range_gate.hpp"
#include "tracking/detector.hpp"
#include "tracking/ego_motion.hpp"
#include "tracking/selection.hpp"
#include "tracking/slave_locator.hpp"
#include "tracking/tracker.hpp"

namespace ptz::daemon {

// What the calibration says about the rig.
struct PipelineModels {
  std::shared_ptr<const core::CameraModel> master_camera;  // full resolution
  std::shared_ptr<const core::CameraModel> slave_camera;   // at the slave's current zoom
  core::GimbalKinematics master_gimbal, slave_gimbal;      // world (ENU) frame
  std::shared_ptr<const core::PointingMap> pointing_map;
  // The slave's zoom lens (zoom loop only; else null): the slave frames are then seen through the
  // intrinsics at the zoom axis's measured position at their exposure (on_slave_zoom), not
  // through slave_camera.
  std::shared_ptr<const core::ZoomLens> slave_zoom_lens;
};

// What the zoom policy needs from the selected track (control thread, TrackingPipeline::zoom_input).
struct ZoomInput {
  bool has_track = false;
  double angular_size_rad = std::numeric_limits<double>::quiet_NaN();  // master blob extent
  double angular_sigma_rad = std::numeric_limits<double>::quiet_NaN();  // track's 1-sigma
};

struct PipelineOptions {
  tracking::DetectorOptions detector;
  tracking::TrackerOptions tracker;
  tracking::SelectionOptions selection;
  tracking::SlaveLocatorOptions locator;
  tracking::RegionOptions master_region;   // keep the selected target inside this master region
  control::PointingOptions pointing;
  core::TriangulationOptions triangulation;
  tracking::CrossViewOptions cross_view;   // the slave's located point found in the master frame
  double slave_locate_sigma_px = 0.7;      // 1-sigma of the locator's centre, slave pixels
  double encoder_sigma_rad = 3e-5;         // joint angle noise of either gimbal (1-sigma)
  // Master ray from the cross-view match: 1-sigma of the matched master pixel (full resolution).
  double master_match_sigma_px = 0.25;
  // Master ray from the track alone (no match): the blob centroid's error against the target's
  // centre, full-resolution master pixels (measured on the default scenario: 1.3-1.5 px RMS, from
  // the blob's quantisation at working scale 1/2 and parts of the target lost against the
  // background; the track's filter sigma does not contain it).
  double master_centroid_sigma_px = 1.5;
  // Exposure time-stamp uncertainty of either camera (1-sigma); times the target's angular rate.
  double timestamp_sigma_s = 2e-4;
  // A slave frame is paired with the master frame whose exposure is nearest, when within this;
  // otherwise with the nearest one available (prediction by the track's rate, its uncertainty
  // added to the master sigma).
  double pair_max_dt_s = 0.01;
  // Epipolar consistency: the two rays must meet; their miss angle across the epipolar plane above
  // this many sigmas means the locator found something else (no range).
  double epipolar_gate_sigmas = 4.0;
  // Without a cross-view match the master ray is the track's (sigma ~ master_centroid_sigma_px):
  // ranges from it are ~5x less precise and not protected against locator mistakes along the
  // epipolar line. Off by default: no range then.
  bool range_without_match = false;
  double range_max_age_s = 1.0;            // older ranges are not used for pointing
  // Closed loop only while the master sees the target: once the track has missed more master
  // frames in a row than this, the locator's template is stale and the target may be hidden (a
  // tree, a house corner), and its best match is the occluder; the slave then follows the track.
  int feedback_max_master_misses = 2;
  RangeGateOptions range_gate;             // a range far from the track's recent ones: no range
  // Zoom loop: the master blob's extent (noisy frame to frame: segmentation, quantisation at the
  // working scale) is smoothed in log with this time constant before the zoom policy sees it.
  double zoom_size_smoothing_s = 1.0;
  void check() const;                      // throws std::invalid_argument naming the field
};

// The selected target as the slave last saw it.
struct TargetReport {
  std::uint64_t track_id = 0;
  std::int64_t time_ns = 0;                // slave exposure mid-point
  tracking::LocateStatus located = tracking::LocateStatus::kNoTemplate;
  double confidence = 0.0;
  double offset_pan_rad = 0.0, offset_tilt_rad = 0.0;  // joint change that centres the target
  core::TriangulationStatus triangulation = core::TriangulationStatus::kInvalidInput;
  double range_m = 0.0, range_sigma_m = 0.0;           // from the master camera centre
  Eigen::Vector3d position_in_world = Eigen::Vector3d::Zero();
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
  // Diagnosis: the two rays that were triangulated (world frame) and the slave pixel located.
  core::Ray master_ray, slave_ray;
  Eigen::Vector2d slave_pixel = Eigen::Vector2d::Zero();
  double master_prediction_s = 0.0;  // master frame exposure -> slave exposure (s)
  bool master_matched = false;       // master ray from the cross-view match (else the track)
  bool epipolar_rejected = false;    // the rays missed each other (triangulation kInvalidInput)
  bool range_gated = false;          // the range disagreed with the track's recent ones (no range)
  double epipolar_miss_sigmas = 0.0; // miss angle across the epipolar plane / its sigma
  double master_match_score = 0.0;
  std::int64_t range_time_ns = 0;    // slave exposure the range belongs to
  std::uint64_t range_serial = 0;    // incremented whenever the range fields change
  // The range was paired with an older master frame (the one exposed nearest the slave frame had
  // not arrived yet); it is replaced (same range_time_ns, range_serial + 1) when that one arrives.
  bool range_provisional = false;
  // Zoom loop: the zoom position (encoder counts) and focal length (px) this frame was seen at.
  double slave_zoom = std::numeric_limits<double>::quiet_NaN();
  double slave_focal_px = std::numeric_limits<double>::quiet_NaN();
  bool has_range() const { return triangulation == core::TriangulationStatus::kValid; }
};

class TrackingPipeline {
 public:
  TrackingPipeline(PipelineModels models, const PipelineOptions& options, cv::Size master_size,
                   tracking::PixelFormat master_format);
  ~TrackingPipeline();
  TrackingPipeline(const TrackingPipeline&) = delete;
  TrackingPipeline& operator=(const TrackingPipeline&) = delete;

  // Encoder samples, in time order per gimbal.
  void on_master_joints(std::int64_t measured_at_ns, const core::JointAngles& joints);
  void on_slave_joints(std::int64_t measured_at_ns, const core::JointAngles& joints);
  // Zoom axis samples (zoom loop), in time order: encoder counts. No allocation.
  void on_slave_zoom(std::int64_t measured_at_ns, double zoom_encoder);
  // The selected track's angular size and uncertainty for the zoom policy. Real-time safe (the
  // control input's lock, a copy of three numbers).
  ZoomInput zoom_input() const;

  // Master vision: detection, tracking, selection. Frames whose pose is unknown are skipped
  // (returns false). Then, from the same thread with `image` still valid, cut_master_template():
  // the slave locator's template is cut after the control input is out, off the set-point's path.
  bool on_master_frame(const cv::Mat& image, std::int64_t exposure_ns);
  // A fresh template of the selected target from the last master frame, if it was detected there.
  void cut_master_template();
  // Slave vision: locate the selected target, close the loop, triangulate. False when there is no
  // selected target or no pose for this exposure.
  bool on_slave_frame(const cv::Mat& slave_gray, std::int64_t exposure_ns);

  // Control tick: the slave set-point (inside the soft limits). Real-time safe: takes only the
  // lock of the published control input (a copy of a few numbers).
  control::PointingCommand control_step(std::int64_t now_ns, double dt_s);
  // The next control_step starts again from the slave's measured joints (after the drives were
  // stopped and enabled again, the last set-point is no longer where the slave is). Control thread.
  void restart_control() { controller_started_ = false; }
  // Where the master should point to keep the selected target in its region, if it must move.
  std::optional<core::JointAngles> master_goal() const;

  void select(std::optional<std::uint64_t> track_id);
  std::optional<std::uint64_t> selected() const;

  // Copies, safe while the vision threads run.
  TargetReport report_snapshot() const;
  // The report's range_serial alone: callers copy the report only when it changed.
  std::uint64_t range_serial() const;
  // Ranges refused by the range gate so far (PipelineOptions::range_gate).
  std::uint64_t ranges_gated() const;
  std::optional<tracking::Track> selected_track_snapshot() const;

  // References into the state: single-threaded callers only (virtual clock, tests).
  const std::vector<tracking::Track>& tracks() const { return tracker_.tracks(); }
  const std::vector<tracking::Detection>& detections() const { return *detections_; }
  const TargetReport& report() const { return report_; }
  const PipelineModels& models() const { return models_; }

 private:
  class Aim;  // control::SlaveAim over the pointing map
  const tracking::Track* selected_track() const;
  // A master frame kept for the cross-view match (the caller's buffer may be reused).
  struct MasterSnapshot {
    cv::Mat image;
    std::int64_t exposure_ns = 0;
    Eigen::Isometry3d world_from_camera = Eigen::Isometry3d::Identity();
    bool valid = false;
  };
  // A located slave frame waiting for its master frame.
  struct PendingSlave {
    bool valid = false;
    std::uint64_t track_id = 0;
    std::int64_t exposure_ns = 0;
    tracking::SlaveView view;
    core::Ray ray;
  };
  // What control_step needs from the vision threads, published after every state change.
  struct ControlInput {
    bool has_track = false;
    std::uint64_t track_id = 0;
    control::TrackEstimate estimate;  // without range
    bool has_range = false;
    std::uint64_t range_track_id = 0;
    std::int64_t range_time_ns = 0;
    double range_m = 0.0, range_sigma_m = 0.0;
    bool has_offset = false;
    control::SlaveOffset offset;
    std::optional<core::JointAngles> master_goal;
    ZoomInput zoom;
  };
  // Zoom samples (poses lock): a fixed ring, newest at zoom_next_ - 1.
  struct ZoomSample {
    std::int64_t t_ns = 0;
    double zoom = 0.0;
  };
  static constexpr size_t kZoomSamples = 256;  // > 1 s at 250 Hz: covers a frame's latency
  // The zoom at t (interpolated; clamped to the ring's ends); nullopt before the first sample.
  std::optional<double> slave_zoom_at(std::int64_t t_ns) const;
  // State lock held for all of these.
  const MasterSnapshot* nearest_snapshot(std::int64_t t_ns) const;
  // `final`: the best pairing this slave frame gets (else provisional: the observation stays
  // pending for the master frame exposed nearer to it).
  void triangulate_pending(const MasterSnapshot& snapshot, bool final);
  void publish_control_input();

  PipelineModels models_;
  PipelineOptions options_;

  // Encoder samples: written by control, read by both vision threads.
  mutable std::mutex poses_mutex_;
  tracking::PoseBuffer master_poses_, slave_poses_;
  std::int64_t last_master_joint_ns_ = 0, last_slave_joint_ns_ = 0;
  core::JointAngles last_master_joints_, last_slave_joints_;
  std::array<ZoomSample, kZoomSamples> zoom_samples_{};
  size_t zoom_count_ = 0;  // samples ever pushed

  // Profile of master vision (PTZ_MASTER_VISION_PROFILE=FILE: one CSV row per master frame of
  // thread CPU times, written when the pipeline is destroyed; off when unset). Fixed capacity:
  // the vision thread never allocates for it.
  struct MasterVisionProfileRow {
    std::int64_t exposure_ns = 0;
    tracking::DetectorStageCpu stages;
    std::int64_t detect_ns = 0;    // Detector::process
    std::int64_t snapshot_ns = 0;  // full-resolution grey kept for the cross-view match
    std::int64_t track_ns = 0;     // tracker, selection, master goal, control input (state lock)
    std::int64_t total_ns = 0;     // on_master_frame
  };
  static constexpr size_t kProfileRows = 1 << 16;  // 36 min at 30 fps
  std::string profile_path_;
  std::vector<MasterVisionProfileRow> profile_;
  void write_profile() const;

  // Master vision thread only.
  tracking::Detector detector_;
  const std::vector<tracking::Detection>* detections_ = nullptr;
  cv::Mat mask_full_, spare_snapshot_image_;
  // The template to cut from the last master frame (vision thread only): for which track, where,
  // and the frame's full-resolution grey (a header onto its snapshot).
  std::optional<std::uint64_t> template_for_;
  cv::Rect2d template_box_;
  cv::Mat template_source_;
  tracking::PixelFormat master_format_ = tracking::PixelFormat::kMono8;

  // Slave vision thread only.
  tracking::SlaveLocator locator_;

  // Control thread only.
  control::PointingController controller_;
  std::unique_ptr<Aim> aim_;
  bool controller_started_ = false;

  // Shared tracking state (state lock).
  mutable std::mutex state_mutex_;
  tracking::Tracker tracker_;
  std::vector<tracking::HoldRegion> hold_regions_;  // the tracks' regions, for the next frame
  tracking::TargetSelector selector_;
  tracking::TargetTemplate template_;
  std::uint64_t template_track_ = 0;
  std::optional<core::JointAngles> master_goal_;
  // The selected track's angular extent in the last master frame it was detected in.
  std::uint64_t size_track_ = 0;
  double size_rad_ = std::numeric_limits<double>::quiet_NaN();
  std::int64_t size_time_ns_ = 0;  // master exposure of the last size sample
  TargetReport report_;
  std::int64_t last_master_exposure_ns_ = 0;
  control::SlaveOffset last_offset_;
  bool have_offset_ = false;
  std::array<MasterSnapshot, 2> snapshots_;
  RangeGate range_gate_;
  size_t next_snapshot_ = 0;
  PendingSlave pending_;

  // The control input, published under its own lock (held only to copy it).
  mutable std::mutex control_input_mutex_;
  ControlInput control_input_;
};

}  // namespace ptz::daemon
