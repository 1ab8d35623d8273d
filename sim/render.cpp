#include "sim/render.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif
// AVX2 paths (function-level target attributes, chosen at run time): x86-64 with GCC or clang.
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define PTZ_SIM_X86_SIMD 1
#include <immintrin.h>
#else
#define PTZ_SIM_X86_SIMD 0
#endif

#include "core/angles.hpp"

namespace ptz::sim {
namespace {

std::atomic<bool> g_simd_enabled{true};

using core::kPi;
constexpr int kTabBits = 5;  // cv::INTER_BITS: remap fixed-point fraction bits
constexpr int kTabSize = 1 << kTabBits;
constexpr int kNoiseTableSize = 1 << 20;
constexpr int kNoiseLevels = 256;          // normals quantised to this many levels ...
constexpr double kNoiseStepSigma = 1.0 / 32.0;  // ... of this width: +-4 sigma
constexpr int kMaxPanoramaCols = 32000;    // remap maps are int16
constexpr double kMinDepthM = 0.05;        // ray hits nearer than this are ignored
constexpr int kLutReadPad = 3;             // a 32-bit gather at the table's last byte

// Nearest integer (ties to even, the default rounding mode) without a libm call.
inline std::int32_t round_to_int(float x) {
#if defined(__SSE2__)
  return _mm_cvtss_si32(_mm_set_ss(x));
#else
  return static_cast<std::int32_t>(std::lrint(x));
#endif
}

// Nearest integer of a value in [0, 255] (halves up, as lround there), without a libm call.
inline std::uint8_t round_u8(float x) { return static_cast<std::uint8_t>(x + 0.5f); }

struct Hit {
  bool hit = false;
  float t = 0.0f;
  Eigen::Vector3f normal_local = Eigen::Vector3f::UnitZ();
};

// Ray o + t d (local object frame) against the axis-aligned box |x_i| <= h_i.
Hit hit_box(const Eigen::Vector3f& o, const Eigen::Vector3f& d, const Eigen::Vector3f& h) {
  float t_in = -std::numeric_limits<float>::infinity(), t_out = std::numeric_limits<float>::infinity();
  int axis = 0;
  for (int k = 0; k < 3; ++k) {
    if (std::abs(d[k]) < 1e-12f) {
      if (std::abs(o[k]) > h[k]) return {};
      continue;
    }
    float t0 = (-h[k] - o[k]) / d[k], t1 = (h[k] - o[k]) / d[k];
    if (t0 > t1) std::swap(t0, t1);
    if (t0 > t_in) {
      t_in = t0;
      axis = k;
    }
    t_out = std::min(t_out, t1);
  }
  if (!(t_out >= t_in) || t_in <= 0.0f) return {};
  Hit r;
  r.hit = true;
  r.t = t_in;
  r.normal_local = Eigen::Vector3f::Zero();
  r.normal_local[axis] = d[axis] > 0 ? -1.0f : 1.0f;
  return r;
}

// Ray against the ellipsoid sum (x_i / h_i)^2 <= 1.
Hit hit_ellipsoid(const Eigen::Vector3f& o, const Eigen::Vector3f& d, const Eigen::Vector3f& h) {
  const Eigen::Vector3f os = o.cwiseQuotient(h), ds = d.cwiseQuotient(h);
  const float a = ds.squaredNorm(), b = os.dot(ds), c = os.squaredNorm() - 1.0f;
  const float disc = b * b - a * c;
  if (disc < 0.0f || a <= 0.0f) return {};
  const float t = (-b - std::sqrt(disc)) / a;
  if (t <= 0.0f) return {};
  Hit r;
  r.hit = true;
  r.t = t;
  r.normal_local = (os + t * ds).cwiseQuotient(h).normalized();
  return r;
}

Eigen::Matrix3d object_rotation(double heading_rad) {
  // Local x along the heading (azimuth clockwise from north), z up, y = z x x.
  const double s = std::sin(heading_rad), c = std::cos(heading_rad);
  Eigen::Matrix3d q;
  q.col(0) = Eigen::Vector3d(s, c, 0.0);
  q.col(2) = Eigen::Vector3d::UnitZ();
  q.col(1) = q.col(2).cross(q.col(0));
  return q;
}

template <typename Pixel>
struct PixelOps;
template <>
struct PixelOps<std::uint8_t> {
  static void blend(std::uint8_t* p, const Rgb& c, float a) {
    const float v = static_cast<float>(std::clamp(c.luma() * 255.0, 0.0, 255.0));
    *p = round_u8(*p * (1.0f - a) + v * a);
  }
};
template <>
struct PixelOps<cv::Vec3b> {
  static void blend(cv::Vec3b* p, const Rgb& c, float a) {
    const double bgr[3] = {c.b, c.g, c.r};
    for (int k = 0; k < 3; ++k) {
      const float v = static_cast<float>(std::clamp(bgr[k] * 255.0, 0.0, 255.0));
      (*p)[k] = round_u8((*p)[k] * (1.0f - a) + v * a);
    }
  }
};

}  // namespace

void set_render_simd(bool enabled) { g_simd_enabled.store(enabled); }
bool render_simd() { return g_simd_enabled.load(); }
bool render_uses_avx2() {
#if PTZ_SIM_X86_SIMD
  return render_simd() && __builtin_cpu_supports("avx2");
#else
  return false;
#endif
}

std::unique_ptr<core::CameraModel> CameraRenderer::make_model(const CameraSpec& spec, double zoom) {
  const ZoomRow row = spec.lens.at(zoom);
  core::Pinhole k;
  k.fx = k.fy = row.focal_length_px;
  k.cx = spec.lens.cx_px + row.cx_offset_px;
  k.cy = spec.lens.cy_px + row.cy_offset_px;
  const auto& d = row.distortion;
  if (spec.lens.model == LensModelKind::kBrownConrady) {
    core::BrownConrady bc;
    bc.k1 = d[0];
    bc.k2 = d[1];
    bc.p1 = d[2];
    bc.p2 = d[3];
    bc.k3 = d[4];
    return std::make_unique<core::BrownConradyCamera>(spec.width, spec.height, k, bc);
  }
  core::KannalaBrandt kb;
  kb.k1 = d[0];
  kb.k2 = d[1];
  kb.k3 = d[2];
  kb.k4 = d[3];
  return std::make_unique<core::KannalaBrandtCamera>(spec.width, spec.height, k, kb);
}

double CameraRenderer::max_field_angle(const core::CameraModel& m) {
  double worst = 0.0;
  const double w = m.width() - 1.0, h = m.height() - 1.0;
  const Eigen::Vector2d corners[] = {{0, 0}, {w, 0}, {0, h}, {w, h}, {0.5 * w, 0}, {0, 0.5 * h}};
  for (const auto& c : corners) {
    const auto r = m.unproject(c);
    Eigen::Vector3d d;
    if (r.ok()) {
      d = r.dir_in_camera;
    } else {
      const auto& k = m.pinhole();
      d = Eigen::Vector3d((c.x() - k.cx) / k.fx, (c.y() - k.cy) / k.fy, 1.0).normalized();
    }
    worst = std::max(worst, std::acos(std::clamp(d.z(), -1.0, 1.0)));
  }
  return worst;
}

CameraRenderer::CameraRenderer(const CameraSpec& spec, const World& world,
                               const Panorama& panorama, int camera_index, RenderOptions options)
    : spec_(spec),
      world_(&world),
      pano_(&panorama),
      camera_index_(camera_index),
      options_(options),
      model_(make_model(spec, spec.lens.zoom)),
      zoom_(spec.lens.zoom),
      seed_(hash64(world.scenario().seed, 0xCA, static_cast<std::uint64_t>(camera_index))) {
  if (pano_->gray.cols > kMaxPanoramaCols) {
    throw std::invalid_argument("sim: panorama too wide for camera " + spec.name +
                                ": lower world.panorama_px_per_deg");
  }
  const int w = spec.width, h = spec.height;
  grid_w_ = (w - 1) / kGridStepPx + 2;
  grid_h_ = (h - 1) / kGridStepPx + 2;
  grid_dirs_.resize(static_cast<size_t>(grid_w_ * grid_h_));
  build_grid_dirs();
  grid_u_.resize(grid_dirs_.size());
  grid_v_.resize(grid_dirs_.size());
  map_xy_.create(h, w, CV_16SC2);
  map_frac_.create(h, w, CV_16UC1);
  Rng rng(hash64(seed_, 0x4E));
  normals_.resize(static_cast<size_t>(kNoiseTableSize + w));
  noise_lut_.resize(static_cast<size_t>(256 * kNoiseLevels + kLutReadPad));
  for (auto& n : normals_) {
    // Index of the normal quantised to kNoiseLevels levels of kNoiseStepSigma.
    const double z = rng.normal() / kNoiseStepSigma + 0.5 * kNoiseLevels;
    n = static_cast<std::uint8_t>(std::clamp(std::floor(z), 0.0, kNoiseLevels - 1.0));
  }
}

void CameraRenderer::build_grid_dirs() {
  const core::Pinhole& k = model_->pinhole();
  for (int j = 0; j < grid_h_; ++j) {
    for (int i = 0; i < grid_w_; ++i) {
      const Eigen::Vector2d px(i * kGridStepPx, j * kGridStepPx);
      const auto r = model_->unproject(px);
      Eigen::Vector3d d = r.ok() ? r.dir_in_camera
                                 : Eigen::Vector3d((px.x() - k.cx) / k.fx, (px.y() - k.cy) / k.fy,
                                                   1.0)
                                       .normalized();
      grid_dirs_[static_cast<size_t>(j * grid_w_ + i)] = d.cast<float>();
    }
  }
}

void CameraRenderer::set_zoom(double zoom) {
  if (zoom == zoom_) return;
  model_ = make_model(spec_, zoom);
  zoom_ = zoom;
  build_grid_dirs();
  backdrop_valid_ = false;  // the cached backdrop was warped through the previous lens
}

Eigen::Vector3f CameraRenderer::grid_dir(double x, double y) const {
  const double max_x = (grid_w_ - 1) * kGridStepPx - 1e-6, max_y = (grid_h_ - 1) * kGridStepPx - 1e-6;
  x = std::clamp(x, 0.0, max_x);
  y = std::clamp(y, 0.0, max_y);
  const int i = static_cast<int>(x / kGridStepPx), j = static_cast<int>(y / kGridStepPx);
  const float fx = static_cast<float>(x / kGridStepPx - i), fy = static_cast<float>(y / kGridStepPx - j);
  const auto& a = grid_dirs_[static_cast<size_t>(j * grid_w_ + i)];
  const auto& b = grid_dirs_[static_cast<size_t>(j * grid_w_ + i + 1)];
  const auto& c = grid_dirs_[static_cast<size_t>((j + 1) * grid_w_ + i)];
  const auto& d = grid_dirs_[static_cast<size_t>((j + 1) * grid_w_ + i + 1)];
  return (a * (1 - fx) + b * fx) * (1 - fy) + (c * (1 - fx) + d * fx) * fy;
}

namespace {

// Fixed point of the per-pixel panorama coordinates: kSubBits fraction bits below the remap's
// 1/32 px at the grid nodes, 4 more for the slope per pixel (kGridStepPx = 16 = 2^4, exact).
// Pixel x of segment i: c(x) = (16 node_i + k (node_i+1 - node_i)) >> (kSubBits + 4), k = x - 16 i;
// no loop-carried state. |16 node| < 32000 * 32 * 2^8 < 2^31.
constexpr int kSubBits = 4;
constexpr float kSubScale = static_cast<float>(1 << kSubBits);
static_assert(static_cast<double>(kMaxPanoramaCols + 2 * CameraRenderer::kGridStepPx) * kTabSize *
                  (1 << (kSubBits + 4)) < 2147483647.0,
              "remap fixed point overflows int32");
static_assert(CameraRenderer::kGridStepPx == 16, "segment slope assumes 16-pixel grid steps");

// Grid columns of the panorama coordinates (1/32 px units) interpolated to image row y, rounded
// to the fixed point above (with the +1/2 of the final rounding folded in).
void row_nodes(const std::vector<float>& grid_u, const std::vector<float>& grid_v, int grid_w,
               int y, std::int32_t* su, std::int32_t* sv) {
  const int step = CameraRenderer::kGridStepPx;
  const int j = y / step;
  const float fy = static_cast<float>(y - j * step) / step;
  const float* u0 = &grid_u[static_cast<size_t>(j * grid_w)];
  const float* v0 = &grid_v[static_cast<size_t>(j * grid_w)];
  for (int i = 0; i < grid_w; ++i) {
    su[i] = round_to_int((u0[i] + (u0[i + grid_w] - u0[i]) * fy) * kSubScale);
    sv[i] = round_to_int((v0[i] + (v0[i + grid_w] - v0[i]) * fy) * kSubScale);
  }
}

// Panorama coordinate (1/32 px units) of image column x from a row's nodes.
inline void coord_at(const std::int32_t* su, const std::int32_t* sv, int x, std::int32_t* iu,
                     std::int32_t* iv) {
  const int i = x >> 4, k = x & 15;
  constexpr std::int32_t kHalf = 1 << (kSubBits - 1);
  *iu = (16 * (su[i] + kHalf) + k * (su[i + 1] - su[i])) >> (kSubBits + 4);
  *iv = (16 * (sv[i] + kHalf) + k * (sv[i + 1] - sv[i])) >> (kSubBits + 4);
}

// Bilinear warp of an 8-bit panorama into `dst` at the coordinates above, 5-bit fractions
// (the remap's cv::INTER_LINEAR fixed point), border replicated: the same image cv::remap makes
// from the tables build_maps() writes, up to the rounding of the weights, without writing and
// reading the tables.
//
// One 16-pixel segment of a row (pixels x0 .. x0 + n - 1 between grid nodes i and i + 1); `ua`,
// `va` are 16 * (node + 1/2), `du`, `dv` the node differences (fixed point of row_nodes()).
// The scalar reference: the AVX2 path below computes the same integers.
struct Segment {
  std::int32_t ua, du, va, dv;
  int n;
  bool inside;    // every sample and its +1 neighbours lie inside the panorama: no clamping
  bool same_row;  // ... and every sample reads the same two panorama rows
};
constexpr int kCoordShift = kSubBits + 4;
constexpr int kWeightRound = 1 << (2 * kTabBits - 1);

inline Segment make_segment(const std::int32_t* su, const std::int32_t* sv, int i, int w,
                            int max_c, int max_r) {
  constexpr std::int32_t kHalf = 1 << (kSubBits - 1);
  Segment s;
  s.n = std::min(16, w - i * 16);
  s.ua = 16 * (su[i] + kHalf);
  s.du = su[i + 1] - su[i];
  s.va = 16 * (sv[i] + kHalf);
  s.dv = sv[i + 1] - sv[i];
  const std::int32_t u_lo = std::min(s.ua, s.ua + 15 * s.du) >> kCoordShift;
  const std::int32_t u_hi = std::max(s.ua, s.ua + 15 * s.du) >> kCoordShift;
  const std::int32_t v_lo = std::min(s.va, s.va + 15 * s.dv) >> kCoordShift;
  const std::int32_t v_hi = std::max(s.va, s.va + 15 * s.dv) >> kCoordShift;
  s.inside = u_lo >= 0 && (u_hi >> kTabBits) + 1 <= max_c && v_lo >= 0 &&
             (v_hi >> kTabBits) + 1 <= max_r;
  s.same_row = (v_lo >> kTabBits) == (v_hi >> kTabBits);
  return s;
}

inline void warp_segment_scalar(const cv::Mat& src, const Segment& s, std::uint8_t* o) {
  const int max_c = src.cols - 1, max_r = src.rows - 1;
  const std::int32_t ua = s.ua, du = s.du, va = s.va, dv = s.dv;
  const int n = s.n;
  if (s.inside && s.same_row) {
    // The whole segment samples between the same two panorama rows (the usual case for a
    // camera near level): row pointers once per segment.
    const std::uint8_t* p_row = src.ptr<std::uint8_t>((va >> kCoordShift) >> kTabBits);
    const std::uint8_t* q_row = p_row + src.step[0];
    for (int k = 0; k < n; ++k) {
      const std::int32_t iu = (ua + k * du) >> kCoordShift, iv = (va + k * dv) >> kCoordShift;
      const int fx = iu & (kTabSize - 1), fy = iv & (kTabSize - 1);
      const int c = iu >> kTabBits;
      const int top = p_row[c] * (kTabSize - fx) + p_row[c + 1] * fx;
      const int bottom = q_row[c] * (kTabSize - fx) + q_row[c + 1] * fx;
      o[k] = static_cast<std::uint8_t>((top * (kTabSize - fy) + bottom * fy + kWeightRound) >>
                                       (2 * kTabBits));
    }
  } else if (s.inside) {
    for (int k = 0; k < n; ++k) {
      const std::int32_t iu = (ua + k * du) >> kCoordShift, iv = (va + k * dv) >> kCoordShift;
      const int fx = iu & (kTabSize - 1), fy = iv & (kTabSize - 1);
      const std::uint8_t* p = src.ptr<std::uint8_t>(iv >> kTabBits) + (iu >> kTabBits);
      const std::uint8_t* q = p + src.step[0];
      const int top = p[0] * (kTabSize - fx) + p[1] * fx;
      const int bottom = q[0] * (kTabSize - fx) + q[1] * fx;
      o[k] = static_cast<std::uint8_t>((top * (kTabSize - fy) + bottom * fy + kWeightRound) >>
                                       (2 * kTabBits));
    }
  } else {
    for (int k = 0; k < n; ++k) {
      const std::int32_t iu = (ua + k * du) >> kCoordShift, iv = (va + k * dv) >> kCoordShift;
      const int fx = iu & (kTabSize - 1), fy = iv & (kTabSize - 1);
      const int c0 = std::clamp(iu >> kTabBits, 0, max_c);
      const int c1 = std::clamp((iu >> kTabBits) + 1, 0, max_c);
      const std::uint8_t* p = src.ptr<std::uint8_t>(std::clamp(iv >> kTabBits, 0, max_r));
      const std::uint8_t* q = src.ptr<std::uint8_t>(std::clamp((iv >> kTabBits) + 1, 0, max_r));
      const int top = p[c0] * (kTabSize - fx) + p[c1] * fx;
      const int bottom = q[c0] * (kTabSize - fx) + q[c1] * fx;
      o[k] = static_cast<std::uint8_t>((top * (kTabSize - fy) + bottom * fy + kWeightRound) >>
                                       (2 * kTabBits));
    }
  }
}

void warp_row_scalar(const cv::Mat& src, const std::int32_t* su, const std::int32_t* sv,
                     int grid_w, int w, std::uint8_t* out) {
  for (int i = 0; i + 1 < grid_w && i * 16 < w; ++i) {
    warp_segment_scalar(src, make_segment(su, sv, i, w, src.cols - 1, src.rows - 1), out + i * 16);
  }
}

#if PTZ_SIM_X86_SIMD
// A 16-pixel segment as two 8-pixel groups (pixels 0..7 in the low 128-bit lane, 8..15 in the
// high one), each reading 16-byte windows of the three panorama rows from its top row on (a group
// may cross one row): vpshufb picks every pixel's two neighbouring bytes out of its rows' windows,
// vpmaddubsw applies the horizontal weights (p0 (32 - fx) + p1 fx <= 8160, exact in 16 bits) and
// vpmaddwd the vertical ones: the integers of warp_segment_scalar(). False (nothing written) when
// a group spans more than its window or more than two rows: the caller falls back to the scalar
// segment. The caller checks that every window lies inside the panorama.
__attribute__((target("avx2"))) inline __m256i load_two(const std::uint8_t* lo,
                                                        const std::uint8_t* hi) {
  return _mm256_inserti128_si256(
      _mm256_castsi128_si256(_mm_loadu_si128(reinterpret_cast<const __m128i*>(lo))),
      _mm_loadu_si128(reinterpret_cast<const __m128i*>(hi)), 1);
}

constexpr int kWindow = 16;  // bytes of a panorama row one 8-pixel group reads

__attribute__((target("avx2"))) inline bool warp_segment_avx2(const std::uint8_t* data, size_t step,
                                                             const Segment& s, std::uint8_t* o) {
  constexpr int kPixelShift = kCoordShift + kTabBits;  // fixed point -> whole panorama pixels
  // Top-left window of each group: its first pixel's (or, moving backwards, its last pixel's).
  const std::int32_t u_a = s.ua + (s.du < 0 ? 7 * s.du : 0), u_b = u_a + 8 * s.du;
  const std::int32_t v_a = s.va + (s.dv < 0 ? 7 * s.dv : 0), v_b = v_a + 8 * s.dv;
  const std::uint8_t* wa = data + static_cast<size_t>(v_a >> kPixelShift) * step + (u_a >> kPixelShift);
  const std::uint8_t* wb = data + static_cast<size_t>(v_b >> kPixelShift) * step + (u_b >> kPixelShift);
  // Lanes ordered so that packus_epi32(x_a, x_b) gives pixels 0..7 | 8..15.
  const __m256i k_a = _mm256_setr_epi32(0, 1, 2, 3, 8, 9, 10, 11);
  const __m256i du = _mm256_set1_epi32(s.du), dv = _mm256_set1_epi32(s.dv);
  const __m256i xu_a = _mm256_add_epi32(_mm256_set1_epi32(s.ua), _mm256_mullo_epi32(k_a, du));
  const __m256i xv_a = _mm256_add_epi32(_mm256_set1_epi32(s.va), _mm256_mullo_epi32(k_a, dv));
  const __m256i xu_b = _mm256_add_epi32(xu_a, _mm256_slli_epi32(du, 2));  // pixels + 4
  const __m256i xv_b = _mm256_add_epi32(xv_a, _mm256_slli_epi32(dv, 2));
  // Fractions (5 bits) and whole columns / rows (< kMaxPanoramaCols) fit 16-bit lanes.
  const __m256i frac32 = _mm256_set1_epi32(kTabSize - 1);
  const __m256i fx = _mm256_packus_epi32(_mm256_and_si256(_mm256_srai_epi32(xu_a, kCoordShift), frac32),
                                         _mm256_and_si256(_mm256_srai_epi32(xu_b, kCoordShift), frac32));
  const __m256i fy = _mm256_packus_epi32(_mm256_and_si256(_mm256_srai_epi32(xv_a, kCoordShift), frac32),
                                         _mm256_and_si256(_mm256_srai_epi32(xv_b, kCoordShift), frac32));
  const __m256i col16 = _mm256_packus_epi32(_mm256_srai_epi32(xu_a, kPixelShift),
                                            _mm256_srai_epi32(xu_b, kPixelShift));
  const __m256i row16 = _mm256_packus_epi32(_mm256_srai_epi32(xv_a, kPixelShift),
                                            _mm256_srai_epi32(xv_b, kPixelShift));
  const __m256i base_c = _mm256_inserti128_si256(
      _mm256_castsi128_si256(_mm_set1_epi16(static_cast<std::int16_t>(u_a >> kPixelShift))),
      _mm_set1_epi16(static_cast<std::int16_t>(u_b >> kPixelShift)), 1);
  const __m256i base_r = _mm256_inserti128_si256(
      _mm256_castsi128_si256(_mm_set1_epi16(static_cast<std::int16_t>(v_a >> kPixelShift))),
      _mm_set1_epi16(static_cast<std::int16_t>(v_b >> kPixelShift)), 1);
  const __m256i rel = _mm256_sub_epi16(col16, base_c);  // 0 .. kWindow - 2
  const __m256i dr = _mm256_sub_epi16(row16, base_r);   // 0 or 1
  const __m256i bad = _mm256_or_si256(_mm256_cmpgt_epi16(rel, _mm256_set1_epi16(kWindow - 2)),
                                      _mm256_cmpgt_epi16(dr, _mm256_set1_epi16(1)));
  if (!_mm256_testz_si256(bad, bad)) return false;
  const __m256i full = _mm256_set1_epi16(kTabSize);
  // Per 16-bit pixel: shuffle control bytes (rel, rel + 1), weight bytes (32 - fx, fx).
  const __m256i ctrl = _mm256_or_si256(rel, _mm256_slli_epi16(_mm256_add_epi16(rel, _mm256_set1_epi16(1)), 8));
  const __m256i wx = _mm256_or_si256(_mm256_sub_epi16(full, fx), _mm256_slli_epi16(fx, 8));
  const __m256i next_row = _mm256_sub_epi16(_mm256_setzero_si256(), dr);  // 0xFFFF: row below
  const __m256i s0 = _mm256_shuffle_epi8(load_two(wa, wb), ctrl);
  const __m256i s1 = _mm256_shuffle_epi8(load_two(wa + step, wb + step), ctrl);
  const __m256i s2 = _mm256_shuffle_epi8(load_two(wa + 2 * step, wb + 2 * step), ctrl);
  const __m256i top = _mm256_maddubs_epi16(_mm256_blendv_epi8(s0, s1, next_row), wx);
  const __m256i bottom = _mm256_maddubs_epi16(_mm256_blendv_epi8(s1, s2, next_row), wx);
  const __m256i wy = _mm256_sub_epi16(full, fy);
  const __m256i round = _mm256_set1_epi32(kWeightRound);
  const __m256i lo = _mm256_srai_epi32(
      _mm256_add_epi32(_mm256_madd_epi16(_mm256_unpacklo_epi16(top, bottom),
                                         _mm256_unpacklo_epi16(wy, fy)),
                       round),
      2 * kTabBits);
  const __m256i hi = _mm256_srai_epi32(
      _mm256_add_epi32(_mm256_madd_epi16(_mm256_unpackhi_epi16(top, bottom),
                                         _mm256_unpackhi_epi16(wy, fy)),
                       round),
      2 * kTabBits);
  const __m256i words = _mm256_packus_epi32(lo, hi);        // pixels 0..7 | 8..15
  const __m256i bytes = _mm256_packus_epi16(words, words);  // low qword of each lane
  const __m256i both = _mm256_permute4x64_epi64(bytes, 0x08);
  _mm_storeu_si128(reinterpret_cast<__m128i*>(o), _mm256_castsi256_si128(both));
  return true;
}

__attribute__((target("avx2"))) void warp_row_avx2(const cv::Mat& src, const std::int32_t* su,
                                                   const std::int32_t* sv, int grid_w, int w,
                                                   std::uint8_t* out) {
  const int max_c = src.cols - 1, max_r = src.rows - 1;
  for (int i = 0; i + 1 < grid_w && i * 16 < w; ++i) {
    const Segment s = make_segment(su, sv, i, w, max_c, max_r);
    std::uint8_t* o = out + i * 16;
    // Every window (kWindow columns from any sample's column, three rows from any sample's row)
    // inside the panorama: else the scalar segment.
    const std::int32_t u_hi = std::max(s.ua, s.ua + 15 * s.du) >> kCoordShift;
    const std::int32_t v_hi = std::max(s.va, s.va + 15 * s.dv) >> kCoordShift;
    const bool fast = s.n == 16 && s.inside && (u_hi >> kTabBits) + kWindow - 1 <= max_c &&
                      (v_hi >> kTabBits) + 2 <= max_r;
    if (fast && warp_segment_avx2(src.data, src.step[0], s, o)) continue;
    warp_segment_scalar(src, s, o);
  }
}
#endif

void warp_gray(const cv::Mat& src, const std::vector<float>& grid_u,
               const std::vector<float>& grid_v, int grid_w, cv::Mat* dst) {
  const int w = dst->cols, h = dst->rows;
  std::vector<std::int32_t> su(static_cast<size_t>(grid_w)), sv(static_cast<size_t>(grid_w));
#if PTZ_SIM_X86_SIMD
  const bool avx2 = render_uses_avx2();
#endif
  for (int y = 0; y < h; ++y) {
    row_nodes(grid_u, grid_v, grid_w, y, su.data(), sv.data());
    std::uint8_t* out = dst->ptr<std::uint8_t>(y);
#if PTZ_SIM_X86_SIMD
    if (avx2) {
      warp_row_avx2(src, su.data(), sv.data(), grid_w, w, out);
      continue;
    }
#endif
    warp_row_scalar(src, su.data(), sv.data(), grid_w, w, out);
  }
}

}  // namespace

// Grid nodes' panorama coordinates for a camera rotation; for colour (cv::remap of the BGR
// panorama) also the per-pixel remap tables. Mono frames are warped by warp_gray() directly.
void CameraRenderer::build_maps(const Eigen::Matrix3d& rot) {
  const Eigen::Matrix3f r = rot.cast<float>();
  const Eigen::Vector3d axis = rot.col(2);
  const double az_axis = std::atan2(axis.x(), axis.y());
  for (size_t n = 0; n < grid_dirs_.size(); ++n) {
    const Eigen::Vector3f d = r * grid_dirs_[n];
    const double az = std::atan2(static_cast<double>(d.x()), static_cast<double>(d.y()));
    const double el = std::asin(std::clamp(static_cast<double>(d.z()), -1.0, 1.0));
    const double az_unwrapped = az_axis + core::wrap_pi(az - az_axis);
    grid_u_[n] = static_cast<float>(pano_->column(az_unwrapped) * kTabSize);
    grid_v_[n] = static_cast<float>(pano_->row(el) * kTabSize);
  }
  if (spec_.pixel_format != drivers::PixelFormat::kBayerRG8) return;
  const int w = spec_.width, h = spec_.height;
  std::vector<std::int32_t> su(static_cast<size_t>(grid_w_)), sv(static_cast<size_t>(grid_w_));
  for (int y = 0; y < h; ++y) {
    row_nodes(grid_u_, grid_v_, grid_w_, y, su.data(), sv.data());
    auto* xy = map_xy_.ptr<std::int16_t>(y);
    auto* frac = map_frac_.ptr<std::uint16_t>(y);
    for (int x = 0; x < w; ++x) {
      std::int32_t iu, iv;
      coord_at(su.data(), sv.data(), x, &iu, &iv);
      xy[2 * x] = static_cast<std::int16_t>(iu >> kTabBits);
      xy[2 * x + 1] = static_cast<std::int16_t>(iv >> kTabBits);
      frac[x] = static_cast<std::uint16_t>(((iv & (kTabSize - 1)) << kTabBits) |
                                           (iu & (kTabSize - 1)));
    }
  }
}

template <typename Pixel>
void CameraRenderer::render_sample(const Eigen::Isometry3d& world_from_camera, double t_s,
                                   cv::Mat* image, std::vector<TargetTruth>* truth, bool record) {
  const bool colour = std::is_same_v<Pixel, cv::Vec3b>;
  const Eigen::Matrix3d rotation = world_from_camera.rotation();
  // A gimbal at rest gives the same backdrop: reuse the warped panorama (deterministic: the test
  // depends only on the pose).
  constexpr double kSamePoseTolerance = 1e-9;  // rotation-matrix entries; << 1e-6 px
  if (!backdrop_valid_ || (rotation - backdrop_rotation_).cwiseAbs().maxCoeff() > kSamePoseTolerance) {
    build_maps(rotation);
    if (colour) {
      cv::remap(pano_->bgr, backdrop_, map_xy_, map_frac_, cv::INTER_LINEAR,
                cv::BORDER_REPLICATE);
    } else {
      backdrop_.create(spec_.height, spec_.width, CV_8UC1);
      warp_gray(pano_->gray, grid_u_, grid_v_, grid_w_, &backdrop_);
    }
    backdrop_rotation_ = rotation;
    backdrop_valid_ = true;
  }
  backdrop_.copyTo(*image);

  world_->objects_at(t_s, &objects_);
  const Eigen::Isometry3d camera_from_world = world_from_camera.inverse();
  const Eigen::Vector3d cam_pos = world_from_camera.translation();
  const Eigen::Matrix3d rot = world_from_camera.rotation();
  const int w = spec_.width, h = spec_.height;
  for (const ObjectState& o : objects_) {
    const Eigen::Matrix3d q = object_rotation(o.heading_rad);
    double x0 = 1e18, y0 = 1e18, x1 = -1e18, y1 = -1e18;
    bool ok = true;
    for (int c = 0; c < 8 && ok; ++c) {
      const Eigen::Vector3d corner_local((c & 1 ? 1 : -1) * o.half_size_m.x(),
                                         (c & 2 ? 1 : -1) * o.half_size_m.y(),
                                         (c & 4 ? 1 : -1) * o.half_size_m.z());
      const Eigen::Vector3d p = camera_from_world * (o.centre_m + q * corner_local);
      const auto px = p.z() > kMinDepthM ? model_->project(p) : std::nullopt;
      if (!px) {
        ok = false;
        break;
      }
      x0 = std::min(x0, px->x());
      y0 = std::min(y0, px->y());
      x1 = std::max(x1, px->x());
      y1 = std::max(y1, px->y());
    }
    if (!ok) continue;
    const int ix0 = std::max(0, static_cast<int>(std::floor(x0)) - 1);
    const int iy0 = std::max(0, static_cast<int>(std::floor(y0)) - 1);
    const int ix1 = std::min(w - 1, static_cast<int>(std::ceil(x1)) + 1);
    const int iy1 = std::min(h - 1, static_cast<int>(std::ceil(y1)) + 1);
    if (ix0 > ix1 || iy0 > iy1) continue;
    const Eigen::Matrix3f m = (q.transpose() * rot).cast<float>();
    const Eigen::Vector3f origin_local = (q.transpose() * (cam_pos - o.centre_m)).cast<float>();
    const Eigen::Vector3f half = o.half_size_m.cast<float>();
    // A box's hit normal is one of its 6 faces: their sun light once per object, not per sample.
    double face_light[6] = {};
    if (o.shape == ObjectShape::kBox) {
      for (int f = 0; f < 6; ++f) {
        face_light[f] = world_->sun_light(q.col(f / 2) * (f % 2 ? 1.0 : -1.0));
      }
    }
    TargetTruth* tt = nullptr;
    if (record && o.target_index >= 0 && truth) {
      for (auto& t : *truth) {
        if (t.target_index == o.target_index) tt = &t;
      }
    }
    std::vector<std::int32_t> su(static_cast<size_t>(grid_w_)), sv(static_cast<size_t>(grid_w_));
    for (int y = iy0; y <= iy1; ++y) {
      Pixel* row = image->ptr<Pixel>(y);
      row_nodes(grid_u_, grid_v_, grid_w_, y, su.data(), sv.data());
      int run_start = -1;
      for (int x = ix0; x <= ix1 + 1; ++x) {
        float coverage = 0.0f;
        Rgb acc;
        if (x <= ix1) {
          std::int32_t iu, iv;  // the backdrop's panorama pixel here (as the warp samples it)
          coord_at(su.data(), sv.data(), x, &iu, &iv);
          const int pu = std::clamp<int>(iu >> kTabBits, 0, pano_->depth.cols - 1);
          const int pv = std::clamp<int>(iv >> kTabBits, 0, pano_->depth.rows - 1);
          const float backdrop_depth = pano_->depth.at<float>(pv, pu);
          constexpr float kSub[2] = {-0.25f, 0.25f};
          for (float sy : kSub) {
            for (float sx : kSub) {
              const Eigen::Vector3f d_cam = grid_dir(x + sx, y + sy);
              const Eigen::Vector3f d = m * d_cam;
              const Hit hit = o.shape == ObjectShape::kBox ? hit_box(origin_local, d, half)
                                                           : hit_ellipsoid(origin_local, d, half);
              if (!hit.hit || hit.t * d.norm() >= backdrop_depth) continue;
              double light;
              if (o.shape == ObjectShape::kBox) {
                int axis = 0;
                while (axis < 2 && hit.normal_local[axis] == 0.0f) ++axis;
                light = face_light[2 * axis + (hit.normal_local[axis] > 0.0f ? 1 : 0)];
              } else {
                light = world_->sun_light(q * hit.normal_local.cast<double>());
              }
              acc.r += o.albedo.r * light;
              acc.g += o.albedo.g * light;
              acc.b += o.albedo.b * light;
              coverage += 0.25f;
            }
          }
          if (coverage > 0.0f) {
            const double inv = 0.25 / coverage;
            PixelOps<Pixel>::blend(&row[x], acc * inv, coverage);
          }
        }
        if (tt) {
          tt->visible_px += coverage;
          const bool in_mask = coverage >= 0.5f;
          if (in_mask && run_start < 0) run_start = x;
          if (!in_mask && run_start >= 0) {
            if (options_.masks) tt->mask.push_back({y, run_start, x - run_start});
            run_start = -1;
          }
        }
      }
    }
  }
}

void CameraRenderer::apply_noise(const cv::Mat& radiance, double gain, std::uint64_t frame_index,
                                 std::uint8_t* out) {
  // out = quantise(clamp(s + sigma(s) * z)), s = min(v * gain, 255), looked up in a
  // [256 values x kNoiseLevels normals] table rebuilt per frame (the gain changes).
  const NoiseSpec& ns = spec_.noise;
  const int quant_step = 1 << (8 - ns.adc_bits);
  if (gain != noise_lut_gain_) rebuild_noise_lut(gain, quant_step);
  apply_noise_lut(radiance, frame_index, out);
}

void CameraRenderer::rebuild_noise_lut(double gain, int quant_step) {
  const NoiseSpec& ns = spec_.noise;
  noise_lut_gain_ = gain;
  for (int v = 0; v < 256; ++v) {
    const double s = std::min(v * gain, 255.0);  // saturates at full scale
    const double var_e = (ns.shot ? s * ns.electrons_per_dn : 0.0) + ns.read_noise_e * ns.read_noise_e;
    const double sigma = std::sqrt(var_e) / ns.electrons_per_dn;
    std::uint8_t* row = &noise_lut_[static_cast<size_t>(v) * kNoiseLevels];
    for (int n = 0; n < kNoiseLevels; ++n) {
      const double z = (n + 0.5 - 0.5 * kNoiseLevels) * kNoiseStepSigma;
      const long dn = std::clamp(std::lround(s + sigma * z), 0L, 255L);
      row[n] = static_cast<std::uint8_t>((dn / quant_step) * quant_step);
    }
  }
}

namespace {

// o[x] = lut[in[x] * 256 + n[x]]: the scalar reference.
void noise_row_scalar(const std::uint8_t* in, const std::uint8_t* n, const std::uint8_t* lut, int w,
                      std::uint8_t* o) {
  for (int x = 0; x < w; ++x) o[x] = lut[(static_cast<unsigned>(in[x]) << 8) | n[x]];
}

#if PTZ_SIM_X86_SIMD
// The same, 16 pixels per step with 32-bit gathers (the table has kLutReadPad spare bytes).
__attribute__((target("avx2"))) void noise_row_avx2(const std::uint8_t* in, const std::uint8_t* n,
                                                    const std::uint8_t* lut, int w,
                                                    std::uint8_t* o) {
  const int* table = reinterpret_cast<const int*>(lut);
  const __m256i low_byte = _mm256_set1_epi32(0xFF);
  int x = 0;
  for (; x + 16 <= w; x += 16) {
    const __m128i v = _mm_loadu_si128(reinterpret_cast<const __m128i*>(in + x));
    const __m128i z = _mm_loadu_si128(reinterpret_cast<const __m128i*>(n + x));
    // 16-bit indices v * 256 + z, widened to 32 bits.
    const __m256i i0 = _mm256_cvtepu16_epi32(_mm_unpacklo_epi8(z, v));
    const __m256i i1 = _mm256_cvtepu16_epi32(_mm_unpackhi_epi8(z, v));
    const __m256i g0 = _mm256_and_si256(_mm256_i32gather_epi32(table, i0, 1), low_byte);
    const __m256i g1 = _mm256_and_si256(_mm256_i32gather_epi32(table, i1, 1), low_byte);
    // packus interleaves the 128-bit lanes: reorder the qwords to pixels 0..7 | 8..15.
    const __m256i words = _mm256_permute4x64_epi64(_mm256_packus_epi32(g0, g1), 0xD8);
    const __m128i bytes =
        _mm_packus_epi16(_mm256_castsi256_si128(words), _mm256_extracti128_si256(words, 1));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(o + x), bytes);
  }
  noise_row_scalar(in + x, n + x, lut, w - x, o + x);
}
#endif

}  // namespace

