#include "sim/world.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include "core/angles.hpp"

namespace ptz::sim {
namespace {

using core::kPi;
constexpr double kInf = std::numeric_limits<double>::infinity();

// Backdrop generation constants (sizes of things in a generic suburban scene).
constexpr double kBuildingMinHalfWidthM = 5.0, kBuildingMaxHalfWidthM = 16.0;
constexpr double kBuildingMinHalfDepthM = 4.0, kBuildingMaxHalfDepthM = 10.0;
constexpr double kBuildingMinHeightM = 6.0, kBuildingMaxHeightM = 28.0;
constexpr double kRoadClearanceM = 12.0;  // nothing built this close to the road's edge
constexpr double kTreeMinRadiusM = 2.0, kTreeMaxRadiusM = 5.5;
constexpr double kTreeNearFraction = 0.4;  // trees start at this fraction of backdrop_min_range_m
constexpr double kBushMinRangeM = 80.0, kBushMaxRangeM = 400.0;
constexpr double kRidgeRangeM = 4000.0;
constexpr double kRidgeMeanDeg = 0.8, kRidgeAmplitudeDeg = 0.6;
constexpr double kLaneDashLengthM = 3.0, kLaneDashPeriodM = 9.0, kLaneHalfWidthM = 0.12;
constexpr double kMinObjectLengthForBoxM = 2.0;  // shorter targets are drawn as ellipsoids

double smooth(double t) { return t * t * (3.0 - 2.0 * t); }

// Value noise in [0, 1) on an integer lattice.
double value_noise(double x, double y, std::uint64_t seed) {
  const double fx = std::floor(x), fy = std::floor(y);
  const auto ix = static_cast<std::int64_t>(fx), iy = static_cast<std::int64_t>(fy);
  auto h = [&](std::int64_t a, std::int64_t b) {
    return static_cast<double>(hash64(static_cast<std::uint64_t>(a), static_cast<std::uint64_t>(b),
                                      seed) >>
                               11) *
           0x1.0p-53;
  };
  const double tx = smooth(x - fx), ty = smooth(y - fy);
  const double a = h(ix, iy), b = h(ix + 1, iy), c = h(ix, iy + 1), d = h(ix + 1, iy + 1);
  return (a + (b - a) * tx) + ((c + (d - c) * tx) - (a + (b - a) * tx)) * ty;
}

// Fractal noise in about [-0.5, 0.5]; octaves finer than 2x the pixel footprint are skipped
// (a cheap stand-in for mip-mapping, keeps far ground from aliasing into sparkle).
// `gain`: amplitude ratio of successive octaves; `first_amplitude` that of the first.
double fbm(double x, double y, double base_wavelength, double footprint, int octaves,
           std::uint64_t seed, double gain = 0.5, double first_amplitude = 0.5) {
  double sum = 0.0, amp = first_amplitude, wl = base_wavelength;
  for (int o = 0; o < octaves; ++o) {
    if (wl < 2.0 * footprint) break;
    sum += amp * (value_noise(x / wl, y / wl, seed + static_cast<std::uint64_t>(o)) - 0.5);
    amp *= gain;
    wl *= 0.5;
  }
  return sum;
}

// First-octave amplitude giving fbm(.., octaves, gain) the rms amplitude of the default ground
// texture (6 octaves, gain 0.5, first amplitude 0.5): exactly 0.5 for the defaults.
double ground_first_amplitude(int octaves, double gain) {
  constexpr int kDefaultOctaves = 6;
  constexpr double kDefaultGain = 0.5, kDefaultFirst = 0.5;
  auto power = [](int n, double g) {
    double sum = 0.0, a = 1.0;
    for (int o = 0; o < n; ++o) {
      sum += a * a;
      a *= g;
    }
    return sum;
  };
  return kDefaultFirst * std::sqrt(power(kDefaultOctaves, kDefaultGain) / power(octaves, gain));
}

Rgb mix(const Rgb& a, const Rgb& b, double w) {
  return {a.r + (b.r - a.r) * w, a.g + (b.g - a.g) * w, a.b + (b.b - a.b) * w};
}

cv::Vec3b to_bgr(const Rgb& c) {
  auto q = [](double v) {
    return static_cast<std::uint8_t>(std::clamp(std::lround(v * 255.0), 0L, 255L));
  };
  return {q(c.b), q(c.g), q(c.r)};
}

struct Hit {
  double t = 0.0;             // horizontal distance of the visible face
  double el_lo = 0.0, el_hi = 0.0;
  int kind = 0;               // 0 building, 1 tree
  int index = 0;
  double face_u = 0.0;        // building: coordinate along the face
  Eigen::Vector2d normal{0.0, 0.0};
  double lateral = 0.0;       // tree: lateral offset / radius
  double t_far = 0.0;         // building: exit distance (roof)
};

}  // namespace

double Rng::normal() {
  const double u1 = std::max(uniform(), 1e-300), u2 = uniform();
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * kPi * u2);
}

