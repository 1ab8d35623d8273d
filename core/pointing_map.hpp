// Pointing maps: where the slave must point, given where the target is in the master image.
//
// A query carries the master's encoder joint angles at exposure time, the target's master pixel
// (distorted, as measured; pixel (0,0) is the centre of the top-left pixel) and, optionally, a range
// estimate (metres from the master camera centre along the pixel's ray, with its 1-sigma). The answer
// is the slave's encoder joint angles plus a predicted pointing error (1-sigma angle between the
// slave boresight and the target direction).
//
// Three models (see docs/pointing-map.md for their fitting, error budgets and the file format):
//  - HomographyLut: the published look-up table, per master pan/tilt node a 3x3 homography from
//    master pixel to slave (pan - master pan, tilt); elements interpolated bilinearly over the grid.
//    Exact only for targets on the calibration plane, and then only approximately (pan/tilt are
//    not projective functions of the pixel).
//  - DirectionLut: per node a homography from master pixel (or undistorted master ray) to the
//    slave's nominal unit direction, which is exact on the calibration plane for an ideal slave;
//    the four node directions are blended and renormalised.
//  - RigModel: the physical model (master camera + both gimbals' kinematics); valid at any depth
//    given a range, otherwise it intersects the ray with the calibration / ground plane.
//
// Every query is real-time safe: no allocation, no exceptions, no locks.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <memory>
#include <optional>
#include <string_view>
#include <vector>

#include "core/camera.hpp"
#include "core/gimbal.hpp"
#include "core/triangulation.hpp"

namespace ptz::core {

// How a range estimate's error is distributed; the RigModel points at the minimum-mean-square
// inverse range (the slave's parallax is linear in 1/range), which depends on it.
enum class RangeNoise {
  kInverseRange,  // Gaussian in 1/range (triangulation: angle noise): 1/range_m used as is
  kRange,         // Gaussian in range (a rangefinder's "+-5 %"): 1/range_m biased by ~(sigma/r)^2
};

struct RangeEstimate {
  double range_m = 0.0;  // from the master camera centre along the pixel's ray
  double sigma_m = 0.0;  // 1-sigma of range_m
  RangeNoise noise = RangeNoise::kInverseRange;
};

struct PointingQuery {
  JointAngles master;                   // master encoder angles at the exposure mid-point
  Eigen::Vector2d master_pixel{0, 0};   // measured (distorted) pixel of the target
  std::optional<RangeEstimate> range;   // absent: the model uses its calibration/ground plane
  JointAngles slave_current;            // picks the slave pan branch (continuous pan)
};

enum class PointingStatus {
  kOk,
  kOutsideGrid,         // master joints outside the LUT grid: clamped to the edge (usable, worse)
  kInvalidInput,        // NaN/Inf input or non-positive range
  kUnprojectFailed,     // master pixel outside the invertible part of the lens model
  kNoPlaneIntersection, // no range and the ray does not meet the plane in front of the camera
  kInverseFailed,       // the slave gimbal cannot point there (limits / no convergence)
};
const char* to_string(PointingStatus status);

struct PointingResult {
  JointAngles slave;                // slave encoder joint angles; pan wrapped to (-pi, pi]
  double predicted_error_rad = 0.0; // 1-sigma pointing error predicted by the model
  PointingStatus status = PointingStatus::kInvalidInput;
  bool used_range = false;          // the range estimate was used (else the plane)
  // True when the slave may be commanded with `slave` (kOutsideGrid is degraded but usable).
  bool usable() const {
    return status == PointingStatus::kOk || status == PointingStatus::kOutsideGrid;
  }
};

enum class PointingModelKind { kHomographyLut, kDirectionLut, kRigModel };
const char* to_string(PointingModelKind kind);
// Parses "HomographyLut", "DirectionLut", "RigModel"; nullopt for anything else.
std::optional<PointingModelKind> pointing_model_kind_from_string(std::string_view name);

class PointingMap {
 public:
  virtual ~PointingMap() = default;
  virtual PointingModelKind kind() const = 0;
  // Real-time safe: never allocates or throws.
  virtual PointingResult query(const PointingQuery& query) const noexcept = 0;
  // Bytes of model data held (tables, parameters), for the memory/accuracy trade-off.
  virtual std::size_t memory_bytes() const = 0;
};

// Regular grid of master (pan, tilt) encoder nodes. Node (i, j) sits at pan_min + i*pan_step,
// tilt_min + j*tilt_step; nodes are stored row-major by tilt: index = j*pan_count + i. Pan is
// taken modulo 2*pi relative to pan_min, so a grid may straddle +-180 deg; when pan_count*pan_step
// equals 2*pi the grid closes on itself (the last cell interpolates between the last and the
// first column).
struct LutGrid {
  double pan_min_rad = 0.0;
  double pan_step_rad = 0.0;
  int pan_count = 0;
  double tilt_min_rad = 0.0;
  double tilt_step_rad = 0.0;
  int tilt_count = 0;

  void check() const;  // throws std::invalid_argument: at least 2x2 nodes, positive finite steps
  int node_count() const { return pan_count * tilt_count; }
  int index(int i, int j) const { return j * pan_count + i; }
  double pan_of(int i) const { return pan_min_rad + pan_step_rad * i; }
  double tilt_of(int j) const { return tilt_min_rad + tilt_step_rad * j; }
  bool closes_pan() const;

