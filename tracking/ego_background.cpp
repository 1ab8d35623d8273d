#include "tracking/ego_background.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/core/hal/intrin.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>

namespace ptz::tracking {

namespace {
constexpr double kSameRotationTol = 1e-10;  // Frobenius norm: the master did not move
constexpr int kFootprintMarginPx = 2;       // canvas pixels around the exact footprint
constexpr int kGainStride = 4;              // subsampling of the gain estimate
constexpr int kMinGainSamples = 200;
constexpr double kGainStepMin = 0.5, kGainStepMax = 2.0;  // of the gain from one frame to the next
// Of the gain against the model's reference; beyond it (a whole dusk) the means follow the light
// at their learning rate.
constexpr double kGainMin = 0.125, kGainMax = 8.0;
constexpr double kGainTrimSigma = 3.0;
constexpr uint8_t kMaxAge = 255;
}  // namespace

EgoBackground::EgoBackground(const WorkingCamera& camera, const EgoBackgroundOptions& options)
    : camera_(camera), options_(options) {
  options_.check();
  const cv::Size img = camera_.size();
  if (options_.ego_motion) {
    canvas_size_ = {static_cast<int>(std::lround(img.width * (1.0 + 2.0 * options_.canvas_padding))),
                    static_cast<int>(std::lround(img.height * (1.0 + 2.0 * options_.canvas_padding)))};
  } else {
    // Without ego-motion the model lives in the image: the canvas is the image itself and the maps
    // are the identity (handled as a fast path in apply()).
    canvas_size_ = img;
  }
  canvas_cu_ = 0.5 * (canvas_size_.width - 1);
  canvas_cv_ = 0.5 * (canvas_size_.height - 1);
  mean_ = cv::Mat::zeros(canvas_size_, CV_32FC1);
  var_ = cv::Mat::zeros(canvas_size_, CV_32FC1);
  age_ = cv::Mat::zeros(canvas_size_, CV_8UC1);
  canvas_labels_ = cv::Mat(canvas_size_, CV_8UC1, cv::Scalar(kLabelUnknown));

  image_layout_ = GridLayout{cv::Rect(0, 0, img.width, img.height), options_.map_grid_step_px};
  if (options_.ego_motion) {
    image_grid_rays_.resize(static_cast<size_t>(image_layout_.rows()) * image_layout_.cols());
    for (int gy = 0; gy < image_layout_.rows(); ++gy) {
      for (int gx = 0; gx < image_layout_.cols(); ++gx) {
        const auto r = camera_.unproject({image_layout_.x(gx), image_layout_.y(gy)});
        image_grid_rays_[static_cast<size_t>(gy) * image_layout_.cols() + gx] =
            r.ok() ? r.dir_in_camera : Eigen::Vector3d::Zero();
      }
    }
  }
  if (options_.ego_motion) {
    // Every buffer a move or a re-anchoring needs, allocated and touched now: allocated in the
    // middle of tracking, their page faults cost milliseconds (one re-anchoring took 83 ms).
    const cv::Rect whole_canvas(0, 0, canvas_size_.width, canvas_size_.height);
    reserve_grid_storage(image_layout_.roi, options_.map_grid_step_px, &image_map_storage_);
    reserve_grid_storage(whole_canvas, options_.map_grid_step_px, &canvas_to_image_storage_);
    reserve_grid_storage(whole_canvas, options_.map_grid_step_px, &anchor_map_storage_);
    mean_spare_ = cv::Mat::zeros(canvas_size_, CV_32FC1);
    var_spare_ = cv::Mat::zeros(canvas_size_, CV_32FC1);
    age_spare_ = cv::Mat::zeros(canvas_size_, CV_8UC1);
    label_index_ = cv::Mat::zeros(img, CV_32SC1);
    roi_valid_storage_ = cv::Mat::zeros(canvas_size_, CV_8UC1);
    warped_storage_ = cv::Mat::zeros(canvas_size_, CV_8UC1);
  }
}

Eigen::Vector2d EgoBackground::canvas_from_dir(const Eigen::Vector3d& d) const {
  const double f = camera_.focal_px();
  const double tx = std::atan2(d.x(), d.z());
  const double ty = std::atan2(d.y(), std::hypot(d.x(), d.z()));
  return {canvas_cu_ + f * tx, canvas_cv_ + f * ty};
}

Eigen::Vector3d EgoBackground::dir_from_canvas(double u, double v) const {
  const double f = camera_.focal_px();
  const double tx = (u - canvas_cu_) / f, ty = (v - canvas_cv_) / f;
  return {std::sin(tx) * std::cos(ty), std::sin(ty), std::cos(tx) * std::cos(ty)};
}

void EgoBackground::anchor(const Eigen::Matrix3d& world_from_keyframe) {
  if (initialised_) {
    // Resample the model once into the new keyframe's canvas.
    const Eigen::Matrix3d old_from_new = world_from_keyframe_.transpose() * world_from_keyframe;
    cv::Mat map;
    fill_grid_map(
        cv::Rect(0, 0, canvas_size_.width, canvas_size_.height), options_.map_grid_step_px,
        [&](double u, double v) -> std::optional<Eigen::Vector2d> {
          const Eigen::Vector3d d = old_from_new * dir_from_canvas(u, v);
          if (d.z() <= 0.0) return std::nullopt;
          return canvas_from_dir(d);
        },
        &map, &anchor_grid_, &anchor_map_storage_);
    // Into the spare model buffers (kept: no allocation, no page faults), then swapped in.
    cv::remap(mean_, mean_spare_, map, cv::noArray(), cv::INTER_LINEAR, cv::BORDER_CONSTANT, 0);
    cv::remap(var_, var_spare_, map, cv::noArray(), cv::INTER_LINEAR, cv::BORDER_CONSTANT, 0);
    cv::remap(age_, age_spare_, map, cv::noArray(), cv::INTER_NEAREST, cv::BORDER_CONSTANT, 0);
    // A resampled pixel next to a never-seen one mixed in garbage: make it young again.
    cv::erode(age_spare_, age_, cv::Mat());
    cv::swap(mean_, mean_spare_);
    cv::swap(var_, var_spare_);
    ++reanchor_count_;
  }
  world_from_keyframe_ = world_from_keyframe;
  initialised_ = true;
  last_keyframe_from_camera_.setZero();  // force new maps
}

namespace {
// A `size` view into `storage`, which is (re)allocated only when too small: at least `canvas`.
cv::Mat roi_view(cv::Mat* storage, const cv::Size& canvas, const cv::Size& size, int type) {
  if (storage->type() != type || storage->cols < size.width || storage->rows < size.height) {
    storage->create(std::max(canvas.height, size.height), std::max(canvas.width, size.width), type);
  }
  return (*storage)(cv::Rect(0, 0, size.width, size.height));
}
}  // namespace

void EgoBackground::update_maps(const Eigen::Matrix3d& keyframe_from_camera) {
  // Image -> canvas on the cached image grid rays.
  grid_.create(image_layout_.rows(), image_layout_.cols(), CV_32FC2);
  double umin = 1e18, vmin = 1e18, umax = -1e18, vmax = -1e18;
  for (int gy = 0; gy < image_layout_.rows(); ++gy) {
    cv::Vec2f* row = grid_.ptr<cv::Vec2f>(gy);
    for (int gx = 0; gx < image_layout_.cols(); ++gx) {
      const Eigen::Vector3d& ray =
          image_grid_rays_[static_cast<size_t>(gy) * image_layout_.cols() + gx];
      if (ray.isZero()) {
        row[gx] = cv::Vec2f(kInvalidMapCoord, kInvalidMapCoord);
        continue;
      }
      const Eigen::Vector2d c = canvas_from_dir(keyframe_from_camera * ray);
      row[gx] = cv::Vec2f(static_cast<float>(c.x()), static_cast<float>(c.y()));
      umin = std::min(umin, c.x());
      umax = std::max(umax, c.x());
      vmin = std::min(vmin, c.y());
      vmax = std::max(vmax, c.y());
    }
  }
  interpolate_grid(grid_, image_layout_, &image_map_storage_, &image_to_canvas_);
  const int x0 = static_cast<int>(std::floor(umin)) - kFootprintMarginPx;
  const int y0 = static_cast<int>(std::floor(vmin)) - kFootprintMarginPx;
  const int x1 = static_cast<int>(std::ceil(umax)) + kFootprintMarginPx;
  const int y1 = static_cast<int>(std::ceil(vmax)) + kFootprintMarginPx;
  roi_ = cv::Rect(x0, y0, x1 - x0 + 1, y1 - y0 + 1);
  if (!footprint_inside_canvas()) return;

  // Canvas ROI -> image.
  const Eigen::Matrix3d camera_from_keyframe = keyframe_from_camera.transpose();
  fill_grid_map(
      roi_, options_.map_grid_step_px,
      [&](double u, double v) -> std::optional<Eigen::Vector2d> {
        const Eigen::Vector3d d = camera_from_keyframe * dir_from_canvas(u, v);
        return camera_.project(d);
      },
      &canvas_to_image_, &roi_grid_, &canvas_to_image_storage_);
  update_label_index();
  roi_valid_ = roi_view(&roi_valid_storage_, canvas_size_, roi_.size(), CV_8UC1);
  const float wmax = static_cast<float>(camera_.size().width - 1);
  const float hmax = static_cast<float>(camera_.size().height - 1);
  for (int y = 0; y < roi_.height; ++y) {
    const cv::Vec2f* m = canvas_to_image_.ptr<cv::Vec2f>(y);
    uint8_t* ok = roi_valid_.ptr<uint8_t>(y);
    int x = 0;
#if CV_SIMD128
    const cv::v_float32x4 v_wmax = cv::v_setall_f32(wmax), v_hmax = cv::v_setall_f32(hmax);
    const cv::v_float32x4 v_zero = cv::v_setzero_f32();
    for (; x + 16 <= roi_.width; x += 16) {
      cv::v_int32x4 inside[4];
      for (int k = 0; k < 4; ++k) {
        cv::v_float32x4 mx, my;
        cv::v_load_deinterleave(reinterpret_cast<const float*>(m + x + 4 * k), mx, my);
        inside[k] = cv::v_reinterpret_as_s32((mx >= v_zero) & (mx <= v_wmax) & (my >= v_zero) &
                                             (my <= v_hmax));
      }
      const cv::v_uint8x16 mask = cv::v_reinterpret_as_u8(
          cv::v_pack(cv::v_pack(inside[0], inside[1]), cv::v_pack(inside[2], inside[3])));
      cv::v_store(ok + x, mask & cv::v_setall_u8(1));  // 0 / 1
    }
#endif
    for (; x < roi_.width; ++x) {
      ok[x] = m[x][0] >= 0.0f && m[x][0] <= wmax && m[x][1] >= 0.0f && m[x][1] <= hmax;
    }
  }
  fixed_maps_valid_ = false;
}

void EgoBackground::update_label_index() {
  const cv::Size img = camera_.size();
  label_index_.create(img, CV_32SC1);
  const int cw = canvas_size_.width, ch = canvas_size_.height;
  for (int y = 0; y < img.height; ++y) {
    const cv::Vec2f* m = image_to_canvas_.ptr<cv::Vec2f>(y);
    int* out = label_index_.ptr<int>(y);
    int x = 0;
#if CV_SIMD128
    // 4 pixels at a time; the index is computed in float (exact below 2^24 canvas pixels).
    const cv::v_float32x4 v_cw = cv::v_setall_f32(static_cast<float>(cw));
    const cv::v_float32x4 v_ch = cv::v_setall_f32(static_cast<float>(ch));
    const cv::v_float32x4 v_zero = cv::v_setzero_f32();
    for (; x + 4 <= img.width; x += 4) {
      cv::v_float32x4 mu, mv;
      cv::v_load_deinterleave(reinterpret_cast<const float*>(m + x), mu, mv);
      const cv::v_float32x4 u = cv::v_cvt_f32(cv::v_round(mu)), v = cv::v_cvt_f32(cv::v_round(mv));
      const cv::v_float32x4 inside = (u >= v_zero) & (u < v_cw) & (v >= v_zero) & (v < v_ch);
      const cv::v_int32x4 index = cv::v_round(v * v_cw + u);
      cv::v_store(out + x,
                  cv::v_select(cv::v_reinterpret_as_s32(inside), index, cv::v_setall_s32(-1)));
    }
#endif
    for (; x < img.width; ++x) {
      // Rounded as cv::remap(INTER_NEAREST) rounds a float map.
      const int u = cvRound(m[x][0]), v = cvRound(m[x][1]);
      out[x] = (u >= 0 && u < cw && v >= 0 && v < ch) ? v * cw + u : -1;
    }
  }
}

bool EgoBackground::footprint_inside_canvas() const {
  return roi_.x >= 0 && roi_.y >= 0 && roi_.x + roi_.width <= canvas_size_.width &&
         roi_.y + roi_.height <= canvas_size_.height;
}

double EgoBackground::estimate_gain(const cv::Mat& warped) const {
  // Least-squares gain I ~ g * mean over mature, valid pixels, then once more without outliers
  // (targets, the pixels that changed). The mean is at the model's reference brightness, so g is
  // the scene's gain against it; too few samples keep the last frame's.
  const int min_age = options_.min_age_frames;
  double g = gain_;
  for (int pass = 0; pass < 2; ++pass) {
    double sum_im = 0.0, sum_mm = 0.0;
    int n = 0;
    for (int y = 0; y < roi_.height; y += kGainStride) {
      const uint8_t* w = warped.ptr<uint8_t>(y);
      const uint8_t* ok = roi_valid_.ptr<uint8_t>(y);
      const float* m = mean_.ptr<float>(roi_.y + y) + roi_.x;
      const float* s2 = var_.ptr<float>(roi_.y + y) + roi_.x;
      const uint8_t* a = age_.ptr<uint8_t>(roi_.y + y) + roi_.x;
      for (int x = 0; x < roi_.width; x += kGainStride) {
        if (!ok[x] || a[x] < min_age) continue;
        if (pass == 1) {
          const double d = w[x] - g * m[x];
          const double lim = std::max(kGainTrimSigma * std::sqrt(static_cast<double>(s2[x])),
                                      options_.min_difference_dn);
          if (std::abs(d) > lim) continue;
        }
        sum_im += static_cast<double>(w[x]) * m[x];
        sum_mm += static_cast<double>(m[x]) * m[x];
        ++n;
      }
    }
    if (n < kMinGainSamples || sum_mm <= 0.0) return gain_;
    g = std::clamp(sum_im / sum_mm, std::max(gain_ * kGainStepMin, kGainMin),
                   std::min(gain_ * kGainStepMax, kGainMax));
  }
  return g;
}

bool EgoBackground::background_image(cv::Mat* out) const {
  return background_patch(cv::Rect(cv::Point(0, 0), camera_.size()), out);
}

bool EgoBackground::background_patch(cv::Rect rect, cv::Mat* out) const {
  if (!initialised_ || (rect & cv::Rect(cv::Point(0, 0), camera_.size())) != rect) return false;
  // At the last frame's brightness (the model is at its reference brightness).
  if (!options_.ego_motion) {
    mean_(rect).convertTo(*out, CV_8UC1, gain_);
    return true;
  }
  cv::Mat f;
  cv::remap(mean_, f, image_to_canvas_(rect), cv::noArray(), cv::INTER_LINEAR, cv::BORDER_CONSTANT,
            0);
  f.convertTo(*out, CV_8UC1, gain_);
  return true;
}

void EgoBackground::absorb(const cv::Mat& mask, cv::Rect where) {
  if (!initialised_ || mask.size() != camera_.size() || mask.type() != CV_8UC1) return;
  where &= cv::Rect(cv::Point(0, 0), mask.size());
  const float inv_gain = static_cast<float>(1.0 / gain_);
  const int cw = canvas_size_.width;
  for (int y = where.y; y < where.y + where.height; ++y) {
    const uint8_t* m = mask.ptr<uint8_t>(y);
    for (int x = where.x; x < where.x + where.width; ++x) {
      if (!m[x]) continue;
      // The canvas pixel this image pixel's label came from, and the frame there.
      int u = x, v = y;
      if (options_.ego_motion) {
        const int index = label_index_.at<int>(y, x);
        if (index < 0) continue;
        u = index % cw, v = index / cw;
      }
      if (!roi_.contains(cv::Point(u, v))) continue;
      mean_.at<float>(v, u) = warped_.at<uint8_t>(v - roi_.y, u - roi_.x) * inv_gain;
    }
  }
}

void EgoBackground::apply(const cv::Mat& gray, const Eigen::Matrix3d& world_from_camera_in,
                          cv::Mat* labels) {
  CV_Assert(gray.type() == CV_8UC1 && gray.size() == camera_.size());
  CpuLaps laps(measure_);  // stage CPU times (profiling only)
  stage_cpu_ = DetectorStageCpu{};
  const Eigen::Matrix3d world_from_camera =
      options_.ego_motion ? world_from_camera_in : Eigen::Matrix3d::Identity();

  if (!options_.ego_motion) {
    // Static model in image coordinates.
    if (!initialised_) {
      initialised_ = true;
      roi_ = cv::Rect(0, 0, canvas_size_.width, canvas_size_.height);
      roi_valid_ = cv::Mat(canvas_size_, CV_8UC1, cv::Scalar(1));
    }
    warped_ = gray;
  } else {
    if (!initialised_) anchor(world_from_camera);
    Eigen::Matrix3d keyframe_from_camera = world_from_keyframe_.transpose() * world_from_camera;
    maps_reused_ = (keyframe_from_camera - last_keyframe_from_camera_).norm() < kSameRotationTol;
    if (!maps_reused_) {
      update_maps(keyframe_from_camera);
      if (!footprint_inside_canvas()) {
        anchor(world_from_camera);
        keyframe_from_camera = Eigen::Matrix3d::Identity();
        update_maps(keyframe_from_camera);
      }
      last_keyframe_from_camera_ = keyframe_from_camera;
    }
    if (maps_reused_ && !fixed_maps_valid_) {
      // The master holds still: a fixed-point map makes the warp cheaper from now on.
      cv::convertMaps(canvas_to_image_, cv::noArray(), fixed_a1_, fixed_a2_, CV_16SC2);
      fixed_maps_valid_ = true;
    }
    stage_cpu_.maps_rebuilt = !maps_reused_;
    laps.lap(&stage_cpu_.maps_ns);
    warped_ = roi_view(&warped_storage_, canvas_size_, roi_.size(), CV_8UC1);
    if (fixed_maps_valid_) {
      cv::remap(gray, warped_, fixed_a1_, fixed_a2_, cv::INTER_LINEAR, cv::BORDER_CONSTANT, 0);
    } else {
      cv::remap(gray, warped_, canvas_to_image_, cv::noArray(), cv::INTER_LINEAR,
                cv::BORDER_CONSTANT, 0);
    }
  }
  laps.lap(&stage_cpu_.warp_ns);
  save_held(world_from_camera_in);

  // The model learns each frame divided by the gain: every pixel's mean stays at one reference
  // brightness, whenever it was first seen, so one global gain fits them all.
  gain_ = options_.compensate_gain ? estimate_gain(warped_) : 1.0;
  const float gain = static_cast<float>(gain_);
  const float inv_gain = 1.0f / gain;
  const float alpha = static_cast<float>(options_.learning_rate);
  const float alpha_fg = static_cast<float>(options_.foreground_learning_rate);
  const float k2 = static_cast<float>(options_.threshold_sigma * options_.threshold_sigma);
  const float min_var = static_cast<float>(options_.min_sigma_dn * options_.min_sigma_dn);
  const float max_var = static_cast<float>(options_.max_sigma_dn * options_.max_sigma_dn);
  const float init_var = static_cast<float>(options_.initial_sigma_dn * options_.initial_sigma_dn);
  const float min_d2 = static_cast<float>(options_.min_difference_dn * options_.min_difference_dn);
  // (e/2)^2 for the central difference, times the gain squared: the gradient of the image.
  const float reg2 = static_cast<float>(0.25 * options_.registration_error_px *
                                        options_.registration_error_px * gain_ * gain_);
  const int min_age = options_.min_age_frames;
  const bool shadows = options_.detect_shadows;
  const float sh_lo = static_cast<float>(options_.shadow_ratio_min);
  const float sh_hi = static_cast<float>(options_.shadow_ratio_max);
  const int cw = canvas_size_.width, ch = canvas_size_.height;

  // The gradient of the mean is taken from the model as it was before this frame's update: the
  // old values of the current row (with the canvas edge replicated) and of the row above are kept
  // in two row buffers, the row below is not updated yet. So every pixel is independent of its
  // neighbours' updates, which lets 4 pixels be classified at a time.
  const int rw = roi_.width;
  row_old_.resize(static_cast<size_t>(rw) + 2);
  row_up_old_.resize(static_cast<size_t>(rw) + 2);
  for (int y = 0; y < roi_.height; ++y) {
    const int cy = roi_.y + y;
    const uint8_t* w = warped_.ptr<uint8_t>(y);
    const uint8_t* ok = roi_valid_.ptr<uint8_t>(y);
    float* m = mean_.ptr<float>(cy) + roi_.x;
    float* s2 = var_.ptr<float>(cy) + roi_.x;
    uint8_t* a = age_.ptr<uint8_t>(cy) + roi_.x;
    uint8_t* lab = canvas_labels_.ptr<uint8_t>(cy) + roi_.x;
    // old[i + 1] = mean at roi column i before the update; old[0], old[rw + 1] the neighbours
    // outside the roi (the pixel itself at the canvas edge).
    float* old = row_old_.data();
    std::copy(m, m + rw, old + 1);
    old[0] = roi_.x > 0 ? m[-1] : m[0];
    old[rw + 1] = roi_.x + rw < cw ? m[rw] : m[rw - 1];
    const float* m_up =
        y > 0 ? row_up_old_.data() + 1 : (cy > 0 ? mean_.ptr<float>(cy - 1) + roi_.x : old + 1);
    const float* m_dn = mean_.ptr<float>(std::min(cy + 1, ch - 1)) + roi_.x;
    int x = 0;
#if CV_SIMD128
    if (!shadows) {
      const cv::v_float32x4 v_gain = cv::v_setall_f32(gain),
                            v_inv_gain = cv::v_setall_f32(inv_gain),
                            v_alpha = cv::v_setall_f32(alpha),
                            v_alpha_fg = cv::v_setall_f32(alpha_fg), v_k2 = cv::v_setall_f32(k2),
                            v_min_var = cv::v_setall_f32(min_var),
                            v_max_var = cv::v_setall_f32(max_var),
                            v_init_var = cv::v_setall_f32(init_var),
                            v_min_d2 = cv::v_setall_f32(min_d2), v_reg2 = cv::v_setall_f32(reg2),
                            v_min_age = cv::v_setall_f32(static_cast<float>(min_age)),
                            v_one = cv::v_setall_f32(1.0f), v_zero = cv::v_setzero_f32();
      const cv::v_uint8x16 v_unknown = cv::v_setall_u8(kLabelUnknown),
                           v_fg = cv::v_setall_u8(kLabelForeground),
                           v_bg = cv::v_setall_u8(kLabelBackground);
      for (; x + 16 <= rw; x += 16) {
        cv::v_int32x4 unknown_q[4], fg_q[4];
        for (int k = 0; k < 4; ++k) {
          const int i = x + 4 * k;
          const cv::v_float32x4 in =
              cv::v_cvt_f32(cv::v_reinterpret_as_s32(cv::v_load_expand_q(w + i)));
          const cv::v_float32x4 in_ref = in * v_inv_gain;
          const cv::v_float32x4 age =
              cv::v_cvt_f32(cv::v_reinterpret_as_s32(cv::v_load_expand_q(a + i)));
          const cv::v_float32x4 valid = cv::v_reinterpret_as_f32(
              cv::v_reinterpret_as_s32(cv::v_load_expand_q(ok + i)) != cv::v_setzero_s32());
          const cv::v_float32x4 mean = cv::v_load(m + i), var_in = cv::v_load(s2 + i);
          const cv::v_float32x4 young = age < v_min_age;
          // Bootstrap (young): plain average of the first samples.
          const cv::v_float32x4 boot_mean =
              cv::v_select(age == v_zero, in_ref, mean + (in_ref - mean) / (age + v_one));
          // Mature: classify against the model.
          const cv::v_float32x4 gx = cv::v_load(old + i + 2) - cv::v_load(old + i);
          const cv::v_float32x4 gy = cv::v_load(m_dn + i) - cv::v_load(m_up + i);
          const cv::v_float32x4 d = in - v_gain * mean;
          const cv::v_float32x4 var =
              cv::v_min(cv::v_max(var_in, v_min_var), v_max_var) + v_reg2 * (gx * gx + gy * gy);
          const cv::v_float32x4 d2 = d * d;
          const cv::v_float32x4 fg = (d2 > v_k2 * var) & (d2 > v_min_d2);
          const cv::v_float32x4 rate = cv::v_select(fg, v_alpha_fg, v_alpha);
          const cv::v_float32x4 learnt_mean = mean + rate * (in_ref - mean);
          const cv::v_float32x4 learnt_var =
              cv::v_select(fg, var_in, var_in + v_alpha * (d2 - var_in));
          const cv::v_float32x4 new_mean = cv::v_select(young, boot_mean, learnt_mean);
          const cv::v_float32x4 new_var = cv::v_select(young, v_init_var, learnt_var);
          cv::v_store(m + i, cv::v_select(valid, new_mean, mean));
          cv::v_store(s2 + i, cv::v_select(valid, new_var, var_in));
          unknown_q[k] = cv::v_reinterpret_as_s32(~valid | young);
          fg_q[k] = cv::v_reinterpret_as_s32(valid & ~young & fg);
        }
        const cv::v_uint8x16 unknown = cv::v_reinterpret_as_u8(cv::v_pack(
            cv::v_pack(unknown_q[0], unknown_q[1]), cv::v_pack(unknown_q[2], unknown_q[3])));
        const cv::v_uint8x16 fg = cv::v_reinterpret_as_u8(
            cv::v_pack(cv::v_pack(fg_q[0], fg_q[1]), cv::v_pack(fg_q[2], fg_q[3])));
        cv::v_store(lab + x, cv::v_select(unknown, v_unknown, cv::v_select(fg, v_fg, v_bg)));
        // Age + 1 where valid (ok is 0 / 1), saturating at 255 (kMaxAge).
        cv::v_store(a + x, cv::v_load(a + x) + cv::v_load(ok + x));
      }
    }
#endif
    for (; x < rw; ++x) {
      if (!ok[x]) {
        lab[x] = kLabelUnknown;
        continue;
      }
      const float in = w[x];
      const float in_ref = in * inv_gain;
      const int age = a[x];
      if (age < min_age) {
        // Bootstrap: plain average of the first samples.
        m[x] = age == 0 ? in_ref : m[x] + (in_ref - m[x]) / static_cast<float>(age + 1);
        s2[x] = init_var;
        a[x] = static_cast<uint8_t>(age + 1);
        lab[x] = kLabelUnknown;
        continue;
      }
      const float gx = old[x + 2] - old[x];
      const float gy = m_dn[x] - m_up[x];
      const float pred = gain * m[x];
      const float d = in - pred;
      const float var = std::clamp(s2[x], min_var, max_var) + reg2 * (gx * gx + gy * gy);
      const float d2 = d * d;
      if (d2 > k2 * var && d2 > min_d2) {
        if (shadows && d < 0.0f && in > sh_lo * pred && in < sh_hi * pred) {
          lab[x] = kLabelShadow;
        } else {
          lab[x] = kLabelForeground;
        }
        m[x] += alpha_fg * (in_ref - m[x]);
      } else {
        lab[x] = kLabelBackground;
        m[x] += alpha * (in_ref - m[x]);
        s2[x] += alpha * (d2 - s2[x]);
      }
      if (age < kMaxAge) a[x] = static_cast<uint8_t>(age + 1);
    }
    row_old_.swap(row_up_old_);  // this row's old values are the next row's "above"
  }
  restore_held();

  laps.lap(&stage_cpu_.model_ns);
  if (!options_.ego_motion) {
    canvas_labels_.copyTo(*labels);
  } else {
    labels->create(camera_.size(), CV_8UC1);
    const uint8_t* canvas = canvas_labels_.ptr<uint8_t>(0);  // continuous
    for (int y = 0; y < labels->rows; ++y) {
      const int* index = label_index_.ptr<int>(y);
      uint8_t* out = labels->ptr<uint8_t>(y);
      for (int x = 0; x < labels->cols; ++x) {
        out[x] = index[x] >= 0 ? canvas[index[x]] : kLabelUnknown;
      }
    }
  }
  laps.lap(&stage_cpu_.labels_ns);
}

void EgoBackground::save_held(const Eigen::Matrix3d& world_from_camera) {
  hold_rects_.clear();
  const double f = camera_.focal_px();
  const cv::Rect view = roi_ & cv::Rect(0, 0, canvas_size_.width, canvas_size_.height);
  for (const HoldRegion& region : hold_regions_) {
    std::optional<Eigen::Vector2d> centre;
    if (options_.ego_motion) {
      const Eigen::Vector3d d = world_from_keyframe_.transpose() * region.dir_in_world;
      if (d.z() > 0.0) centre = canvas_from_dir(d);
    } else {
      const Eigen::Vector3d d = world_from_camera.transpose() * region.dir_in_world;
      if (d.z() > 0.0) centre = camera_.project(d);  // the canvas is the working image
    }
    if (!centre) continue;
    // Canvas pitch 1 / f rad (ego_background.hpp); whole pixels, rounded outwards.
    const double hw = region.half_width_rad * f, hh = region.half_height_rad * f;
    if (!hold_box_in_range(*centre, hw, hh, canvas_size_)) continue;
    if (!(hw < canvas_size_.width && hh < canvas_size_.height)) continue;
    const int x0 = static_cast<int>(std::floor(centre->x() - hw));
    const int y0 = static_cast<int>(std::floor(centre->y() - hh));
    const int x1 = static_cast<int>(std::ceil(centre->x() + hw));
    const int y1 = static_cast<int>(std::ceil(centre->y() + hh));
    const cv::Rect rect = cv::Rect(x0, y0, x1 - x0 + 1, y1 - y0 + 1) & view;
    if (rect.area() > 0) hold_rects_.push_back(rect);
  }
  hold_mean_.resize(hold_rects_.size());
  hold_var_.resize(hold_rects_.size());
  for (size_t i = 0; i < hold_rects_.size(); ++i) {
    mean_(hold_rects_[i]).copyTo(hold_mean_[i]);
    var_(hold_rects_[i]).copyTo(hold_var_[i]);
  }
}

void EgoBackground::restore_held() {
  // Every copy was taken before the update, so overlapping rectangles restore the same values.
  for (size_t i = 0; i < hold_rects_.size(); ++i) {
    // Only pixels that were mature before this frame (age now > min_age): young ones bootstrap
    // as usual, else a never-seen pixel would mature with no history.
    cv::compare(age_(hold_rects_[i]), options_.min_age_frames, hold_mature_, cv::CMP_GT);
    hold_mean_[i].copyTo(mean_(hold_rects_[i]), hold_mature_);
    hold_var_[i].copyTo(var_(hold_rects_[i]), hold_mature_);
  }
}

}  // namespace ptz::tracking