std::uint64_t hash64(std::uint64_t a, std::uint64_t b, std::uint64_t c) {
  Rng r(a * 0x9E3779B97F4A7C15ull ^ (b + 0x632BE59BD9B4E019ull) * 0xC2B2AE3D27D4EB4Full ^
        (c + 0x165667B19E3779F9ull) * 0x27D4EB2F165667C5ull);
  return r.next();
}

World::World(const Scenario& scenario) : scenario_(&scenario) {
  const WorldSpec& w = scenario.world;
  Rng rng(hash64(scenario.seed, 0xB0));
  texture_seed_ = hash64(scenario.seed, 0x7E);
  sun_dir_ = core::direction_from_az_el(w.sun_azimuth_rad, w.sun_elevation_rad);
  ridge_range_m_ = std::max(kRidgeRangeM, 2.0 * w.backdrop_max_range_m);
  auto near_road = [&](const Eigen::Vector2d& p, double radius) {
    return w.road && std::abs(p.y() - w.road_distance_m) < 0.5 * w.road_width_m + radius +
                                                               kRoadClearanceM;
  };
  constexpr int kMaxPlacementTries = 50;
  for (int i = 0; i < w.buildings; ++i) {
    Building b;
    for (int attempt = 0; attempt < kMaxPlacementTries; ++attempt) {
      const double az = rng.uniform(-kPi, kPi);
      const double range = rng.uniform(w.backdrop_min_range_m, w.backdrop_max_range_m);
      b.centre_m = {range * std::sin(az), range * std::cos(az)};
      b.half_size_m = {rng.uniform(kBuildingMinHalfWidthM, kBuildingMaxHalfWidthM),
                       rng.uniform(kBuildingMinHalfDepthM, kBuildingMaxHalfDepthM)};
      if (!near_road(b.centre_m, b.half_size_m.norm())) break;
    }
    b.yaw_rad = rng.uniform(-kPi, kPi);
    b.height_m = rng.uniform(kBuildingMinHeightM, kBuildingMaxHeightM);
    const double grey = rng.uniform(0.35, 0.75);
    b.albedo = {grey * rng.uniform(0.9, 1.1), grey, grey * rng.uniform(0.85, 1.05)};
    b.floor_height_m = rng.uniform(2.8, 3.6);
    b.window_pitch_m = rng.uniform(2.5, 4.0);
    buildings_.push_back(b);
  }
  for (int i = 0; i < w.trees; ++i) {
    Tree t;
    const double r = rng.uniform(kTreeMinRadiusM, kTreeMaxRadiusM);
    Eigen::Vector2d p;
    for (int attempt = 0; attempt < kMaxPlacementTries; ++attempt) {
      const double az = rng.uniform(-kPi, kPi);
      const double range =
          rng.uniform(kTreeNearFraction * w.backdrop_min_range_m, w.backdrop_max_range_m);
      p = {range * std::sin(az), range * std::cos(az)};
      if (!near_road(p, r)) break;
    }
    t.crown_radius_m = r;
    t.crown_half_height_m = r * rng.uniform(1.0, 1.5);
    t.crown_centre_m = {p.x(), p.y(), w.ground_height_m + t.crown_half_height_m +
                                          rng.uniform(0.5, 3.0)};
    t.albedo = {rng.uniform(0.08, 0.16), rng.uniform(0.18, 0.3), rng.uniform(0.06, 0.12)};
    trees_.push_back(t);
  }
  // Bushes sway near where the targets go.
  double az_lo = -kPi / 3, az_hi = kPi / 3;
  if (!scenario.targets.empty()) {
    az_lo = kInf;
    az_hi = -kInf;
    for (const auto& tg : scenario.targets) {
      for (const auto& wp : tg.waypoints) {
        const double az = std::atan2(wp.position_m.x(), wp.position_m.y());
        az_lo = std::min(az_lo, az);
        az_hi = std::max(az_hi, az);
      }
    }
  }
  const DistractorSpec& d = w.distractors;
  for (int i = 0; i < d.bushes; ++i) {
    Bush b;
    const double az = rng.uniform(az_lo - 0.2, az_hi + 0.2);
    const double range = rng.uniform(kBushMinRangeM, kBushMaxRangeM);
    b.radius_m = rng.uniform(0.6, 1.8);
    b.centre_m = {range * std::sin(az), range * std::cos(az), w.ground_height_m + b.radius_m};
    b.phase_rad = rng.uniform(0.0, 2.0 * kPi);
    b.albedo = {rng.uniform(0.1, 0.2), rng.uniform(0.25, 0.4), rng.uniform(0.08, 0.15)};
    bushes_.push_back(b);
  }
}