  // Bilinear cell of a master joint position: corner nodes and weights.
  struct Cell {
    int node[4] = {0, 0, 0, 0};         // (i0,j0), (i1,j0), (i0,j1), (i1,j1)
    double weight[4] = {1, 0, 0, 0};
    bool inside = true;                 // false: clamped to the grid edge
  };
  Cell locate(const JointAngles& master) const noexcept;
};

// What the LUTs know about their own error: the fit's on-plane RMS and, when known, the baseline
// and calibration-plane range that let them predict their off-plane (parallax) error from a range.
struct LutErrorModel {
  double on_plane_rms_rad = 0.0;
  double baseline_m = 0.0;        // 0: unknown (no off-plane prediction)
  double plane_range_m = 0.0;     // typical master-to-plane range of the calibration
  double predicted(const std::optional<RangeEstimate>& range) const noexcept;
};

// Nominal (offset-free) master camera rotation in its base frame for encoder angles: the frame in
// which the LUTs express slave directions so that neighbouring nodes agree closely.
Eigen::Matrix3d nominal_base_from_camera(const JointAngles& joints);
// Nominal gimbal direction of encoder angles, (sin p cos t, cos p cos t, sin t), and its inverse
// by atan2 (pan in (-pi, pi]).
Eigen::Vector3d nominal_direction(const JointAngles& joints);
JointAngles nominal_joints(const Eigen::Vector3d& dir);

class HomographyLut final : public PointingMap {
 public:
  // nodes[index]: (slave pan - master pan, slave tilt, 1) ~ H * (u, v, 1), gauge h33 = 1.
  // Throws std::invalid_argument if sizes mismatch, an element is not finite or h33 != 1.
  HomographyLut(const LutGrid& grid, std::vector<Eigen::Matrix3d> nodes,
                const LutErrorModel& error = {});
  PointingModelKind kind() const override { return PointingModelKind::kHomographyLut; }
  PointingResult query(const PointingQuery& query) const noexcept override;
  std::size_t memory_bytes() const override;
  const LutGrid& grid() const { return grid_; }
  const std::vector<Eigen::Matrix3d>& nodes() const { return nodes_; }
  const LutErrorModel& error_model() const { return error_; }

 private:
  LutGrid grid_;
  std::vector<Eigen::Matrix3d> nodes_;
  LutErrorModel error_;
};

class DirectionLut final : public PointingMap {
 public:
  // How to combine the four corner nodes of a cell.
  enum class Interpolation {
    kDirection,  // blend the four unit directions H_k x / |H_k x| and renormalise (default)
    kElements,   // blend the matrix elements (unit Frobenius norm, sign fixed) then apply
  };
  // nodes[index]: d ~ H * x where x = (u, v, 1) for the raw pixel, or x = the master camera's
  // unprojected unit ray when `master_camera` is given; d is the slave's nominal direction
  // (nominal_direction of the slave encoder angles) expressed in nominal_base_from_camera of the
  // master node's encoder angles. Gauge: |H|_F = 1 and d positive along the node's mean direction.
  DirectionLut(const LutGrid& grid, std::vector<Eigen::Matrix3d> nodes,
               const LutErrorModel& error = {}, Interpolation interpolation = Interpolation::kDirection,
               std::shared_ptr<const CameraModel> master_camera = nullptr);
  PointingModelKind kind() const override { return PointingModelKind::kDirectionLut; }
  PointingResult query(const PointingQuery& query) const noexcept override;
  std::size_t memory_bytes() const override;
  const LutGrid& grid() const { return grid_; }
  const std::vector<Eigen::Matrix3d>& nodes() const { return nodes_; }
  const LutErrorModel& error_model() const { return error_; }
  Interpolation interpolation() const { return interpolation_; }
  const CameraModel* master_camera() const { return master_camera_.get(); }
  void set_interpolation(Interpolation i) { interpolation_ = i; }

 private:
  LutGrid grid_;
  std::vector<Eigen::Matrix3d> nodes_;
  LutErrorModel error_;
  Interpolation interpolation_;
  std::shared_ptr<const CameraModel> master_camera_;
};

// Planes (normal . x = offset_m, in the rig's world frame) are core::Plane of core/triangulation.hpp.

struct RigErrorModel {
  double on_plane_rms_rad = 0.0;   // held-out / fit RMS on the calibration plane
  double off_plane_rms_rad = 0.0;  // model error with a perfect range (offsets poorly observed)
};

class RigModel final : public PointingMap {
 public:
  // `rig` in the fit's world frame (the master base frame); `plane` used when no range is given.
  // Throws std::invalid_argument if the camera is null or the plane normal is not unit.
  RigModel(const Rig& rig, std::shared_ptr<const CameraModel> master_camera, const Plane& plane,
           const RigErrorModel& error = {});
  PointingModelKind kind() const override { return PointingModelKind::kRigModel; }
  PointingResult query(const PointingQuery& query) const noexcept override;
  std::size_t memory_bytes() const override;
  const Rig& rig() const { return rig_; }
  const CameraModel& master_camera() const { return *master_camera_; }
  std::shared_ptr<const CameraModel> master_camera_ptr() const { return master_camera_; }
  const Plane& plane() const { return plane_; }
  const RigErrorModel& error_model() const { return error_; }

  // The master ray of a query (world frame): origin and unit direction; false if unprojection fails.
  bool master_ray(const JointAngles& master, const Eigen::Vector2d& pixel, Eigen::Vector3d* origin,
                  Eigen::Vector3d* dir) const noexcept;

 private:
  Rig rig_;
  std::shared_ptr<const CameraModel> master_camera_;
  Plane plane_;
  RigErrorModel error_;
};

}  // namespace ptz::core
