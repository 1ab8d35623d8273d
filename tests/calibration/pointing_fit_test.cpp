#include "calibration/pointing_fit.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>

#include "calibration/pointing_file.hpp"
#include "calibration/synthetic_rig.hpp"
#include "core/angles.hpp"

namespace ptz::calibration {
namespace {

using core::deg_to_rad;

bool contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

// Shared data: one rig, a 5-deg grid recorded both ways.
class PointingFitTest : public ::testing::Test {
 protected:
  static SyntheticRigOptions options(bool noise) {
    SyntheticRigOptions o;
    o.noise = noise;
    o.seed = 5;
    return o;
  }
  std::vector<Correspondence> record(const SyntheticRig& rig, double spacing_deg,
                                     std::uint64_t seed = 9) const {
    std::mt19937_64 rng(seed);
    return rig.record(rig.grid(spacing_deg), rng);
  }
  // RMS pointing error against the truth at `factor` x the plane distance.
  static double eval_rms(const core::PointingMap& map, const SyntheticRig& rig, double factor,
                         bool with_range, int n = 300) {
    std::mt19937_64 rng(77);
    const auto set = rig.eval_set(n, factor, with_range ? 0.05 : 0.0, rng);
    double sum = 0;
    for (const auto& s : set) {
      const core::PointingResult r = map.query(s.query);
      EXPECT_TRUE(r.usable());
      const double e = rig.pointing_error_rad(r.slave, s.target_in_world);
      sum += e * e;
    }
    return std::sqrt(sum / set.size());
  }
};

TEST_F(PointingFitTest, MissingNodeIsNamed) {
  const SyntheticRig rig(options(true));
  const core::LutGrid grid = rig.grid(5.0);
  auto data = record(rig, 5.0);
  const double pan = grid.pan_of(2), tilt = grid.tilt_of(3);
  std::erase_if(data, [&](const Correspondence& c) {
    return std::abs(c.master.pan_rad - pan) < 1e-3 && std::abs(c.master.tilt_rad - tilt) < 1e-3;
  });
  const auto lo = rig.lut_fit_options(grid, OffsetUse::kFold);
  const auto h = fit_homography_lut(data, lo);
  EXPECT_FALSE(h.ok());
  EXPECT_TRUE(contains(h.error, "node [i=2, j=3] (pan 0.000 deg, tilt 5.000 deg)")) << h.error;
  EXPECT_TRUE(contains(h.error, "no correspondences (missing node)")) << h.error;
  const auto d = fit_direction_lut(data, lo);
  EXPECT_FALSE(d.ok());
  EXPECT_TRUE(contains(d.error, "node [i=2, j=3]")) << d.error;
}

TEST_F(PointingFitTest, DegenerateNodeDataIsNamed) {
  const SyntheticRig rig(options(true));
  const core::LutGrid grid = rig.grid(5.0);
  const auto lo = rig.lut_fit_options(grid, OffsetUse::kFold);
  const auto base = record(rig, 5.0);
  // Indices of node (1, 4)'s correspondences.
  std::vector<size_t> node;
  for (size_t k = 0; k < base.size(); ++k) {
    if (std::abs(base[k].master.pan_rad - grid.pan_of(1)) < 1e-3 &&
        std::abs(base[k].master.tilt_rad - grid.tilt_of(4)) < 1e-3) {
      node.push_back(k);
    }
  }
  ASSERT_EQ(node.size(), 9u);
  const std::string name = "node [i=1, j=4]";
  {  // fewer than 4 points
    auto data = base;
    for (size_t k = 3; k < node.size(); ++k) data[node[k]].master.pan_rad = 1e6;  // marked
    std::erase_if(data, [](const Correspondence& c) { return c.master.pan_rad == 1e6; });
    const auto r = fit_homography_lut(data, lo);
    EXPECT_TRUE(contains(r.error, name) && contains(r.error, "at least 4 points, got 3"))
        << r.error;
  }
  {  // collinear pixels
    auto data = base;
    for (size_t k = 0; k < node.size(); ++k) {
      data[node[k]].master_pixel = {100.0 + 90.0 * k, 80.0 + 60.0 * k};
    }
    const auto r = fit_homography_lut(data, lo);
    EXPECT_TRUE(contains(r.error, name) && contains(r.error, "collinear")) << r.error;
  }
  {  // clustered pixels
    auto data = base;
    for (size_t k = 0; k < node.size(); ++k) {
      data[node[k]].master_pixel = {500.0 + (k % 3), 300.0 + (k / 3)};
    }
    const auto r = fit_direction_lut(data, lo);
    EXPECT_TRUE(contains(r.error, name) && contains(r.error, "clustered")) << r.error;
  }
  {  // duplicate correspondence
    auto data = base;
    data[node[4]] = data[node[1]];
    const auto r = fit_homography_lut(data, lo);
    EXPECT_TRUE(contains(r.error, name) && contains(r.error, "duplicates")) << r.error;
  }
  {  // a correspondence off the grid
    auto data = base;
    data[node[0]].master.pan_rad += deg_to_rad(1.0);
    const auto r = fit_homography_lut(data, lo);
    EXPECT_TRUE(contains(r.error, "is not within") && contains(r.error, "of a grid node"))
        << r.error;
  }
}

TEST_F(PointingFitTest, PurePanDataIsRejectedByEveryModel) {
  const SyntheticRig rig(options(true));
  std::mt19937_64 rng(4);
  std::vector<Correspondence> data;
  for (double pan : {-10.0, -5.0, 0.0, 5.0, 10.0})
    rig.record_node({deg_to_rad(pan), 0.0}, rng, &data);
  const auto lo = rig.lut_fit_options(rig.grid(5.0), OffsetUse::kFold);
  const auto h = fit_homography_lut(data, lo);
  EXPECT_TRUE(contains(h.error, "data from pure pan only")) << h.error;
  const auto d = fit_direction_lut(data, lo);
  EXPECT_TRUE(contains(d.error, "data from pure pan only")) << d.error;
  const auto r = fit_rig_model(data, rig.rig_fit_options(OffsetUse::kFold));
  EXPECT_TRUE(contains(r.error, "data from pure pan only")) << r.error;
}

TEST_F(PointingFitTest, RigModelRejectsTooFewAndDuplicates) {
  const SyntheticRig rig(options(true));
  auto data = record(rig, 10.0);
  const auto ro = rig.rig_fit_options(OffsetUse::kFold);
  const std::vector<Correspondence> few(data.begin(), data.begin() + 5);
  EXPECT_TRUE(contains(fit_rig_model(few, ro).error, "at least 12 correspondences, got 5"));
  data[7] = data[3];
  EXPECT_TRUE(contains(fit_rig_model(data, ro).error, "correspondences 3 and 7 are duplicates"));
}

TEST_F(PointingFitTest, NeighbouringNodesShareSignAndGauge) {
  const SyntheticRig rig(options(true));
  const core::LutGrid grid = rig.grid(5.0);
  const auto data = record(rig, 5.0);
  auto lo = rig.lut_fit_options(grid, OffsetUse::kFold);
  const auto h = fit_homography_lut(data, lo);
  lo.master_camera = rig.master_camera_ptr();
  const auto d = fit_direction_lut(data, lo);
  ASSERT_TRUE(h.ok() && d.ok()) << h.error << d.error;
  for (int j = 0; j < grid.tilt_count; ++j) {
    for (int i = 0; i + 1 < grid.pan_count; ++i) {
      const auto& a = h.map->nodes()[grid.index(i, j)];
      const auto& b = h.map->nodes()[grid.index(i + 1, j)];
      EXPECT_DOUBLE_EQ(a(2, 2), 1.0);
      // Same gauge: neighbours nearly equal elementwise (pan relative to the master).
      EXPECT_LT((a - b).norm() / a.norm(), 0.05);
      const auto& da = d.map->nodes()[grid.index(i, j)];
      const auto& db = d.map->nodes()[grid.index(i + 1, j)];
      EXPECT_NEAR(da.norm(), 1.0, 1e-12);
      EXPECT_GT((da.transpose() * db).trace(), 0.99);  // same sign, nearly the same matrix
    }
  }
}

TEST_F(PointingFitTest, DirectionLutNoiseFreeIsExactOnThePlane) {
  const SyntheticRig rig(options(false));
  const core::LutGrid grid = rig.grid(2.0);
  auto lo = rig.lut_fit_options(grid, OffsetUse::kFold);
  lo.master_camera = rig.master_camera_ptr();
  const auto d = fit_direction_lut(record(rig, 2.0), lo);
  ASSERT_TRUE(d.ok()) << d.error;
  EXPECT_LT(eval_rms(*d.map, rig, 1.0, false), 2e-5);
}

TEST_F(PointingFitTest, HomographyLutFailsOffThePlaneRigModelDoesNot) {
  const SyntheticRig rig(options(true));
  const core::LutGrid grid = rig.grid(5.0);
  const auto data = record(rig, 5.0);
  const auto h = fit_homography_lut(data, rig.lut_fit_options(grid, OffsetUse::kFold));
  ASSERT_TRUE(h.ok()) << h.error;
  const double on = eval_rms(*h.map, rig, 1.0, false);
  const double off = eval_rms(*h.map, rig, 0.8, false);
  EXPECT_LT(on, 0.5e-3);
  EXPECT_GT(off, 1.0e-3);  // parallax: ~B * (1/0.8r - 1/r) = 2.5 mrad
  const RigFitResult r = fit_rig_model(data, rig.rig_fit_options(OffsetUse::kFold));
  ASSERT_TRUE(r.ok()) << r.error;
  EXPECT_LT(eval_rms(*r.map, rig, 1.0, false), 0.3e-3);
  EXPECT_LT(eval_rms(*r.map, rig, 2.0, true), 1.0e-3);
  EXPECT_LT(eval_rms(*r.map, rig, 10.0, true), 0.5e-3);
}

TEST_F(PointingFitTest, SelectionPicksSimplestWithinBudgetAndFileRoundTrips) {
  const SyntheticRig rig(options(true));
  const core::LutGrid grid = rig.grid(10.0);
  const auto data = record(rig, 10.0);
  const auto lo = rig.lut_fit_options(grid, OffsetUse::kFold);
  const auto ro = rig.rig_fit_options(OffsetUse::kFold);
  SelectionOptions so;
  so.slave_half_fov_rad = rig.slave_half_fov_rad();
  const PointingCalibration cal = calibrate_pointing(data, lo, ro, so);
  ASSERT_EQ(cal.report.candidates.size(), 3u);
  for (const auto& c : cal.report.candidates) {
    EXPECT_TRUE(c.fitted) << c.error;
    EXPECT_GT(c.held_out.count, 0);
    EXPECT_GE(c.held_out.rms_rad, 0.5 * c.training.rms_rad);
  }
  // A flat scene: the table is within 1/10 of the half field of view (2.1 mrad).
  EXPECT_EQ(cal.report.recommended, core::PointingModelKind::kHomographyLut) << cal.report.reason;
  EXPECT_TRUE(cal.report.recommended_within_budget);

  SelectionOptions tight = so;
  tight.budget_rad = 1e-6;  // nothing fits: the lowest held-out error wins
  const PointingCalibration cal2 = calibrate_pointing(data, lo, ro, tight);
  EXPECT_FALSE(cal2.report.recommended_within_budget);
  EXPECT_TRUE(contains(cal2.report.reason, "no model within the budget")) << cal2.report.reason;
  double best = 1e9;
  for (const auto& c : cal2.report.candidates) best = std::min(best, c.held_out.rms_rad);
  for (const auto& c : cal2.report.candidates) {
    if (c.kind == cal2.report.recommended) {
      EXPECT_EQ(c.held_out.rms_rad, best);
    }
  }

  // File: written atomically, read back to the same answers for every model.
  const std::string path = std::string(PTZ_BINARY_DIR) + "/pointing_fit_test.json";
  PointingCalibration all = cal2;
  for (auto kind : {core::PointingModelKind::kHomographyLut, core::PointingModelKind::kDirectionLut,
                    core::PointingModelKind::kRigModel}) {
    all.report.recommended = kind;
    save_pointing_calibration(all, path);
    EXPECT_FALSE(std::filesystem::exists(path + ".tmp." + std::to_string(::getpid())));
    const LoadedPointing loaded = load_pointing_calibration(path);
    EXPECT_EQ(loaded.kind, kind);
    EXPECT_EQ(loaded.report["recommended"], core::to_string(kind));
    for (size_t k = 0; k < data.size(); k += 7) {
      core::PointingQuery q;
      q.master = data[k].master;
      q.master_pixel = data[k].master_pixel;
      const auto a = all.selected()->query(q), b = loaded.map->query(q);
      EXPECT_NEAR(a.slave.pan_rad, b.slave.pan_rad, 1e-12);
      EXPECT_NEAR(a.slave.tilt_rad, b.slave.tilt_rad, 1e-12);
    }
  }
  // A newer version or a damaged field is refused with the key named.
  auto doc = calibration_to_json(all);
  doc["version"] = kPointingFileVersion + 1;
  try {
    pointing_from_json(doc, "test.json");
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_TRUE(contains(e.what(), "test.json: version: unsupported version")) << e.what();
  }
  doc = calibration_to_json(all);
  doc["models"]["RigModel"]["plane"].erase("offset_m");
  try {
    pointing_from_json(doc, "test.json");
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_TRUE(contains(e.what(), "models.RigModel.plane.offset_m: missing")) << e.what();
  }
  // Reference pairs (for `check`) survive the file; a damaged one is refused by its index.
  all.reference_pairs = {data[0], data[5]};
  doc = calibration_to_json(all);
  const LoadedPointing with_refs = pointing_from_json(doc, "test.json");
  ASSERT_EQ(with_refs.reference_pairs.size(), 2u);
  EXPECT_EQ(with_refs.reference_pairs[1].master_pixel, data[5].master_pixel);
  EXPECT_EQ(with_refs.reference_pairs[1].slave.pan_rad, data[5].slave.pan_rad);
  EXPECT_EQ(with_refs.reference_pairs[1].slave_offset_px, data[5].slave_offset_px);
  doc["reference_pairs"][1]["master_pixel"] = {1.0};
  try {
    pointing_from_json(doc, "test.json");
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_TRUE(contains(e.what(), "reference_pairs[1].master_pixel: not an array of 2 numbers"))
        << e.what();
  }
  doc["reference_pairs"][1]["master_pixel"] = {1.0, 2.0};
  doc["reference_pairs"][0]["slave"].erase("tilt_rad");
  try {
    pointing_from_json(doc, "test.json");
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_TRUE(contains(e.what(), "reference_pairs[0].slave.tilt_rad: missing")) << e.what();
  }
  std::filesystem::remove(path);
}

// Folds: dealt round-robin within each node; by point, every observation of one world point (its
// measured pair and the same feature found in other nodes' master images) in one fold.
TEST(CrossValidationFolds, DealtWithinNodesAndKeptTogetherByPoint) {
  core::LutGrid grid;
  grid.pan_min_rad = 0.0;
  grid.pan_step_rad = deg_to_rad(10);
  grid.pan_count = 2;
  grid.tilt_min_rad = 0.0;
  grid.tilt_step_rad = deg_to_rad(5);
  grid.tilt_count = 2;
  std::vector<Correspondence> data;
  auto add = [&](double pan_deg, int point_id) {
    Correspondence c;
    c.master = {deg_to_rad(pan_deg), 0.0};
    c.point_id = point_id;
    data.push_back(c);
  };
  // Node (0, 0): points 1..4 and one of its own; node (10, 0): point 1 again at its second place,
  // point 3 at its first, then two of their own.
  for (int id : {1, 2, 3, 4, -1}) add(0, id);
  for (int id : {-1, 1, -1, 3}) add(10, id);
  const double tol = deg_to_rad(0.05);
  const std::vector<int> by_node = cross_validation_folds(data, grid, tol, 3);
  EXPECT_EQ(by_node, (std::vector<int>{0, 1, 2, 0, 1, 0, 1, 2, 0}));
  const std::vector<int> by_point = folds_by_point(data, by_node);
  // Point 1's second observation (node-dealt fold 1) joins its first (0); point 3's (0) joins 2.
  EXPECT_EQ(by_point, (std::vector<int>{0, 1, 2, 0, 1, 0, 0, 2, 2}));
}

}  // namespace
}  // namespace ptz::calibration