double World::ridge_elevation(double az_rad) const {
  // Periodic in azimuth: sample the noise on a circle.
  constexpr double kRidgeCircleRadius = 12.0;
  const double x = kRidgeCircleRadius * std::sin(az_rad), y = kRidgeCircleRadius * std::cos(az_rad);
  const double n = fbm(x, y, 4.0, 0.0, 5, texture_seed_ + 11);
  return core::deg_to_rad(kRidgeMeanDeg + 2.0 * kRidgeAmplitudeDeg * n);
}

void World::render_column(const Eigen::Vector3d& o, double az, const Panorama& pano, int column,
                          int rows, cv::Vec3b* bgr, float* depth, int bgr_step,
                          int depth_step) const {
  const WorldSpec& w = scenario_->world;
  const Eigen::Vector2d o2 = o.head<2>();
  const Eigen::Vector2d dir(std::sin(az), std::cos(az));
  const double oz = o.z();
  auto lambert = [&](const Eigen::Vector3d& n) { return sun_light(n); };
  const double pixel_rad = 1.0 / pano.px_per_rad;

  std::vector<Hit> hits;
  for (size_t i = 0; i < buildings_.size(); ++i) {
    const Building& b = buildings_[i];
    const double c = std::cos(b.yaw_rad), s = std::sin(b.yaw_rad);
    const Eigen::Vector2d rel = o2 - b.centre_m;
    const Eigen::Vector2d p(c * rel.x() + s * rel.y(), -s * rel.x() + c * rel.y());
    const Eigen::Vector2d d(c * dir.x() + s * dir.y(), -s * dir.x() + c * dir.y());
    double t_in = -kInf, t_out = kInf;
    int axis_in = 0;
    for (int k = 0; k < 2; ++k) {
      if (std::abs(d[k]) < 1e-12) {
        if (std::abs(p[k]) > b.half_size_m[k]) t_out = -kInf;
        continue;
      }
      double t0 = (-b.half_size_m[k] - p[k]) / d[k], t1 = (b.half_size_m[k] - p[k]) / d[k];
      if (t0 > t1) std::swap(t0, t1);
      if (t0 > t_in) {
        t_in = t0;
        axis_in = k;
      }
      t_out = std::min(t_out, t1);
    }
    if (!(t_out > t_in) || t_in <= 0.0) continue;
    Hit h;
    h.kind = 0;
    h.index = static_cast<int>(i);
    h.t = t_in;
    h.t_far = t_out;
    const double ground = w.ground_height_m;
    h.el_lo = std::atan2(ground - oz, t_in);
    h.el_hi = std::max(std::atan2(ground + b.height_m - oz, t_in),
                       std::atan2(ground + b.height_m - oz, t_out));
    const Eigen::Vector2d hit_local = p + t_in * d;
    h.face_u = hit_local[1 - axis_in] + b.half_size_m[1 - axis_in];
    Eigen::Vector2d n_local(0.0, 0.0);
    n_local[axis_in] = d[axis_in] > 0 ? -1.0 : 1.0;
    h.normal = {c * n_local.x() - s * n_local.y(), s * n_local.x() + c * n_local.y()};
    hits.push_back(h);
  }
  for (size_t i = 0; i < trees_.size(); ++i) {
    const Tree& t = trees_[i];
    const Eigen::Vector2d rel = t.crown_centre_m.head<2>() - o2;
    const double along = rel.dot(dir);
    const double lateral = dir.x() * rel.y() - dir.y() * rel.x();
    if (along <= t.crown_radius_m || std::abs(lateral) >= t.crown_radius_m) continue;
    const double chord = std::sqrt(t.crown_radius_m * t.crown_radius_m - lateral * lateral);
    const double hz = t.crown_half_height_m * chord / t.crown_radius_m;
    Hit h;
    h.kind = 1;
    h.index = static_cast<int>(i);
    h.t = along - chord;
    h.el_lo = std::atan2(t.crown_centre_m.z() - hz - oz, along);
    h.el_hi = std::atan2(t.crown_centre_m.z() + hz - oz, along);
    h.lateral = lateral / t.crown_radius_m;
    hits.push_back(h);
  }
  std::sort(hits.begin(), hits.end(), [](const Hit& a, const Hit& b) { return a.t < b.t; });

  const double ridge_el = ridge_elevation(az);
  const double contrast = w.texture_contrast;
  const Rgb grass{0.25, 0.33, 0.14};
  const Rgb field{0.36, 0.32, 0.18};
  const Rgb asphalt{0.16, 0.16, 0.17};
  const Rgb lane{0.85, 0.85, 0.8};
  const Rgb hill{0.22, 0.27, 0.22};
  const Rgb sky_tint{0.82, 0.9, 1.0};
  const double ground_scale = w.ground_brightness / 0.4;
  const double ground_light = lambert(Eigen::Vector3d::UnitZ());
  const double ground_amp = ground_first_amplitude(w.ground_texture_octaves, w.ground_texture_gain);

  for (int row = 0; row < rows; ++row) {
    const double el = pano.el_max_rad - (row + 0.5) * pixel_rad;
    Rgb colour;
    double range = kInf;
    const Hit* hit = nullptr;
    for (const Hit& h : hits) {
      if (el >= h.el_lo && el <= h.el_hi) {
        hit = &h;
        break;
      }
    }
    const double ground_t = el < 0.0 ? (oz - w.ground_height_m) / std::tan(-el) : kInf;
    if (hit && hit->t < ground_t) {
      range = hit->t / std::cos(el);
      if (hit->kind == 0) {
        const Building& b = buildings_[static_cast<size_t>(hit->index)];
        const double z = oz + hit->t * std::tan(el) - w.ground_height_m;
        if (z > b.height_m) {  // roof seen from above
          colour = b.albedo * (0.6 * lambert(Eigen::Vector3d::UnitZ()));
          range = (b.height_m + w.ground_height_m - oz) / std::sin(el);
        } else {
          const Eigen::Vector3d n(hit->normal.x(), hit->normal.y(), 0.0);
          colour = b.albedo * lambert(n);
          const double fu = hit->face_u / b.window_pitch_m - std::floor(hit->face_u / b.window_pitch_m);
          const double fz = z / b.floor_height_m - std::floor(z / b.floor_height_m);
          if (z > 1.0 && z < b.height_m - 0.8 && fu > 0.25 && fu < 0.7 && fz > 0.3 && fz < 0.75) {
            const auto cell = hash64(static_cast<std::uint64_t>(hit->index),
                                     static_cast<std::uint64_t>(hit->face_u / b.window_pitch_m),
                                     static_cast<std::uint64_t>(z / b.floor_height_m));
            const double lit = static_cast<double>(cell % 1000) / 1000.0;
            colour = lit > 0.85 ? Rgb{0.7, 0.65, 0.5} : Rgb{0.08, 0.1, 0.13};
          }
        }
      } else {
        const Tree& t = trees_[static_cast<size_t>(hit->index)];
        const double shade = 0.55 + 0.45 * std::sqrt(std::max(0.0, 1.0 - hit->lateral * hit->lateral));
        const double leaf = 1.0 + 1.6 * contrast *
                                      fbm(az * 600.0, el * 600.0, 2.0, 0.0, 3,
                                          texture_seed_ + 40 + static_cast<std::uint64_t>(hit->index));
        colour = t.albedo * (shade * leaf * lambert(Eigen::Vector3d::UnitZ()) * 1.4);
      }
    } else if (ground_t < ridge_range_m_) {
      const Eigen::Vector2d p = o2 + ground_t * dir;
      const double footprint = ground_t * pixel_rad / std::max(std::sin(-el), 1e-6);
      range = ground_t / std::cos(el);
      const double patch = value_noise(p.x() / 60.0, p.y() / 60.0, texture_seed_ + 1);
      Rgb base = mix(grass, field, smooth(std::clamp((patch - 0.45) * 4.0, 0.0, 1.0)));
      double tex = 1.0 + 2.0 * contrast * fbm(p.x(), p.y(), w.ground_texture_wavelength_m,
                                              footprint, w.ground_texture_octaves,
                                              texture_seed_ + 2, w.ground_texture_gain, ground_amp);
      if (w.road && std::abs(p.y() - w.road_distance_m) < 0.5 * w.road_width_m) {
        base = asphalt;
        tex = 1.0 + 0.5 * contrast * fbm(p.x(), p.y(), 4.0, footprint, 3, texture_seed_ + 3);
        const double dash = p.x() / kLaneDashPeriodM - std::floor(p.x() / kLaneDashPeriodM);
        if (std::abs(p.y() - w.road_distance_m) < kLaneHalfWidthM &&
            dash < kLaneDashLengthM / kLaneDashPeriodM && footprint < 2.0) {
          base = lane;
        }
      }
      colour = base * (ground_scale * tex * ground_light * 1.5);
    } else if (el < ridge_el) {
      range = ridge_range_m_ / std::cos(el);
      const double tex = 1.0 + 2.0 * contrast * fbm(az * 300.0, el * 300.0, 8.0, 0.0, 4, texture_seed_ + 5);
      colour = hill * (tex * ground_scale * 1.2);
    } else {
      const double up = std::clamp(el / std::max(pano.el_max_rad, 1e-3), 0.0, 1.0);
      const double cloud = fbm(az * 40.0, el * 120.0, 3.0, 0.0, 4, texture_seed_ + 6);
      colour = sky_tint * (w.sky_brightness * (1.0 - 0.2 * up) * (1.0 + 0.6 * contrast * cloud));
    }
    bgr[row * bgr_step + column] = to_bgr(colour);
    depth[row * depth_step + column] = static_cast<float>(range);
  }
}

