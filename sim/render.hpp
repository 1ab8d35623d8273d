// Renders one camera's frames: the backdrop panorama warped through the camera's lens model from
// the gimbal's actual pose, the moving objects ray-cast on top (with occlusion by the backdrop and
// 2x2 anti-aliasing), motion blur while slewing (box filter along the image motion), illumination and cloud shadows, then sensor noise
// (shot, read) and ADC quantisation. Mono8 or BayerRG8 (RGGB) output.
//
// Cost: the per-pixel panorama coordinates are interpolated from a coarse grid of lens directions
// (kGridStepPx) rotated per frame, and the warp is one cv::remap with fixed-point maps. Noise uses a
// pre-drawn table of normals read at random offsets. Everything is seeded from the scenario seed,
// the camera and the frame index: the same inputs give the same bytes.
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <functional>
#include <memory>
#include <opencv2/core.hpp>
#include <vector>

#include "core/camera.hpp"
#include "sim/scenario.hpp"
#include "sim/world.hpp"

namespace ptz::sim {

// The renderer's SIMD paths (AVX2, chosen at run time when the CPU has it) give the same bytes as
// its scalar reference paths. Tests switch them off to compare; default on. Process-wide.
void set_render_simd(bool enabled);
bool render_simd();
// True when render_simd() and this CPU runs the AVX2 paths.
bool render_uses_avx2();

// The true pose of a camera at a time (seconds since scenario start).
using PoseAt = std::function<Eigen::Isometry3d(double t_s)>;

// One row run of a target's mask: pixels [x, x + length) of row y.
struct MaskRun {
  int y = 0, x = 0, length = 0;
};

// Ground truth of one target in one frame.
struct TargetTruth {
  int target_index = 0;
  Eigen::Vector3d centre_m = Eigen::Vector3d::Zero();  // world ENU at exposure mid-point
  bool in_front = false;           // centre in front of the camera and projectable
  Eigen::Vector2d centre_px = Eigen::Vector2d::Zero();
  // Bounding box (pixels, inclusive-exclusive in continuous coordinates) of the projections of the
  // target's 3D box corners through the lens model; may extend past the image. Empty if not in front.
  double box_x0 = 0, box_y0 = 0, box_x1 = 0, box_y1 = 0;
  bool in_image = false;           // box overlaps the image
  double visible_px = 0.0;         // rendered coverage (after occlusion), in pixels
  std::vector<MaskRun> mask;       // pixels with coverage >= 0.5 (only when masks are requested)
};

struct RenderOptions {
  bool masks = false;  // fill TargetTruth::mask
};

class CameraRenderer {
 public:
  static constexpr int kGridStepPx = 16;
  static constexpr double kBlurStepPx = 1.5;  // one sub-exposure per this much image motion
  static constexpr int kMaxBlurSamples = 64;          // blur length cap: 64 * kBlurStepPx
  static constexpr int kMaxDiagonalBlurSamples = 12;  // shifted copies for diagonal motion

  // `camera_index` decorrelates the noise of the two cameras. The panorama and world must outlive
  // the renderer.
  CameraRenderer(const CameraSpec& spec, const World& world, const Panorama& panorama,
                 int camera_index, RenderOptions options = {});

  const CameraSpec& spec() const { return spec_; }
  // The true lens model (at the scenario's zoom, or the last set_zoom()).
  const core::CameraModel& model() const { return *model_; }
  // The lens at another zoom position (a zoom drive moved it): rebuilds the model and the lens
  // grid, and drops the cached backdrop. No-op when the position is unchanged. Not thread-safe
  // (call from the rendering thread, before render()).
  void set_zoom(double zoom);
  double zoom() const { return zoom_; }

  // Renders the frame whose exposure is centred at t_mid_s into `out` (width*height bytes, Mono8 or
  // BayerRG8 as configured). `truth` receives one entry per target. Not thread-safe (scratch buffers).
  void render(const PoseAt& world_from_camera, double t_mid_s, std::uint64_t frame_index,
              std::uint8_t* out, std::vector<TargetTruth>* truth);

  // Builds the lens model of a camera spec at a zoom position.
  static std::unique_ptr<core::CameraModel> make_model(const CameraSpec& spec, double zoom);

  // Largest angle between the optical axis and any image corner (for panorama padding).
  static double max_field_angle(const core::CameraModel& model);

 private:
  template <typename Pixel>
  void render_sample(const Eigen::Isometry3d& world_from_camera, double t_s, cv::Mat* image,
                     std::vector<TargetTruth>* truth, bool record);
  void build_maps(const Eigen::Matrix3d& world_from_camera_rotation);
  void build_grid_dirs();
  Eigen::Vector3f grid_dir(double x, double y) const;
  void rebuild_noise_lut(double gain, int quant_step);
  void apply_noise_lut(const cv::Mat& radiance, std::uint64_t frame_index, std::uint8_t* out);
  void blur_shifts(const Eigen::Vector2d& motion_px, int samples, int channels);
  void apply_noise(const cv::Mat& radiance, double global_gain, std::uint64_t frame_index,
                   std::uint8_t* out);

  CameraSpec spec_;
  const World* world_;
  const Panorama* pano_;
  [[maybe_unused]] int camera_index_;  // (the noise seed is derived from it at construction)
  RenderOptions options_;
  std::unique_ptr<core::CameraModel> model_;
  double zoom_ = 0.0;  // zoom position model_ is at
  int grid_w_ = 0, grid_h_ = 0;
  std::vector<Eigen::Vector3f> grid_dirs_;  // unit directions in the camera frame, row-major
  std::vector<float> grid_u_, grid_v_;      // per frame: panorama coordinates of grid nodes
  cv::Mat map_xy_, map_frac_;               // CV_16SC2, CV_16UC1 remap tables
  cv::Mat sample_, accum_, radiance_;
  cv::Mat cloud_grid_, cloud_full_, shaded_;  // cloud shadows: light at grid nodes, per pixel; result
  std::vector<std::uint8_t> normals_;       // quantised standard normals (LUT column index)
  std::vector<std::uint8_t> noise_lut_;     // [value][normal] -> output DN
  double noise_lut_gain_ = -1.0;            // gain noise_lut_ was built for
  cv::Mat backdrop_;                        // warped panorama for backdrop_rotation_
  Eigen::Matrix3d backdrop_rotation_ = Eigen::Matrix3d::Zero();
  bool backdrop_valid_ = false;
  std::vector<ObjectState> objects_;
  std::uint64_t seed_;
};

}  // namespace ptz::sim
