#include "calibration/feature_review.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <istream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <ostream>
#include <set>
#include <sstream>

#include "calibration/session_common.hpp"
#include "core/angles.hpp"

namespace ptz::calibration {

namespace {

std::vector<std::string> words_of(const std::string& line) {
  std::istringstream words(line);
  std::vector<std::string> w;
  for (std::string s; words >> s;) w.push_back(s);
  return w;
}

// 1-based candidate number; false if `word` is not one of 1..n.
bool candidate_number(const std::string& word, size_t n, size_t* index) {
  if (word.empty() || word.find_first_not_of("0123456789") != std::string::npos) return false;
  if (word.size() > 6) return false;
  const size_t k = std::stoul(word);
  if (k < 1 || k > n) return false;
  *index = k - 1;
  return true;
}

// "U,V" (sub-pixel kept: a landmark's click is its survey's sighting); else an error.
bool parse_pixel(const std::string& word, Eigen::Vector2d* pixel, std::string* error) {
  double u = 0, v = 0;
  char tail = 0;
  if (std::sscanf(word.c_str(), "%lf,%lf%c", &u, &v, &tail) != 2 || !std::isfinite(u) ||
      !std::isfinite(v)) {
    *error = "'" + word + "': expected a pixel U,V";
    return false;
  }
  *pixel = {u, v};
  return true;
}

bool inside_image(const Eigen::Vector2d& p, const cv::Mat& grey) {
  return p.x() >= 0 && p.y() >= 0 && p.x() <= grey.cols - 1 && p.y() <= grey.rows - 1;
}

// A point click (the slave's view): inside the image.
bool clicked_point(const std::string& word, const cv::Mat& grey, Eigen::Vector2d* pixel,
                   std::string* error) {
  if (!parse_pixel(word, pixel, error)) return false;
  if (inside_image(*pixel, grey)) return true;
  char b[160];
  std::snprintf(b, sizeof b, "'%s': outside the %dx%d image", word.c_str(), grey.cols, grey.rows);
  *error = b;
  return false;
}

// A measurable master pixel: its template inside the image, with enough texture.
bool added_pixel(const std::string& word, const cv::Mat& grey, int rad, double min_texture,
                 Eigen::Vector2d* pixel, std::string* error) {
  Eigen::Vector2d p;
  if (!parse_pixel(word, &p, error)) return false;
  const bool inside = inside_image(p, grey);
  const cv::Rect patch(inside ? static_cast<int>(std::lround(p.x())) - rad : -1,
                       inside ? static_cast<int>(std::lround(p.y())) - rad : -1, 2 * rad + 1,
                       2 * rad + 1);
  if ((patch & cv::Rect(0, 0, grey.cols, grey.rows)) != patch) {
    char b[160];
    std::snprintf(b, sizeof b, "'%s': its %dx%d template leaves the %dx%d image", word.c_str(),
                  patch.width, patch.height, grey.cols, grey.rows);
    *error = b;
    return false;
  }
  cv::Scalar mean, stddev;
  cv::meanStdDev(grey(patch), mean, stddev);
  if (stddev[0] < min_texture) {
    char b[160];
    std::snprintf(b, sizeof b, "'%s': too flat to match (texture %.1f grey levels, %.1f needed)",
                  word.c_str(), stddev[0], min_texture);
    *error = b;
    return false;
  }
  *pixel = p;
  return true;
}

}  // namespace

bool apply_review_line(const std::string& line, const FeatureReviewRequest& request,
                       FeatureReview* review, std::string* error) {
  const std::vector<std::string> w = words_of(line);
  const size_t n = request.candidates.size();
  FeatureReview out;
  if (w.empty() || (w.size() == 1 && w[0] == "ok")) {
    for (const auto& c : request.candidates) out.features.push_back({c, false});
    *review = out;
    return true;
  }
  if (w.size() == 1 && (w[0] == "skip" || w[0] == "quit")) {
    out.skip_node = w[0] == "skip";
    out.stop = w[0] == "quit";
    if (out.stop) out.note = "the operator ended the grid";
    if (out.skip_node) out.dropped = static_cast<int>(n);
    *review = out;
    return true;
  }
  // keep/drop/add lists; the verb before a number or pixel says what it is.
  std::set<size_t> keep, drop;
  std::vector<Eigen::Vector2d> added;
  std::string verb;
  for (const std::string& word : w) {
    if (word == "keep" || word == "drop" || word == "add") {
      verb = word;
      continue;
    }
    if (word == "ok" || word == "skip" || word == "quit") {
      *error = "'" + word + "' stands alone on its line";
      return false;
    }
    if (verb.empty()) {
      *error = "'" + word + "': expected keep, drop, add, skip, quit or an empty line";
      return false;
    }
    if (verb == "add") {
      Eigen::Vector2d p;
      if (!added_pixel(word, request.grey, request.template_radius_px, request.min_texture_stddev,
                       &p, error)) {
        return false;
      }
      added.push_back(p);
      continue;
    }
    size_t k = 0;
    if (!candidate_number(word, n, &k)) {
      *error =
          "'" + verb + " " + word + "': no candidate " + word + " (1.." + std::to_string(n) + ")";
      return false;
    }
    (verb == "keep" ? keep : drop).insert(k);
  }
  if (!keep.empty() && !drop.empty()) {
    *error = "keep and drop on one line: give one of them";
    return false;
  }
  for (size_t k = 0; k < n; ++k) {
    const bool kept = keep.empty() ? drop.count(k) == 0 : keep.count(k) > 0;
    if (kept) {
      out.features.push_back({request.candidates[k], false});
    } else {
      ++out.dropped;
    }
  }
  for (const auto& p : added) out.features.push_back({p, true});
  *review = out;
  return true;
}

bool apply_landmark_line(const std::string& line, const LandmarkPickRequest& request,
                         std::optional<Eigen::Vector2d>* pixel, std::string* error) {
  const std::vector<std::string> w = words_of(line);
  const bool slave = request.view == LandmarkView::kSlave;
  if ((!slave && w.size() == 1 && w[0] == "skip") || (slave && w.empty())) {
    *pixel = std::nullopt;
    return true;
  }
  if (w.size() != 1) {
    *error = "'" + line + "': expected the landmark's pixel U,V or " +
             (slave ? "an empty line" : "skip");
    return false;
  }
  Eigen::Vector2d p;
  // The slave's click is a point, not a template: inside the image is all it needs.
  const bool ok = slave ? clicked_point(w[0], request.grey, &p, error)
                        : added_pixel(w[0], request.grey, request.template_radius_px,
                                      request.min_texture_stddev, &p, error);
  if (ok) *pixel = p;
  return ok;
}

std::optional<Eigen::Vector2d> FeatureReviewer::pick_landmark(const LandmarkPickRequest&) {
  return std::nullopt;
}

cv::Mat draw_candidates(const FeatureReviewRequest& r) {
  cv::Mat shown;
  if (r.grey.channels() == 1) {
    cv::cvtColor(r.grey, shown, cv::COLOR_GRAY2BGR);
  } else {
    shown = r.grey.clone();
  }
  const int rad = r.template_radius_px;
  for (size_t k = 0; k < r.candidates.size(); ++k) {
    const cv::Point c(static_cast<int>(r.candidates[k].x()), static_cast<int>(r.candidates[k].y()));
    cv::rectangle(shown, cv::Rect(c.x - rad, c.y - rad, 2 * rad + 1, 2 * rad + 1),
                  cv::Scalar(0, 0, 255), 1);
    cv::putText(shown, std::to_string(k + 1), cv::Point(c.x + rad + 2, c.y - rad + 10),
                cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 255, 255), 1, cv::LINE_AA);
  }
  return shown;
}

