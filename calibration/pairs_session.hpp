// `ptztrack-calib pairs`: automatic master/slave correspondences on a running rig, through the
// drivers::Camera and drivers::Axis interfaces only (real protocols, the simulator's protocol
// servers, or the simulator's in-process devices on a virtual clock). docs/calibration.md.
//
// For each node of a master pan/tilt grid: the master is slewed there and settles; >= 9
// well-spread, well-textured features are picked in its image (goodFeaturesToTrack, one per cell
// of a grid over the image); for each, the slave is pointed with the best current model (nominal
// kinematics + survey + a running correction learnt from the pairs so far), then the master patch,
// warped by the local master<-slave pixel map (the focal-length ratio, rotation and perspective of
// the current model; for the ground also the ground plane's parallax: both warps are tried and the
// better match kept), is found in the slave image by normalised cross-correlation (coarse at the
// master's scale over the whole slave image, fine at the slave's scale); the slave is re-pointed
// until the offset from its principal point is below tolerance. Recorded per correspondence:
// master encoder angles, master pixel, slave encoder angles, residual offset, zoom, quality (NCC).
#pragma once

#include <Eigen/Core>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "calibration/correspondence.hpp"
#include "calibration/feature_review.hpp"
#include "calibration/heading.hpp"
#include "core/camera.hpp"
#include "core/pointing_map.hpp"
#include "drivers/axis.hpp"
#include "drivers/camera.hpp"

