// The simulated world: a ground plane, a static backdrop (buildings, trees, a road, far hills, sky)
// generated deterministically from the scenario seed, moving targets, and distractors (swaying bushes,
// illumination changes, cloud shadows). All positions in the world ENU frame (metres).
//
// The static backdrop is pre-rendered once per gimbal position into an equirectangular panorama
// (azimuth clockwise from north, elevation up), with a depth channel so that targets can be occluded
// by it. Rendering a camera frame then warps that panorama (sim/render.hpp).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

#include "sim/scenario.hpp"

namespace ptz::sim {

// SplitMix64: tiny, fast, and the same sequence on every platform (std distributions are not).
class Rng {
 public:
  explicit Rng(std::uint64_t seed) : state_(seed) {}
  std::uint64_t next() {
    std::uint64_t z = (state_ += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  double uniform() { return static_cast<double>(next() >> 11) * 0x1.0p-53; }  // [0, 1)
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  double normal();  // standard normal (Box-Muller)

 private:
  std::uint64_t state_;
};

// Deterministic hash of integers to [0, 1), for procedural textures.
std::uint64_t hash64(std::uint64_t a, std::uint64_t b = 0, std::uint64_t c = 0);

// Linear RGB albedo / radiance, 0..1.
struct Rgb {
  double r = 0.0, g = 0.0, b = 0.0;
  double luma() const { return 0.299 * r + 0.587 * g + 0.114 * b; }
  Rgb operator*(double s) const { return {r * s, g * s, b * s}; }
};

struct Building {
  Eigen::Vector2d centre_m;   // EN
  double yaw_rad = 0.0;       // rotation of its footprint
  Eigen::Vector2d half_size_m;  // half width (along its x), half depth (along its y)
  double height_m = 10.0;
  Rgb albedo;
  double floor_height_m = 3.0, window_pitch_m = 3.0;
};

struct Tree {
  Eigen::Vector3d crown_centre_m;  // ENU
  double crown_radius_m = 3.0;     // horizontal
  double crown_half_height_m = 4.0;
  Rgb albedo;
};

// A moving object drawn on top of the backdrop: targets and swaying bushes.
enum class ObjectShape { kBox, kEllipsoid };
struct ObjectState {
  Eigen::Vector3d centre_m;        // ENU
  Eigen::Vector3d half_size_m;     // along its heading, across, up
  double heading_rad = 0.0;        // azimuth of its length axis (clockwise from north)
  ObjectShape shape = ObjectShape::kBox;
  Rgb albedo;
  int target_index = -1;           // index into Scenario::targets, -1 for distractors
};

// Equirectangular panorama of the static backdrop seen from one point.
struct Panorama {
  Eigen::Vector3d origin_m;  // ENU point it was rendered from
  double px_per_rad = 0.0;
  double az_min_rad = 0.0;   // azimuth of column coordinate -0.5 (left edge); columns wrap-padded
  double el_max_rad = 0.0;   // elevation of row coordinate -0.5 (top edge)
  double az_period_px = 0.0;  // columns per 360 degrees
  cv::Mat bgr;    // CV_8UC3
  cv::Mat gray;   // CV_8UC1
  cv::Mat depth;  // CV_32FC1 range in metres (infinity for sky)
  std::uint8_t sky_gray = 0, ground_gray = 0;  // values beyond the top / bottom rows
  cv::Vec3b sky_bgr, ground_bgr;
  // Panorama coordinates (column, row; pixel centres at integers) of an azimuth/elevation.
  double column(double az_rad) const { return (az_rad - az_min_rad) * px_per_rad - 0.5; }
  double row(double el_rad) const { return (el_max_rad - el_rad) * px_per_rad - 0.5; }
};

class World {
 public:
  explicit World(const Scenario& scenario);

  const Scenario& scenario() const { return *scenario_; }
  const std::vector<Building>& buildings() const { return buildings_; }
  const std::vector<Tree>& trees() const { return trees_; }

  // Renders the static backdrop from `origin_m` (a gimbal position). `pad_rad` extra azimuth on
  // each side so that a camera's view never straddles the wrap seam of the image.
  Panorama render_panorama(const Eigen::Vector3d& origin_m, double pad_rad) const;

  // Targets and distractor objects at time t (seconds since scenario start).
  void objects_at(double t_s, std::vector<ObjectState>* objects) const;

  // Global illumination factor at time t (1 = nominal).
  double illumination(double t_s) const;
  // Light factor (1 = sunlit, < 1 under a cloud shadow) at a ground point at time t.
  double cloud_light(const Eigen::Vector2d& point_en_m, double t_s) const;

  double ridge_range_m() const { return ridge_range_m_; }
  // Light factor of a surface with unit normal `n` (ENU) under the scenario's sun (ambient + Lambert).
  double sun_light(const Eigen::Vector3d& n) const;

 private:
  void render_column(const Eigen::Vector3d& origin_m, double az_rad, const Panorama& pano,
                     int column, int rows, cv::Vec3b* bgr, float* depth, int bgr_step,
                     int depth_step) const;
  double ridge_elevation(double az_rad) const;

  const Scenario* scenario_;
  std::vector<Building> buildings_;
  std::vector<Tree> trees_;
  struct Bush {
    Eigen::Vector3d centre_m;
    double radius_m, phase_rad;
    Rgb albedo;
  };
  std::vector<Bush> bushes_;
  std::uint64_t texture_seed_ = 0;
  double ridge_range_m_ = 4000.0;
  Eigen::Vector3d sun_dir_ = Eigen::Vector3d::UnitZ();  // unit, towards the sun (ENU)
};

}  // namespace ptz::sim
