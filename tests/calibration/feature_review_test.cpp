// Manual mode of `pairs`: the operator's line grammar (keep, drop, add, skip, quit), refusals that
// name the word and apply nothing, and the terminal reviewer's prompt, re-prompt and end of input.
#include "calibration/feature_review.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "tests/calibration/temp_dir.hpp"

namespace ptz::calibration {
namespace {

namespace fs = std::filesystem;

// Textured 320x240 image whose right quarter is flat grey, three candidates on the texture.
FeatureReviewRequest request() {
  FeatureReviewRequest r;
  r.node = 7;
  r.master = {0.1, -0.05};
  cv::Mat noise(240, 320, CV_8U);
  cv::RNG rng(3);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 255);
  cv::GaussianBlur(noise, r.grey, cv::Size(5, 5), 1.5);
  r.grey(cv::Rect(240, 0, 80, 240)).setTo(128);
  r.candidates = {{60, 60}, {150, 80}, {100, 180}};
  r.template_radius_px = 16;
  r.min_texture_stddev = 6.0;
  return r;
}

std::vector<Eigen::Vector2d> pixels(const FeatureReview& rv) {
  std::vector<Eigen::Vector2d> out;
  for (const auto& f : rv.features) out.push_back(f.pixel);
  return out;
}

TEST(FeatureReview, AnEmptyLineOrOkMeasuresTheCandidatesAsTheyAre) {
  const auto r = request();
  for (const std::string line : {"", "  ", "ok"}) {
    FeatureReview rv;
    std::string error;
    ASSERT_TRUE(apply_review_line(line, r, &rv, &error)) << line << ": " << error;
    EXPECT_EQ(pixels(rv), r.candidates) << line;
    EXPECT_EQ(rv.dropped, 0);
    EXPECT_FALSE(rv.stop || rv.skip_node);
    for (const auto& f : rv.features) EXPECT_FALSE(f.operator_added);
  }
}

TEST(FeatureReview, KeepDropAndAddChangeTheListByTheDrawnNumbers) {
  const auto r = request();
  FeatureReview rv;
  std::string error;
  ASSERT_TRUE(apply_review_line("drop 2", r, &rv, &error)) << error;
  EXPECT_EQ(pixels(rv), (std::vector<Eigen::Vector2d>{{60, 60}, {100, 180}}));
  EXPECT_EQ(rv.dropped, 1);

  ASSERT_TRUE(apply_review_line("keep 3", r, &rv, &error)) << error;
  EXPECT_EQ(pixels(rv), (std::vector<Eigen::Vector2d>{{100, 180}}));
  EXPECT_EQ(rv.dropped, 2);

  ASSERT_TRUE(apply_review_line("drop 1 3 add 200.4,120 add 40,200", r, &rv, &error)) << error;
  ASSERT_EQ(rv.features.size(), 3u);
  EXPECT_EQ(rv.features[0].pixel, Eigen::Vector2d(150, 80));
  EXPECT_FALSE(rv.features[0].operator_added);
  EXPECT_EQ(rv.features[1].pixel, Eigen::Vector2d(200.4, 120));
  EXPECT_TRUE(rv.features[1].operator_added);
  EXPECT_EQ(rv.features[2].pixel, Eigen::Vector2d(40, 200));
  EXPECT_TRUE(rv.features[2].operator_added);
  EXPECT_EQ(rv.dropped, 2);
}

TEST(FeatureReview, SkipAndQuitStandAlone) {
  const auto r = request();
  FeatureReview rv;
  std::string error;
  ASSERT_TRUE(apply_review_line("skip", r, &rv, &error));
  EXPECT_TRUE(rv.skip_node);
  EXPECT_FALSE(rv.stop);
  EXPECT_TRUE(rv.features.empty());
  ASSERT_TRUE(apply_review_line(" quit ", r, &rv, &error));
  EXPECT_TRUE(rv.stop);
  EXPECT_FALSE(rv.skip_node);
  EXPECT_FALSE(apply_review_line("drop 1 quit", r, &rv, &error));
  EXPECT_EQ(error, "'quit' stands alone on its line");
}

TEST(FeatureReview, ARefusedLineNamesTheWordAndAppliesNothing) {
  const auto r = request();
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"frob", "'frob': expected keep, drop, add, skip, quit or an empty line"},
      {"drop 4", "'drop 4': no candidate 4 (1..3)"},
      {"drop 0", "'drop 0': no candidate 0 (1..3)"},
      {"keep -1", "'keep -1': no candidate -1 (1..3)"},
      {"drop 99999999999", "'drop 99999999999': no candidate 99999999999 (1..3)"},
      {"keep 1 drop 2", "keep and drop on one line: give one of them"},
      {"add 12", "'12': expected a pixel U,V"},
      {"add 1,2,3", "'1,2,3': expected a pixel U,V"},
      {"add nan,5", "'nan,5': expected a pixel U,V"},
      {"add 5,100", "'5,100': its 33x33 template leaves the 320x240 image"},
      {"add 100,230", "'100,230': its 33x33 template leaves the 320x240 image"},
      {"add 280,120", "'280,120': too flat to match (texture 0.0 grey levels, 6.0 needed)"},
  };
  for (const auto& [line, message] : cases) {
    FeatureReview rv;
    rv.dropped = -5;  // sentinel: a refused line leaves the review as it was
    std::string error;
    EXPECT_FALSE(apply_review_line(line, r, &rv, &error)) << line;
    EXPECT_EQ(error, message) << line;
    EXPECT_EQ(rv.dropped, -5) << line;
    EXPECT_TRUE(rv.features.empty()) << line;
  }
}

