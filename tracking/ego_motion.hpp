// Ego-motion of the master: its orientation at each exposure (encoder samples interpolated to the
// exposure time) and the pixel geometry of the master camera at a working scale.
//
// The image motion between two exposures of a rotating camera is the homography H = K R K^-1 for a
// pinhole; with a lens model it is: undistort (unproject), rotate, redistort (project). We evaluate
// that exactly on a coarse grid and interpolate bilinearly between grid points (the map is smooth;
// the interpolation error is far below 0.01 px at the default grid step).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <deque>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>

#include "core/camera.hpp"
#include "core/gimbal.hpp"

namespace ptz::tracking {

// One encoder sample of the master gimbal: joint angles latched at `measured_at_ns`
// (steady_clock ns).
struct JointSample {
  int64_t measured_at_ns = 0;
  core::JointAngles joints;
};

// Keeps the recent encoder samples of the master and returns its camera orientation at any
// exposure time inside (or slightly beyond) the buffered span.
class PoseBuffer {
 public:
  struct Options {
    size_t capacity = 256;                 // samples kept
    int64_t max_extrapolation_ns = 20'000'000;  // beyond the newest sample: hold, at most this
    void check() const;
  };
  PoseBuffer(const core::GimbalKinematics& gimbal, const Options& options);
  explicit PoseBuffer(const core::GimbalKinematics& gimbal) : PoseBuffer(gimbal, Options{}) {}

  // Samples must arrive in time order; an out-of-order sample is dropped (returns false).
  bool push(const JointSample& sample);
  // Joint angles linearly interpolated to `t_ns` (pan interpolated along the shortest way);
  // nullopt when the buffer is empty, t is before the oldest sample, or more than
  // max_extrapolation_ns after the newest.
  std::optional<core::JointAngles> joints_at(int64_t t_ns) const;
  // Rotation world_from_camera at `t_ns` (translation of the camera ignored: far scene).
  std::optional<Eigen::Matrix3d> world_from_camera_at(int64_t t_ns) const;

 private:
  core::GimbalKinematics gimbal_;
  Options options_;
  std::deque<JointSample> samples_;
};

// The master camera seen at a working scale s: working pixel (u, v) has its centre at
// full-resolution pixel ((u + 0.5) / s - 0.5, (v + 0.5) / s - 0.5).
class WorkingCamera {
 public:
  WorkingCamera(const core::CameraModel& camera, double effective_scale, cv::Size working_size);

  cv::Size size() const { return size_; }
  double scale() const { return scale_; }
  double focal_px() const { return focal_px_; }  // mean of fx, fy at working scale
  const core::CameraModel& camera() const { return *camera_; }

  Eigen::Vector2d to_full(const Eigen::Vector2d& working) const {
    return (working.array() + 0.5) / scale_ - 0.5;
  }
  Eigen::Vector2d to_working(const Eigen::Vector2d& full) const {
    return (full.array() + 0.5) * scale_ - 0.5;
  }
  // Working pixel of a camera-frame direction (nullopt where the lens model has none).
  std::optional<Eigen::Vector2d> project(const Eigen::Vector3d& dir_in_camera) const;
  core::UnprojectResult unproject(const Eigen::Vector2d& working) const;

 private:
  std::shared_ptr<const core::CameraModel> camera_;
  double scale_;
  cv::Size size_;
  double focal_px_;
};

// Dense map over a rectangle of destination pixels, filled by evaluating `fn(x, y) -> source xy`
// exactly on a grid of `step` pixels (with one grid point beyond each side) and interpolating
// bilinearly in between. Output: CV_32FC2, roi.size(), a view into `storage` (kept by the caller
// between calls: no allocation once it is large enough); a grid point where fn returns nullopt
// becomes (-1e6, -1e6) so that remap treats the neighbourhood as outside the source.
template <typename Fn>
void fill_grid_map(const cv::Rect& roi, int step, Fn&& fn, cv::Mat* map, cv::Mat* grid_buffer,
                   cv::Mat* storage);
// The same with storage of its own (allocated per call).
template <typename Fn>
void fill_grid_map(const cv::Rect& roi, int step, Fn&& fn, cv::Mat* map, cv::Mat* grid_buffer);

}  // namespace ptz::tracking

#include "tracking/ego_motion_impl.hpp"