void CameraRenderer::apply_noise_lut(const cv::Mat& radiance, std::uint64_t frame_index,
                                     std::uint8_t* out) {
  Rng rng(hash64(seed_, frame_index, 0xF7));
  const int w = spec_.width, h = spec_.height;
  const std::uint8_t* lut = noise_lut_.data();
#if PTZ_SIM_X86_SIMD
  const bool avx2 = render_uses_avx2();
#endif
  for (int y = 0; y < h; ++y) {
    const std::uint8_t* in = radiance.ptr<std::uint8_t>(y);
    std::uint8_t* o = out + static_cast<size_t>(y) * static_cast<size_t>(w);
    const std::uint8_t* n = &normals_[rng.next() % kNoiseTableSize];
#if PTZ_SIM_X86_SIMD
    if (avx2) {
      noise_row_avx2(in, n, lut, w, o);
      continue;
    }
#endif
    noise_row_scalar(in, n, lut, w, o);
  }
}

void CameraRenderer::blur_shifts(const Eigen::Vector2d& motion, int samples, int channels) {
  const int w = spec_.width, h = spec_.height;
  accum_.create(h, w * channels, CV_16UC1);
  accum_.setTo(0);
  const cv::Mat src = radiance_.reshape(1);
  for (int s = 0; s < samples; ++s) {
    const double f = static_cast<double>(s) / (samples - 1) - 0.5;
    const int dx = static_cast<int>(std::lround(motion.x() * f));
    const int dy = static_cast<int>(std::lround(motion.y() * f));
    for (int y = 0; y < h; ++y) {
      const std::uint8_t* in = src.ptr<std::uint8_t>(std::clamp(y - dy, 0, h - 1));
      std::uint16_t* acc = accum_.ptr<std::uint16_t>(y);
      // Columns whose source x - dx falls outside repeat the edge pixel.
      const int lo = std::clamp(dx, 0, w), hi = std::clamp(w + dx, 0, w);
      for (int x = 0; x < lo; ++x) {
        for (int c = 0; c < channels; ++c) acc[x * channels + c] += in[c];
      }
      const std::uint8_t* shifted = in - dx * channels;
      for (int i = lo * channels; i < hi * channels; ++i) acc[i] += shifted[i];
      for (int x = hi; x < w; ++x) {
        for (int c = 0; c < channels; ++c) acc[x * channels + c] += in[(w - 1) * channels + c];
      }
    }
  }
  accum_.convertTo(sample_, CV_8U, 1.0 / samples);
  sample_.reshape(channels, h).copyTo(radiance_);
}

