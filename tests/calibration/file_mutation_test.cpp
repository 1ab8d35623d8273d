// Damaged calibration files (tests/support/file_mutations.hpp): the pointing calibration, the
// pairs file, the intrinsics YAML and the zoom lens file. Each loader accepts a copy or refuses it
// with a message naming the file; none crashes, and most damage is refused.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <random>
#include <sstream>
#include <string>

#include "calibration/intrinsics_session.hpp"
#include "calibration/pairs_session.hpp"
#include "calibration/pointing_file.hpp"
#include "calibration/pointing_fit.hpp"
#include "calibration/synthetic_rig.hpp"
#include "calibration/zoom_lens_file.hpp"
#include "core/zoom_lens.hpp"
#include "tests/support/file_mutations.hpp"

namespace ptz::calibration {
namespace {

constexpr int kCopies = 300;

// A calibration of a synthetic rig holding two models (a fitted HomographyLut and the true
// RigModel) and two reference pairs.
PointingCalibration synthetic_calibration() {
  SyntheticRigOptions ro;
  ro.seed = 5;
  const SyntheticRig rig(ro);
  const core::LutGrid grid = rig.grid(10.0);
  std::mt19937_64 rng(1);
  const auto data = rig.record(grid, rng);
  PointingCalibration cal;
  cal.homography_lut = fit_homography_lut(data, rig.lut_fit_options(grid, OffsetUse::kFold)).map;
  core::Plane plane;
  plane.normal = Eigen::Vector3d::UnitY();
  plane.offset_m = 150.0;
  cal.rig_model = std::make_shared<core::RigModel>(rig.truth(), rig.master_camera_ptr(), plane);
  cal.reference_pairs = {data[0], data[3]};
  return cal;
}

// At least this share of the damaged copies refused: a loader that reads nothing back fails.
void expect_mostly_refused(const test::MutationOutcome& o, double share) {
  EXPECT_GE(o.refused, static_cast<int>(share * (o.accepted + o.refused)))
      << o.accepted << " accepted, " << o.refused << " refused";
}

TEST(DamagedFiles, PointingCalibration) {
  const std::string dir = test::fresh_mutation_dir("pointing");
  PointingCalibration cal = synthetic_calibration();
  ASSERT_TRUE(cal.homography_lut);
  for (auto kind : {core::PointingModelKind::kRigModel, core::PointingModelKind::kHomographyLut}) {
    cal.report.recommended = kind;
    const std::string valid = dir + "/valid.json";
    save_pointing_calibration(cal, valid);
    ASSERT_NO_THROW(load_pointing_calibration(valid));
    const auto outcome = test::check_every_mutation(
        test::read_text_file(valid), kCopies, 11 + static_cast<int>(kind), dir,
        std::string("calibration_") + core::to_string(kind), ".json",
        [](const std::string& path) { load_pointing_calibration(path); });
    expect_mostly_refused(outcome, 0.5);
  }
}

// Damage that leaves a number where one belongs: refused by its plausible range, naming the key,
// in every model of the file (not only the one the daemon uses).
TEST(DamagedFiles, ImplausibleNumbersAreRefusedNamingTheKey) {
  PointingCalibration cal = synthetic_calibration();
  ASSERT_TRUE(cal.homography_lut);
  cal.report.recommended = core::PointingModelKind::kHomographyLut;
  const nlohmann::json valid = calibration_to_json(cal);
  ASSERT_NO_THROW(pointing_from_json(valid, "cal.json"));
  auto error_with = [&](const std::function<void(nlohmann::json&)>& damage) {
    nlohmann::json doc = valid;
    damage(doc);
    try {
      pointing_from_json(doc, "cal.json");
    } catch (const std::exception& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  const std::string rig_model = "cal.json: models.RigModel.";
  EXPECT_EQ(error_with([](auto& d) { d["models"]["RigModel"]["master_camera"]["cy"] = -1e308; }),
            rig_model + "master_camera.cy: -1e+308 is outside [-768, 1536]");
  EXPECT_EQ(error_with([](auto& d) { d["models"]["RigModel"]["master_camera"]["fx"] = -1.0; }),
            rig_model + "master_camera.fx: -1 is outside [1e-06, 1e+07]");
  EXPECT_EQ(
      error_with([](auto& d) { d["models"]["RigModel"]["slave"]["offsets"]["tilt_zero_rad"] = 4; }),
      rig_model + "slave.offsets.tilt_zero_rad: 4 is outside [-3.14159, 3.14159]");
  EXPECT_EQ(error_with([](auto& d) {
              d["models"]["RigModel"]["master"]["world_from_base"]["quaternion_wxyz"][0] = 2.0;
            }),
            rig_model + "master.world_from_base.quaternion_wxyz: not a unit quaternion");
  EXPECT_EQ(error_with(
                [](auto& d) { d["models"]["RigModel"]["slave"]["limits"]["tilt_max_rad"] = -1.6; }),
            rig_model + "slave.limits.tilt_max_rad: not above tilt_min_rad");
  EXPECT_EQ(error_with([](auto& d) { d["models"]["HomographyLut"]["nodes"][0][1] = 1e20; }),
            "cal.json: models.HomographyLut.nodes[0]: an element beyond 1e6");
  EXPECT_EQ(error_with([](auto& d) { d["models"]["Unknown"] = nlohmann::json::object(); }),
            "cal.json: models.Unknown: not HomographyLut, DirectionLut or RigModel");
}

TEST(DamagedFiles, PairsFile) {
  const std::string dir = test::fresh_mutation_dir("pairs");
  const std::string valid =
      std::string(PTZ_SOURCE_DIR) + "/tests/calibration/data/false_minimum_pairs.json";
  ASSERT_NO_THROW(read_pairs_file(valid));
  const auto outcome =
      test::check_every_mutation(test::read_text_file(valid), kCopies, 21, dir, "pairs", ".json",
                                 [](const std::string& path) { read_pairs_file(path); });
  expect_mostly_refused(outcome, 0.5);
}

TEST(DamagedFiles, IntrinsicsYaml) {
  const std::string dir = test::fresh_mutation_dir("intrinsics");
  const std::string valid = dir + "/valid.yaml";
  write_intrinsics_yaml(valid, (cv::Mat_<double>(3, 3) << 1108, 0, 639.5, 0, 1108, 399.5, 0, 0, 1),
                        (cv::Mat_<double>(1, 5) << -0.12, 0.05, 1e-4, -2e-4, 0.0), 1280, 800,
                        (cv::Mat_<double>(1, 9) << 0.5, 0.5, 0.3, 0.3, 1e-3, 1e-3, 1e-5, 1e-5, 0));
  ASSERT_NO_THROW(read_intrinsics_yaml(valid));
  const auto outcome = test::check_every_mutation(
      test::read_text_file(valid), kCopies, 31, dir, "intrinsics", ".yaml",
      [](const std::string& path) { read_intrinsics_yaml(path); });
  // YAML shrugs off more damage than JSON (a changed byte in a comment, a deleted "---").
  expect_mostly_refused(outcome, 0.3);
}

TEST(DamagedFiles, ZoomLens) {
  const std::string dir = test::fresh_mutation_dir("zoom");
  std::vector<core::ZoomStep> steps;
  for (int i = 0; i < 5; ++i) {
    core::ZoomStep s;
    s.zoom_encoder = 0.25 * i;
    s.pinhole = {2000.0 + 4000.0 * i, 2000.0 + 4000.0 * i, 640.0 + i, 400.0 - i, 0.0};
    s.distortion.k1 = -0.05 + 0.01 * i;
    steps.push_back(s);
  }
  const core::ZoomLens lens(1280, 800, steps);
  const std::string valid = dir + "/valid.json";
  std::ofstream(valid) << zoom_lens_to_json(lens).dump(2);
  ASSERT_NO_THROW(load_zoom_lens(valid));
  const auto outcome =
      test::check_every_mutation(test::read_text_file(valid), kCopies, 41, dir, "zoom_lens",
                                 ".json", [](const std::string& path) { load_zoom_lens(path); });
  expect_mostly_refused(outcome, 0.5);
}

}  // namespace
}  // namespace ptz::calibration