StreamFeatureReviewer::StreamFeatureReviewer(std::istream& in, std::ostream& out,
                                             std::string image_dir)
    : in_(in), out_(out), image_dir_(std::move(image_dir)) {
  ensure_directory(image_dir_);
}

FeatureReview StreamFeatureReviewer::review(const FeatureReviewRequest& r) {
  char name[32];
  std::snprintf(name, sizeof name, "/node_%02d.png", r.node);
  const std::string image = image_dir_ + name;
  cv::imwrite(image, draw_candidates(r));
  char head[200];
  std::snprintf(head, sizeof head, "node %d (master pan %.3f deg, tilt %.3f deg): %zu candidates",
                r.node, core::rad_to_deg(r.master.pan_rad), core::rad_to_deg(r.master.tilt_rad),
                r.candidates.size());
  out_ << head << " in " << image << "\n";
  for (size_t k = 0; k < r.candidates.size(); ++k) {
    out_ << "  " << (k + 1) << " (" << r.candidates[k].x() << ", " << r.candidates[k].y() << ")\n";
  }
  out_ << "  [Enter] measure them | keep N.. | drop N.. | add U,V.. | skip | quit\n";
  FeatureReview review;
  const bool answered = ask("node " + std::to_string(r.node), "nothing applied, try again",
                            [&](const std::string& line, std::string* error) {
                              return apply_review_line(line, r, &review, error);
                            });
  if (answered) return review;
  FeatureReview stop;
  stop.stop = true;
  stop.note = "operator input ended";
  return stop;
}

std::optional<Eigen::Vector2d> StreamFeatureReviewer::pick_landmark(const LandmarkPickRequest& r) {
  const bool slave = r.view == LandmarkView::kSlave;
  const char* camera = slave ? "slave" : "master";
  char name[48];
  std::snprintf(name, sizeof name, "/landmark_%02d_%s.png", r.index, camera);
  const std::string image = image_dir_ + name;
  cv::imwrite(image, r.grey);
  char head[240];
  std::snprintf(head, sizeof head,
                "landmark %d (E %.3f, N %.3f, U %.3f m) in the %s image at pan %.3f deg, tilt %.3f "
                "deg",
                r.index, r.enu_m.x(), r.enu_m.y(), r.enu_m.z(), camera,
                core::rad_to_deg(r.joints.pan_rad), core::rad_to_deg(r.joints.tilt_rad));
  out_ << head << ": " << image << "\n  its pixel U,V | "
       << (slave ? "[Enter] it is at the image centre" : "skip") << "\n";
  std::optional<Eigen::Vector2d> pixel;
  ask("landmark " + std::to_string(r.index), "try again",
      [&](const std::string& line, std::string* error) {
        return apply_landmark_line(line, r, &pixel, error);
      });
  return pixel;  // end of input: nullopt
}

bool StreamFeatureReviewer::ask(
    const std::string& who, const std::string& again,
    const std::function<bool(const std::string& line, std::string* error)>& accept) {
  for (;;) {
    out_ << who << "> " << std::flush;
    std::string line;
    if (!std::getline(in_, line)) {
      out_ << "\n";
      return false;
    }
    std::string error;
    if (accept(line, &error)) return true;
    out_ << who << ": " << error << "; " << again << "\n";
  }
}

}  // namespace ptz::calibration
