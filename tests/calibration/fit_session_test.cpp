// The fit session on the synthetic rig's correspondences (one plane), and its bad-input paths: too
// few and collinear correspondences end with a clear SessionError and leave an existing
// calibration file byte-for-byte intact.
#include "calibration/fit_session.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <random>
#include <sstream>

#include "calibration/intrinsics_session.hpp"
#include "calibration/pairs_session.hpp"
#include "calibration/pointing_file.hpp"
#include "calibration/session_common.hpp"
#include "calibration/synthetic_rig.hpp"
#include "tests/calibration/temp_dir.hpp"

namespace ptz::calibration {
namespace {

namespace fs = std::filesystem;

std::string temp_dir(const std::string& name) { return fresh_temp_dir("ptz_fit_test_", name); }

std::string slurp(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

struct Data {
  RigNominal nominal;
  core::LutGrid grid;
  std::vector<PairRecord> pairs;
};

Data synthetic() {
  SyntheticRig rig;
  Data d;
  d.grid = rig.grid(5.0);
  std::mt19937_64 rng(7);
  for (const auto& c : rig.record(d.grid, rng)) {
    PairRecord r;
    r.c = c;
    d.pairs.push_back(r);
  }
  const auto& o = rig.options();
  d.nominal.rig_name = "synthetic test rig";
  d.nominal.master_width = o.master_width;
  d.nominal.master_height = o.master_height;
  d.nominal.master_pinhole = {rig.master_focal_px(), rig.master_focal_px(),
                              0.5 * (o.master_width - 1), 0.5 * (o.master_height - 1), 0};
  d.nominal.slave_width = o.slave_width;
  d.nominal.slave_height = o.slave_height;
  d.nominal.slave_pinhole = {rig.slave_focal_px(), rig.slave_focal_px(), 0.5 * (o.slave_width - 1),
                             0.5 * (o.slave_height - 1), 0};
  d.nominal.slave_base_m = {o.baseline_m, 0, 0};
  return d;
}

std::string write_pairs(const Data& d, const std::string& dir) {
  const std::string path = dir + "/pairs.json";
  write_json_atomic(path, pairs_to_json(d.pairs, d.nominal, d.grid));
  return path;
}

TEST(FitSession, FitsSelectsAndWritesAVersionedCalibrationNamingTheRig) {
  const Data d = synthetic();
  const std::string dir = temp_dir("ok");
  FitSessionOptions o;
  o.pairs_file = write_pairs(d, dir);
  o.out_dir = dir + "/out";
  o.scene = "plane";  // a wall at 150 m (auto-detection from a plane-free fit is not reliable here)
  const FitSessionResult r = run_fit_session(o);
  EXPECT_FALSE(r.scene_has_depth);
  const LoadedPointing loaded = load_pointing_calibration(o.out_dir + "/calibration.json");
  ASSERT_TRUE(loaded.map);
  const nlohmann::json doc = read_json_file(o.out_dir + "/calibration.json");
  EXPECT_EQ(doc["format"], "ptztrack-pointing-calibration");
  EXPECT_EQ(doc["version"], 1);
  EXPECT_EQ(doc["rig"]["name"], "synthetic test rig");
  EXPECT_TRUE(r.report["selection"]["recommended_within_budget"].get<bool>());
  for (const char* f :
       {"report.json", "residuals.png", "error_vs_pan_tilt.png", "error_vs_range.png"}) {
    EXPECT_TRUE(fs::is_regular_file(o.out_dir + "/" + f)) << f;
  }
}

// An intrinsics.yaml as the intrinsics session writes it, of the synthetic rig's true master lens,
// with `std` as its std_deviations_intrinsics (none when empty).
std::string write_master_intrinsics(const std::string& path, const std::vector<double>& std) {
  const SyntheticRig rig;
  const core::Pinhole& k = rig.master_camera().pinhole();
  const core::BrownConrady& d = rig.master_camera().distortion();
  write_intrinsics_yaml(path, (cv::Mat_<double>(3, 3) << k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1),
                        (cv::Mat_<double>(1, 5) << d.k1, d.k2, d.p1, d.p2, d.k3),
                        rig.options().master_width, rig.options().master_height,
                        std.empty() ? cv::Mat() : cv::Mat(std, true).reshape(1, 1));
  return path;
}

TEST(FitSession, TheChessboardSessionsSigmasBecomeTheIntrinsicsPrior) {
  const Data d = synthetic();
  const std::string dir = temp_dir("intrinsics_prior");
  FitSessionOptions o;
  o.pairs_file = write_pairs(d, dir);
  o.scene = "plane";
  o.folds = 2;
  o.master_intrinsics = write_master_intrinsics(
      dir + "/intrinsics.yaml", {0.5, 0.6, 0.02, 0.03, 1e-4, 2e-4, 1e-5, 1e-5, 0.0});
  o.out_dir = dir + "/with_sigma";
  const FitSessionResult r = run_fit_session(o);
  const auto& prior = r.report["master_intrinsics_prior"];
  EXPECT_EQ(prior["sigma_from"], "the file's std_deviations_intrinsics");
  EXPECT_DOUBLE_EQ(prior["focal_sigma_px"].get<double>(), 0.6);
  EXPECT_DOUBLE_EQ(prior["principal_point_sigma_px"].get<double>(), 0.03);
  EXPECT_DOUBLE_EQ(prior["distortion_sigma"].get<double>(), 2e-4);
  // The posterior cannot be less certain than the prior (before the variance-factor scaling,
  // which is at most a few here).
  const auto& sigma = r.report["rig_model_sigma"];
  ASSERT_FALSE(sigma.contains("error")) << sigma.dump();
  const double vf = std::max(1.0, sigma["variance_factor"].get<double>());
  EXPECT_LE(sigma["master_camera"]["cy"].get<double>(), 0.03 * std::sqrt(vf) * 1.0001);
  const core::Pinhole truth = SyntheticRig().master_camera().pinhole();
  EXPECT_NEAR(r.report["rig_model"]["master_camera"]["cy"].get<double>(), truth.cy, 0.1);

  // Without sigmas in the file: the defaults, and a principal point far less certain.
  o.master_intrinsics = write_master_intrinsics(dir + "/plain.yaml", {});
  o.out_dir = dir + "/defaults";
  const FitSessionResult plain = run_fit_session(o);
  EXPECT_EQ(plain.report["master_intrinsics_prior"]["sigma_from"],
            "defaults (the file has no std_deviations_intrinsics)");
  EXPECT_DOUBLE_EQ(
      plain.report["master_intrinsics_prior"]["principal_point_sigma_px"].get<double>(), 1.0);
  EXPECT_GT(plain.report["rig_model_sigma"]["master_camera"]["cy"].get<double>(),
            3.0 * sigma["master_camera"]["cy"].get<double>());
}

TEST(FitSession, ABadSigmaInTheIntrinsicsFileIsNamedAndNothingIsWritten) {
  const Data d = synthetic();
  const std::string dir = temp_dir("bad_intrinsics_sigma");
  FitSessionOptions o;
  o.pairs_file = write_pairs(d, dir);
  o.master_intrinsics =
      write_master_intrinsics(dir + "/intrinsics.yaml", {0.5, 0.5, -0.1, 0.1, 0, 0, 0, 0, 0});
  o.out_dir = dir + "/out";
  o.calibration_file = dir + "/calibration.json";
  try {
    run_fit_session(o);
    FAIL() << "expected SessionError";
  } catch (const SessionError& e) {
    EXPECT_EQ(
        std::string(e.what()),
        o.master_intrinsics + ": std_deviations_intrinsics[2]: not a finite value in [0, 1e7]");
  }
  EXPECT_FALSE(fs::exists(o.calibration_file));
}

TEST(FitSession, TooFewCorrespondencesLeaveTheCalibrationFileIntact) {
  Data d = synthetic();
  d.pairs.resize(8);
  const std::string dir = temp_dir("few");
  const std::string cal = dir + "/calibration.json";
  { std::ofstream(cal) << "{\"format\": \"ptztrack-pointing-calibration\", \"previous\": true}\n"; }
  const std::string before = slurp(cal);
  FitSessionOptions o;
  o.pairs_file = write_pairs(d, dir);
  o.out_dir = dir;
  o.calibration_file = cal;
  try {
    run_fit_session(o);
    FAIL() << "expected SessionError";
  } catch (const SessionError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("8 correspondences, at least 12 needed"), std::string::npos) << m;
    EXPECT_NE(m.find(o.pairs_file), std::string::npos) << m;
  }
  EXPECT_EQ(slurp(cal), before);
}

TEST(FitSession, CollinearCorrespondencesAreRejected) {
  Data d = synthetic();
  for (auto& p : d.pairs) p.c.master_pixel.y() = 384.0;  // every point on one image row
  const std::string dir = temp_dir("collinear");
  const std::string cal = dir + "/calibration.json";
  { std::ofstream(cal) << "previous\n"; }
  FitSessionOptions o;
  o.pairs_file = write_pairs(d, dir);
  o.out_dir = dir;
  o.calibration_file = cal;
  try {
    run_fit_session(o);
    FAIL() << "expected SessionError";
  } catch (const SessionError& e) {
    EXPECT_NE(std::string(e.what()).find("collinear"), std::string::npos) << e.what();
  }
  EXPECT_EQ(slurp(cal), "previous\n");
}

TEST(FitSession, BadPairsFilesNameTheKey) {
  const std::string dir = temp_dir("bad");
  FitSessionOptions o;
  o.out_dir = dir;
  o.pairs_file = dir + "/missing.json";
  EXPECT_THROW(run_fit_session(o), SessionError);
  { std::ofstream(dir + "/wrong.json") << "{\"format\": \"something else\"}"; }
  o.pairs_file = dir + "/wrong.json";
  try {
    run_fit_session(o);
    FAIL();
  } catch (const SessionError& e) {
    EXPECT_NE(std::string(e.what()).find("format"), std::string::npos) << e.what();
  }
}

// Each damaged entry is refused with the file and its key path named.
TEST(FitSession, DamagedPairsEntriesNameTheirKeyPath) {
  const std::string dir = temp_dir("damaged");
  const Data d = synthetic();
  const nlohmann::json good = pairs_to_json(d.pairs, d.nominal, d.grid);
  ASSERT_GT(good.at("pairs").size(), 3u);
  EXPECT_EQ(read_pairs_file(write_pairs(d, dir)).pairs.size(), d.pairs.size());
  auto refused = [&](const std::function<void(nlohmann::json&)>& damage) {
    nlohmann::json doc = good;
    doc["landmarks"] = nlohmann::json::array({{{"enu_m", {100.0, 200.0, 3.0}},
                                               {"master", {{"pan_rad", 0.1}, {"tilt_rad", 0.0}}},
                                               {"master_pixel", {500.0, 400.0}}}});
    damage(doc);
    const std::string path = dir + "/pairs_damaged.json";
    write_json_atomic(path, doc);
    try {
      read_pairs_file(path);
    } catch (const SessionError& e) {
      return std::string(e.what());
    }
    return std::string("(accepted)");
  };
  const std::string path = dir + "/pairs_damaged.json";
  EXPECT_EQ(refused([](nlohmann::json&) {}), "(accepted)");
  EXPECT_EQ(refused([](nlohmann::json& j) { j["pairs"][3]["master"]["tilt_rad"] = "x"; }),
            path + ": pairs[3].master.tilt_rad: not a number");
  EXPECT_EQ(refused([](nlohmann::json& j) { j["pairs"][2].erase("slave"); }),
            path + ": pairs[2].slave: missing");
  EXPECT_EQ(refused([](nlohmann::json& j) { j["pairs"][0]["master_pixel"] = {1.0}; }),
            path + ": pairs[0].master_pixel: not an array of 2 numbers");
  EXPECT_EQ(refused([](nlohmann::json& j) { j["pairs"][1]["warp"] = "affine"; }),
            path + ": pairs[1].warp: 'affine' is not rotation or ground_plane");
  EXPECT_EQ(refused([](nlohmann::json& j) {
              j["landmarks"][0]["enu_m"] = {1.0, 2.0};
            }),
            path + ": landmarks[0].enu_m: not an array of 3 numbers");
  EXPECT_EQ(refused([](nlohmann::json& j) { j["landmarks"] = 7; }),
            path + ": landmarks: not an array");
  EXPECT_EQ(refused([](nlohmann::json& j) { j["rig"]["master_camera"]["pinhole"].erase("fx"); }),
            path + ": rig.master_camera.pinhole.fx: missing");
  EXPECT_EQ(refused([](nlohmann::json& j) { j["grid"]["pan_count"] = 1.5; }),
            path + ": grid.pan_count: not an integer");
  EXPECT_EQ(refused([](nlohmann::json& j) { j["pairs"] = nlohmann::json::object(); }),
            path + ": pairs: not an array");
}

}  // namespace
}  // namespace ptz::calibration