namespace ptz::calibration {

// The devices a session drives. Not owned; configured and activated by the caller.
struct RigDevices {
  drivers::Camera* master_camera = nullptr;
  drivers::Camera* slave_camera = nullptr;
  drivers::Axis* master_pan = nullptr;
  drivers::Axis* master_tilt = nullptr;
  drivers::Axis* slave_pan = nullptr;
  drivers::Axis* slave_tilt = nullptr;
  // Clock of the frames' and axis samples' timestamps (steady_clock ns on a rig, virtual ns in the
  // simulator's virtual mode); used for timeouts and the seconds-per-correspondence figure.
  std::function<drivers::TimeNs()> now_ns;
  // Waiting is done by taking frames (take_latest blocks on a rig; on the virtual clock it advances
  // the simulation), so the session needs no sleep of its own.
  void check() const;  // throws SessionError naming the missing device
};

// What is known about the rig before calibrating: datasheets, survey, the slave's intrinsics.
struct RigNominal {
  std::string rig_name = "rig";  // written into the pairs and the calibration file
  // Master camera guess (datasheet focal length, centred principal point, zero distortion), or
  // the chessboard intrinsics.
  int master_width = 0, master_height = 0;
  core::Pinhole master_pinhole;
  core::BrownConrady master_distortion;
  // Slave camera at the working zoom (zoom session or chessboard): offsets are measured from its
  // principal point and converted to angles with it.
  int slave_width = 0, slave_height = 0;
  core::Pinhole slave_pinhole;
  core::BrownConrady slave_distortion;
  double slave_zoom = 0.0;
  // Slave gimbal centre in the master base frame (survey, m) and the master's height above the
  // ground (m; 0: unknown), used for the first guess of a feature's range.
  Eigen::Vector3d slave_base_m{1.5, 0, 0};
  double master_height_above_ground_m = 0.0;
  double default_range_m = 300.0;  // range guess where the ray does not meet the ground
  void check() const;
  nlohmann::json to_json() const;
  static RigNominal from_json(const nlohmann::json& j, const std::string& where);
};

struct PairsOptions {
  // Master grid (encoder angles).
  core::LutGrid grid;
  int features_per_node = 9;            // >= 9 asked; nodes with fewer usable features are reported
  int cells_x = 4, cells_y = 3;         // feature spread: at most one feature per cell
  double border_fraction = 0.06;        // image border kept free of features
  int template_radius_px = 16;          // master-scale template half size
  double min_texture_stddev = 6.0;      // grey levels: patches flatter than this are not features
  double tolerance_px = 1.5;            // slave offset below which a correspondence is recorded
  int max_iterations = 6;               // re-pointings per feature
  double min_quality = 0.75;            // final NCC below this: rejected
  double min_coarse_ncc = 0.45;         // coarse search: below this the feature is not in view
  double first_search_radius_px = 400;  // slave px around the principal point, first pointing
  double search_radius_px = 60;         // after re-pointing
  double settle_velocity_rad_s = 2e-4;
  double settle_position_rad = 3.5e-4;  // |measured - commanded| at rest (drive repeatability)
  double slew_timeout_s = 15.0;         // an axis that does not settle within this: SessionError
  double frame_timeout_s = 2.0;         // per take_latest call
  int max_frame_failures = 5;           // consecutive failures before SessionError
  int max_drive_recoveries = 20;        // faulted drives reset and re-enabled per session
  double axis_timeout_s = 2.0;  // failed axis reads for this long (and 5 tries): SessionError
  int max_nodes = 0;            // 0: all (tests)
  // After the grid: find every recorded feature again in the other nodes' master images (master
  // patch, NCC within link_search_radius_px of where the current model puts it) and record it
  // there with the same slave measurement and point_id: rotation-only constraints on the master
  // (focal length, distortion, encoder zeros) at no slew time.
  bool link_nodes = true;
  double link_search_radius_px = 40;
  // After the grid: surveyed landmarks to sight (master slewed there, its pixel given or picked by
  // the reviewer, the slave measured like a feature); pairs.json keeps them for `fit`.
  std::vector<LandmarkTarget> landmarks;
  std::string out_dir;
  void check() const;
};

// How the master template is warped into the slave image: by the rotation between the two
// cameras (far scenery), or by the ground plane's homography (near ground: its parallax between
// the gimbals shears the patch). Both are tried; the better match is kept and recorded.
enum class TemplateWarp { kRotation, kGroundPlane };

struct PairRecord {
  Correspondence c;
  TemplateWarp warp = TemplateWarp::kRotation;  // the warp of the recorded match
  int node = 0;                                 // grid index
  bool operator_added = false;                  // manual mode: picked by the operator
  int iterations = 0;                           // slave pointings until within tolerance
  double first_offset_px = 0.0;                 // |offset| after the first (model) pointing
  double seconds = 0.0;                         // clock time spent on it (slews, settling, frames)
};

struct PairsResult {
  std::vector<PairRecord> pairs;  // measured ones first, then the linked observations
  int linked = 0;                 // linked observations (no slew: found in other master images)
  std::vector<LandmarkSighting> landmarks;  // sighted by both gimbals (slave centred on each)
  int features_tried = 0, features_rejected = 0;
  std::vector<std::string> warnings;  // nodes with too few features, lost features, ...
  double total_seconds = 0.0;         // clock time of the session (all slews included)
  double seconds_per_correspondence = 0.0;
  double compute_seconds = 0.0;  // wall-clock CPU-side time (image processing, rendering)
  nlohmann::json report;
  std::vector<Correspondence> correspondences() const;
};

// Runs the session and writes pairs.json, report.json and plots into options.out_dir.
// With a reviewer (manual mode) each node's features are confirmed, dropped or added to by it
// before they are measured, and it may end the grid early (the pairs so far are kept).
// Throws SessionError: device missing or not answering (names it and the timeout), no features at
// all, or fewer than 4 correspondences in total.
PairsResult run_pairs_session(RigDevices& devices, const RigNominal& nominal,
                              const PairsOptions& options, FeatureReviewer* reviewer = nullptr);

// ---- pieces shared with `check` ----------------------------------------------------------------

struct NodeImage {
  int node = 0;
  core::JointAngles master;  // measured encoder angles
  cv::Mat grey;
};

// One measurement: slave pointed at master pixel `pixel` of `master_image` (taken at `master`
// encoder angles) with a first guess `slave_guess`. Returns nullopt (with `why`) if the feature
// was lost or too weak.
class PairMeasurer {
 public:
  PairMeasurer(RigDevices& devices, const RigNominal& nominal, const PairsOptions& options);
  // Slews the master (both axes) and waits until settled and a frame exposed after settling has
  // arrived; fills the frame (grey) and the measured encoder angles.
  void master_to(const core::JointAngles& target, cv::Mat* grey, core::JointAngles* measured);
  // `slave_image`: if given, the slave's image of the recorded measurement.
  std::optional<PairRecord> measure(const cv::Mat& master_grey, const core::JointAngles& master,
                                    const Eigen::Vector2d& pixel,
                                    const core::JointAngles& slave_guess, std::string* why,
                                    cv::Mat* slave_image = nullptr);
  // Where the master pixel `pixel`'s direction at encoder angles `from` shows at `to` (nominal
  // model, rotation only: a re-slew lands within the drives' repeatability); nullopt outside.
  std::optional<Eigen::Vector2d> same_direction_pixel(const core::JointAngles& from,
                                                      const Eigen::Vector2d& pixel,
                                                      const core::JointAngles& to) const;
  // Slave joints predicted by the nominal model for a master pixel (no running correction).
  core::JointAngles predict_nominal(const core::JointAngles& master,
                                    const Eigen::Vector2d& pixel) const;
  double now_s() const;
  // Drives that faulted and were reset and re-enabled, with the fault (one line each).
  const std::vector<std::string>& drive_recoveries() const;
  // The linking step (PairsOptions::link_nodes): sets point_id of pairs[0..n) to their index and
  // appends the linked observations. Returns how many.
  int link_nodes(const std::vector<NodeImage>& images, std::vector<PairRecord>* pairs);

 private:
  struct Impl;
  std::shared_ptr<Impl> impl_;
};

// Features: up to one per cell of a cells_x x cells_y grid, strongest corner with enough texture.
std::vector<Eigen::Vector2d> pick_features(const cv::Mat& grey, const PairsOptions& options);

nlohmann::json pairs_to_json(const std::vector<PairRecord>& pairs, const RigNominal& nominal,
                             const core::LutGrid& grid,
                             const std::vector<LandmarkSighting>& landmarks = {});
struct PairsFile {
  RigNominal nominal;
  core::LutGrid grid;
  std::vector<PairRecord> pairs;
  std::vector<LandmarkSighting> landmarks;  // sighted in the session (slave sighting included)
};
PairsFile read_pairs_file(const std::string& path);

}  // namespace ptz::calibration
