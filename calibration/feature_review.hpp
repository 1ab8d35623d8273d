// Manual mode of `ptztrack-calib pairs`: before the slave measures a node's features, an operator
// confirms them, drops some, adds pixels of their own, skips the node or ends the grid; and says
// where a surveyed landmark is in the master image.
// docs/calibration.md, "Manual mode".
//
// The session asks a FeatureReviewer once per node; StreamFeatureReviewer is the terminal one
// (`pairs --manual`): it draws the numbered candidates into DIR/node_NN.png, prints them and reads
// one line per node. A line that does not parse is refused whole with a message naming the word,
// and the operator is asked again: nothing of it is applied.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <iosfwd>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/gimbal.hpp"

namespace ptz::calibration {

struct FeatureReviewRequest {
  int node = 0;
  core::JointAngles master;  // measured encoder angles of the node
  cv::Mat grey;              // the master image the candidates were picked in
  std::vector<Eigen::Vector2d> candidates;
  // What an added pixel must satisfy to be measurable: its template (2r+1 square) inside the
  // image, with at least this much texture (grey-level standard deviation).
  int template_radius_px = 16;
  double min_texture_stddev = 6.0;
};

struct ReviewedFeature {
  Eigen::Vector2d pixel;
  bool operator_added = false;  // picked by the operator, not by the detector
};

struct FeatureReview {
  std::vector<ReviewedFeature> features;  // to measure, in this order
  int dropped = 0;                        // candidates the operator rejected (skip: all)
  bool skip_node = false;                 // the operator skipped this node (no features)
  bool stop = false;                      // end the grid here (this node is not measured)
  std::string note;                       // what ended the grid, for the warnings
};

// A surveyed landmark in view (PairsOptions::landmarks): the operator says where it is. In the
// master's image when no pixel was given (nullopt: not sighted); then in the slave's, after the
// slave has centred the master's patch around that pixel (nullopt: the centring stands). The
// slave's zoomed image places the mark ~20x finer than the master's click.
enum class LandmarkView { kMaster, kSlave };
struct LandmarkPickRequest {
  int index = 0;  // 1-based, as given
  LandmarkView view = LandmarkView::kMaster;
  Eigen::Vector3d enu_m = Eigen::Vector3d::Zero();  // its survey
  core::JointAngles joints;                         // measured encoder angles of the image
  cv::Mat grey;
  int template_radius_px = 16;  // master view: as FeatureReviewRequest
  double min_texture_stddev = 6.0;
};

class FeatureReviewer {
 public:
  virtual ~FeatureReviewer() = default;
  virtual FeatureReview review(const FeatureReviewRequest& request) = 0;
  // The landmark's pixel in the request's view, or nullopt (see LandmarkPickRequest). Default:
  // nullopt.
  virtual std::optional<Eigen::Vector2d> pick_landmark(const LandmarkPickRequest& request);
};

// One operator line applied to a node's candidates (1-based numbers as drawn):
//   (empty) | ok          measure the candidates as they are
//   keep N [N ...]        only these
//   drop N [N ...]        all but these
//   add U,V [U,V ...]     measure these pixels too (repeatable: "drop 3 add 410,233")
//   skip                  no features at this node
//   quit                  end the grid before this node
// Returns false with `error` naming the word that was refused; `review` is then untouched.
bool apply_review_line(const std::string& line, const FeatureReviewRequest& request,
                       FeatureReview* review, std::string* error);

// One operator line for a landmark: "U,V" (master view: measurable as an added feature; slave
// view: inside the image), or nullopt by "skip" (master view) or an empty line (slave view: the
// centring stands). Returns false with `error` naming the word that was refused.
bool apply_landmark_line(const std::string& line, const LandmarkPickRequest& request,
                         std::optional<Eigen::Vector2d>* pixel, std::string* error);

// The candidates drawn with their numbers (BGR), for the operator to look at.
cv::Mat draw_candidates(const FeatureReviewRequest& request);

class StreamFeatureReviewer final : public FeatureReviewer {
 public:
  // Writes node images into image_dir (created), prompts on `out`, reads lines from `in`.
  // End of input ends the grid (the pairs measured so far are kept).
  StreamFeatureReviewer(std::istream& in, std::ostream& out, std::string image_dir);
  FeatureReview review(const FeatureReviewRequest& request) override;
  std::optional<Eigen::Vector2d> pick_landmark(const LandmarkPickRequest& request) override;

 private:
  // Prompts `who> ` and reads lines until `accept` takes one (true) or input ends (false); a
  // refused line is answered with `who: error; again`.
  bool ask(const std::string& who, const std::string& again,
           const std::function<bool(const std::string& line, std::string* error)>& accept);
  std::istream& in_;
  std::ostream& out_;
  std::string image_dir_;
};

}  // namespace ptz::calibration