Panorama World::render_panorama(const Eigen::Vector3d& origin_m, double pad_rad) const {
  const WorldSpec& w = scenario_->world;
  Panorama p;
  p.origin_m = origin_m;
  p.px_per_rad = w.panorama_px_per_deg * 180.0 / kPi;
  p.az_period_px = std::round(2.0 * kPi * p.px_per_rad);
  p.px_per_rad = p.az_period_px / (2.0 * kPi);  // whole number of columns per turn
  const int pad_px = static_cast<int>(std::ceil(pad_rad * p.px_per_rad));
  const int period = static_cast<int>(p.az_period_px);
  const int cols = period + 2 * pad_px;
  const int rows = static_cast<int>(
      std::ceil((w.panorama_max_elevation_rad - w.panorama_min_elevation_rad) * p.px_per_rad));
  p.az_min_rad = -kPi - pad_px / p.px_per_rad;
  p.el_max_rad = w.panorama_max_elevation_rad;
  p.bgr.create(rows, cols, CV_8UC3);
  p.depth.create(rows, cols, CV_32FC1);
  // Render one turn, then copy the wrap padding.
  cv::Mat turn_bgr = p.bgr.colRange(pad_px, pad_px + period);
  cv::Mat turn_depth = p.depth.colRange(pad_px, pad_px + period);
  cv::parallel_for_(cv::Range(0, period), [&](const cv::Range& r) {
    for (int c = r.start; c < r.end; ++c) {
      const double az = -kPi + (c + 0.5) / p.px_per_rad;
      render_column(origin_m, az, p, c, rows, turn_bgr.ptr<cv::Vec3b>(0), turn_depth.ptr<float>(0),
                    static_cast<int>(turn_bgr.step1() / 3), static_cast<int>(turn_depth.step1()));
    }
  });
  if (pad_px > 0) {
    p.bgr.colRange(period, period + pad_px).copyTo(p.bgr.colRange(0, pad_px));
    p.depth.colRange(period, period + pad_px).copyTo(p.depth.colRange(0, pad_px));
    p.bgr.colRange(pad_px, 2 * pad_px).copyTo(p.bgr.colRange(period + pad_px, cols));
    p.depth.colRange(pad_px, 2 * pad_px).copyTo(p.depth.colRange(period + pad_px, cols));
  }
  cv::cvtColor(p.bgr, p.gray, cv::COLOR_BGR2GRAY);
  p.sky_bgr = p.bgr.at<cv::Vec3b>(0, cols / 2);
  p.ground_bgr = p.bgr.at<cv::Vec3b>(rows - 1, cols / 2);
  p.sky_gray = p.gray.at<std::uint8_t>(0, cols / 2);
  p.ground_gray = p.gray.at<std::uint8_t>(rows - 1, cols / 2);
  return p;
}