TEST(FeatureReview, TheTerminalAsksAgainAfterARefusalAndDrawsTheCandidates) {
  const std::string dir = fresh_temp_dir("ptz_review_", "terminal");
  std::istringstream in("drop 9\nadd 5,5\ndrop 1\n");
  std::ostringstream out;
  StreamFeatureReviewer reviewer(in, out, dir + "/review");
  const FeatureReview rv = reviewer.review(request());
  EXPECT_EQ(pixels(rv), (std::vector<Eigen::Vector2d>{{150, 80}, {100, 180}}));
  const std::string text = out.str();
  EXPECT_NE(text.find("node 7 (master pan 5.730 deg, tilt -2.865 deg): 3 candidates in " + dir +
                      "/review/node_07.png"),
            std::string::npos)
      << text;
  EXPECT_NE(text.find("  2 (150, 80)\n"), std::string::npos) << text;
  EXPECT_NE(text.find("node 7: 'drop 9': no candidate 9 (1..3); nothing applied, try again"),
            std::string::npos)
      << text;
  EXPECT_NE(text.find("node 7: '5,5': its 33x33 template leaves the 320x240 image"),
            std::string::npos)
      << text;
  const cv::Mat drawn = cv::imread(dir + "/review/node_07.png");
  ASSERT_FALSE(drawn.empty());
  EXPECT_EQ(drawn.cols, 320);
  EXPECT_EQ(drawn.rows, 240);
  EXPECT_EQ(drawn.channels(), 3);
  // The candidate's box is drawn in red over the grey image.
  const cv::Vec3b box = drawn.at<cv::Vec3b>(60 - 16, 60);
  EXPECT_GT(box[2], 200);
  EXPECT_LT(box[1], 60);
}

TEST(FeatureReview, ALandmarkIsClickedInTheMasterThenPlacedInTheSlave) {
  LandmarkPickRequest master;
  master.index = 2;
  master.grey = request().grey;
  std::optional<Eigen::Vector2d> pixel;
  std::string error;
  ASSERT_TRUE(apply_landmark_line("100.25,120.5", master, &pixel, &error)) << error;
  EXPECT_EQ(*pixel, Eigen::Vector2d(100.25, 120.5));  // sub-pixel: the survey's sighting
  ASSERT_TRUE(apply_landmark_line("skip", master, &pixel, &error));
  EXPECT_FALSE(pixel.has_value());
  EXPECT_FALSE(apply_landmark_line("", master, &pixel, &error));
  EXPECT_EQ(error, "'': expected the landmark's pixel U,V or skip");
  EXPECT_FALSE(apply_landmark_line("280,120", master, &pixel, &error));  // the flat quarter
  EXPECT_EQ(error, "'280,120': too flat to match (texture 0.0 grey levels, 6.0 needed)");
  // In the slave's image the click is a point: flat or near the border is fine, outside is not.
  LandmarkPickRequest slave = master;
  slave.view = LandmarkView::kSlave;
  ASSERT_TRUE(apply_landmark_line("280,2", slave, &pixel, &error)) << error;
  EXPECT_EQ(*pixel, Eigen::Vector2d(280, 2));
  ASSERT_TRUE(apply_landmark_line("", slave, &pixel, &error));
  EXPECT_FALSE(pixel.has_value());  // the centring stands
  EXPECT_FALSE(apply_landmark_line("320,10", slave, &pixel, &error));
  EXPECT_EQ(error, "'320,10': outside the 320x240 image");
  EXPECT_FALSE(apply_landmark_line("skip", slave, &pixel, &error));
  EXPECT_EQ(error, "'skip': expected a pixel U,V");
  EXPECT_FALSE(apply_landmark_line("1,2 3,4", slave, &pixel, &error));
  EXPECT_EQ(error, "'1,2 3,4': expected the landmark's pixel U,V or an empty line");

  const std::string dir = fresh_temp_dir("ptz_review_", "landmark");
  std::istringstream in("1e9,5\n150.5,80\n");
  std::ostringstream out;
  StreamFeatureReviewer reviewer(in, out, dir);
  const auto picked = reviewer.pick_landmark(master);
  ASSERT_TRUE(picked.has_value());
  EXPECT_EQ(*picked, Eigen::Vector2d(150.5, 80));
  EXPECT_NE(out.str().find("landmark 2: '1e9,5': its 33x33 template leaves the 320x240 image; "
                           "try again"),
            std::string::npos)
      << out.str();
  EXPECT_TRUE(fs::exists(dir + "/landmark_02_master.png"));
}

TEST(FeatureReview, EndOfOperatorInputEndsTheGrid) {
  const std::string dir = fresh_temp_dir("ptz_review_", "eof");
  std::istringstream in("frob\n");
  std::ostringstream out;
  StreamFeatureReviewer reviewer(in, out, dir);
  const FeatureReview rv = reviewer.review(request());
  EXPECT_TRUE(rv.stop);
  EXPECT_TRUE(rv.features.empty());
  EXPECT_EQ(rv.note, "operator input ended");
}

}  // namespace
}  // namespace ptz::calibration