void CameraRenderer::render(const PoseAt& pose_at, double t_mid, std::uint64_t frame_index,
                            std::uint8_t* out, std::vector<TargetTruth>* truth) {
  const int w = spec_.width, h = spec_.height;
  const bool colour = spec_.pixel_format == drivers::PixelFormat::kBayerRG8;
  const Eigen::Isometry3d pose_mid = pose_at(t_mid);

  // Geometric truth at the exposure mid-point.
  if (truth) {
    truth->clear();
    world_->objects_at(t_mid, &objects_);
    const Eigen::Isometry3d camera_from_world = pose_mid.inverse();
    for (const ObjectState& o : objects_) {
      if (o.target_index < 0) continue;
      TargetTruth t;
      t.target_index = o.target_index;
      t.centre_m = o.centre_m;
      const Eigen::Vector3d pc = camera_from_world * o.centre_m;
      const auto c = pc.z() > kMinDepthM ? model_->project(pc) : std::nullopt;
      t.in_front = c.has_value();
      if (c) {
        t.centre_px = *c;
        const Eigen::Matrix3d q = object_rotation(o.heading_rad);
        t.box_x0 = t.box_y0 = 1e18;
        t.box_x1 = t.box_y1 = -1e18;
        for (int k = 0; k < 8; ++k) {
          const Eigen::Vector3d corner((k & 1 ? 1 : -1) * o.half_size_m.x(),
                                       (k & 2 ? 1 : -1) * o.half_size_m.y(),
                                       (k & 4 ? 1 : -1) * o.half_size_m.z());
          const Eigen::Vector3d p = camera_from_world * (o.centre_m + q * corner);
          const auto px = p.z() > kMinDepthM ? model_->project(p) : std::nullopt;
          if (!px) continue;
          t.box_x0 = std::min(t.box_x0, px->x() + 0.5);  // pixel edges: centre +- 0.5
          t.box_y0 = std::min(t.box_y0, px->y() + 0.5);
          t.box_x1 = std::max(t.box_x1, px->x() + 0.5);
          t.box_y1 = std::max(t.box_y1, px->y() + 0.5);
        }
        t.in_image = t.box_x1 > 0 && t.box_y1 > 0 && t.box_x0 < w && t.box_y0 < h;
      }
      truth->push_back(t);
    }
  }

  // Motion blur: the image motion over the exposure (from the poses at its start and end) smears
  // the frame; approximated as the mean of copies shifted along that motion (camera rotation during
  // a few ms is nearly a translation of the image).
  const int type = colour ? CV_8UC3 : CV_8UC1;
  if (colour) {
    render_sample<cv::Vec3b>(pose_mid, t_mid, &radiance_, truth, true);
  } else {
    render_sample<std::uint8_t>(pose_mid, t_mid, &radiance_, truth, true);
  }
  if (spec_.motion_blur) {
    const double t0 = t_mid - 0.5 * spec_.exposure_s, t1 = t_mid + 0.5 * spec_.exposure_s;
    const core::Pinhole& k = model_->pinhole();
    const Eigen::Vector3d ray = pose_mid.rotation() * grid_dir(k.cx, k.cy).cast<double>();
    const auto p0 = model_->project(pose_at(t0).rotation().transpose() * ray);
    const auto p1 = model_->project(pose_at(t1).rotation().transpose() * ray);
    if (p0 && p1) {
      const Eigen::Vector2d motion = *p1 - *p0;
      const int samples = std::clamp(static_cast<int>(std::ceil(motion.norm() / kBlurStepPx)), 1,
                                     kMaxBlurSamples);
      if (samples > 1) {
        // A running-sum box filter along the dominant axis of the image motion, |motion| long: its
        // cost does not grow with the blur length. (Diagonal motion is approximated by its dominant
        // axis; blur_shifts() does the exact line but costs one pass per sample.)
        const int len = static_cast<int>(std::lround(motion.norm())) + 1;
        const cv::Size k = std::abs(motion.x()) >= std::abs(motion.y()) ? cv::Size(len, 1)
                                                                         : cv::Size(1, len);
        cv::blur(radiance_, sample_, k, cv::Point(-1, -1), cv::BORDER_REPLICATE);
        std::swap(radiance_, sample_);
      }
    }
  }
  (void)type;
  const cv::Mat* single = &radiance_;
  if (colour) {
    sample_.create(h, w, CV_8UC1);
    for (int y = 0; y < h; ++y) {
      const cv::Vec3b* in = radiance_.ptr<cv::Vec3b>(y);
      std::uint8_t* o = sample_.ptr<std::uint8_t>(y);
      // RGGB: even rows R G R G, odd rows G B G B. OpenCV colour order is BGR.
      const int c_even = (y % 2 == 0) ? 2 : 1, c_odd = (y % 2 == 0) ? 1 : 0;
      for (int x = 0; x < w; x += 2) {
        o[x] = in[x][c_even];
        o[x + 1] = in[x + 1][c_odd];
      }
    }
    single = &sample_;
  }
  // Cloud shadows: a smooth light field, evaluated where each grid ray meets the backdrop.
  if (world_->scenario().world.distractors.cloud_shadows) {
    cv::Mat& light = cloud_grid_;
    light.create(grid_h_, grid_w_, CV_32FC1);
    const Eigen::Matrix3d rot = pose_mid.rotation();
    const Eigen::Vector3d origin = pose_mid.translation();
    for (int j = 0; j < grid_h_; ++j) {
      for (int i = 0; i < grid_w_; ++i) {
        const Eigen::Vector3d d = rot * grid_dirs_[static_cast<size_t>(j * grid_w_ + i)].cast<double>();
        const double el = std::asin(std::clamp(d.z(), -1.0, 1.0));
        const double az = std::atan2(d.x(), d.y());
        const int pu =
            std::clamp(static_cast<int>(pano_->column(az)), 0, pano_->depth.cols - 1);
        const int pv = std::clamp(static_cast<int>(pano_->row(el)), 0, pano_->depth.rows - 1);
        const float depth = pano_->depth.at<float>(pv, pu);
        double l = 1.0;
        if (std::isfinite(depth) && depth < world_->ridge_range_m()) {
          l = world_->cloud_light((origin + d * depth).head<2>(), t_mid);
        }
        light.at<float>(j, i) = static_cast<float>(l);
      }
    }
    const int gw_px = (grid_w_ - 1) * kGridStepPx + 1, gh_px = (grid_h_ - 1) * kGridStepPx + 1;
    cv::resize(light, cloud_full_, cv::Size(gw_px, gh_px), 0, 0, cv::INTER_LINEAR);
    // value * light in float, rounded to nearest (even) and saturated: what convertTo(CV_32F),
    // multiply and convertTo(CV_8U) computed, in one pass and without per-frame buffers.
    shaded_.create(h, w, CV_8UC1);
    for (int y = 0; y < h; ++y) {
      const std::uint8_t* in = single->ptr<std::uint8_t>(y);
      const float* l = cloud_full_.ptr<float>(y);
      std::uint8_t* o = shaded_.ptr<std::uint8_t>(y);
      for (int x = 0; x < w; ++x) o[x] = cv::saturate_cast<std::uint8_t>(static_cast<float>(in[x]) * l[x]);
    }
    single = &shaded_;
  }
  const double gain = spec_.brightness_gain * world_->illumination(t_mid);
  apply_noise(*single, gain, frame_index, out);
}

}  // namespace ptz::sim