void World::objects_at(double t, std::vector<ObjectState>* objects) const {
  objects->clear();
  for (size_t i = 0; i < scenario_->targets.size(); ++i) {
    const TargetSpec& tg = scenario_->targets[i];
    ObjectState o;
    o.centre_m = tg.position_at(t);
    o.half_size_m = 0.5 * tg.size_m;
    Eigen::Vector3d v = tg.velocity_at(t);
    constexpr double kMinSpeedForHeading = 0.05;
    if (v.head<2>().norm() < kMinSpeedForHeading && tg.waypoints.size() > 1) {
      v = tg.waypoints.back().position_m - tg.waypoints.front().position_m;
    }
    o.heading_rad = std::atan2(v.x(), v.y());
    o.shape = tg.size_m.x() >= kMinObjectLengthForBoxM ? ObjectShape::kBox : ObjectShape::kEllipsoid;
    const Rgb chroma{tg.colour_rgb[0], tg.colour_rgb[1], tg.colour_rgb[2]};
    o.albedo = chroma * (tg.brightness / std::max(chroma.luma(), 1e-6));
    o.target_index = static_cast<int>(i);
    objects->push_back(o);
  }
  const DistractorSpec& d = scenario_->world.distractors;
  for (const Bush& b : bushes_) {
    ObjectState o;
    const double sway = d.sway_amplitude_m * std::sin(2.0 * kPi * t / d.sway_period_s + b.phase_rad);
    o.centre_m = b.centre_m + Eigen::Vector3d(sway, 0.0, 0.0);
    o.half_size_m = Eigen::Vector3d::Constant(b.radius_m);
    o.shape = ObjectShape::kEllipsoid;
    o.albedo = b.albedo;
    objects->push_back(o);
  }
}

double World::sun_light(const Eigen::Vector3d& n) const {
  constexpr double kAmbient = 0.45;
  return kAmbient + (1.0 - kAmbient) * std::max(0.0, n.dot(sun_dir_));
}

double World::illumination(double t) const {
  const DistractorSpec& d = scenario_->world.distractors;
  return 1.0 + d.illumination_amplitude * std::sin(2.0 * kPi * t / d.illumination_period_s);
}

double World::cloud_light(const Eigen::Vector2d& p, double t) const {
  const DistractorSpec& d = scenario_->world.distractors;
  if (!d.cloud_shadows) return 1.0;
  const Eigen::Vector2d q = (p - d.cloud_velocity_m_s * t) / d.cloud_scale_m;
  const double n = value_noise(q.x(), q.y(), texture_seed_ + 99) * 0.7 +
                   value_noise(2.3 * q.x(), 2.3 * q.y(), texture_seed_ + 98) * 0.3;
  constexpr double kCloudEdgeLo = 0.5, kCloudEdgeHi = 0.62;
  return 1.0 - d.cloud_shadow_depth *
                   smooth(std::clamp((n - kCloudEdgeLo) / (kCloudEdgeHi - kCloudEdgeLo), 0.0, 1.0));
}

}  // namespace ptz::sim
