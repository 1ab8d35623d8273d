// Suite `tracker`: background subtraction (MOG2, KNN, CNT, ours; full, 1/2, 1/4 resolution; ours
// with and without ego-motion compensation) + the angular tracker, on the synthetic sequences with
// ground truth (sim/sequence) and on the real street footage (speed only), and the slave locator on
// synthetic slave views. One thread (cv::setNumThreads(1)); timing after >= 100 warm-up frames;
// ms per frame normalised to 1 MP. See docs/tracking.md for every metric's definition.
#include <time.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "bench/bench.hpp"
#include "core/angles.hpp"
#include "core/camera.hpp"
#include "tracking/cpu_time.hpp"
#include "tracking/detector.hpp"
#include "tracking/hungarian.hpp"
#include "tracking/slave_locator.hpp"
#include "tracking/tracker.hpp"

#ifdef PTZ_BENCH_HAVE_SIM
#include "sim/sequence/synthetic_sequence.hpp"
#endif

namespace {

using nlohmann::json;
using namespace ptz;

#ifdef PTZ_BENCH_HAVE_SIM

constexpr int kWarmupFrames = 100;          // steady state: timing and metrics start here
constexpr int kQuickFrames = 150;
constexpr int kSettleFrames = 12;           // a false track confirmed this soon after a move counts
constexpr double kMatchSlackPx = 4.0;       // full-res px added to half the truth box size
constexpr double kPixelsPerMegapixel = 1e6;
constexpr double kSlaveErrorMaxRad = core::deg_to_rad(0.4);
constexpr int kSlaveViewStride = 6;
constexpr const char* kDefaultMethod = "ours";

// CPU time of the calling thread (ms): on a shared machine wall time measures the neighbours.
double thread_cpu_ms() { return 1e-6 * static_cast<double>(tracking::thread_cpu_ns()); }

struct Config {
  tracking::BackgroundMethod method;
  double scale;
  bool ego_motion;
  bool hold = true;  // the tracks' regions held out of learning, as the daemon does (ours only)
  std::string name() const { return tracking::to_string(method); }
  std::string series() const {
    if (method != tracking::BackgroundMethod::kOurs) return name();
    return !ego_motion ? "ours_no_ego" : !hold ? "ours_no_hold" : name();
  }
};

// A frame kept for the run: the image and the truth crops (full masks would cost ~1 MB each).
struct StoredFrame {
  sim::SequenceFrame f;  // image kept, truth_mask dropped
  std::vector<std::pair<cv::Rect, cv::Mat>> truth_crops;
};

tracking::DetectorOptions detector_options(const Config& c) {
  tracking::DetectorOptions o;
  o.method = c.method;
  o.scale = c.scale;
  o.ours.ego_motion = c.ego_motion;
  return o;
}

double match_radius_px(const sim::TruthTarget& t) {
  return 0.5 * std::max(t.box_px.width, t.box_px.height) + kMatchSlackPx;
}

struct Metrics {
  double ms_per_frame = 0.0;
  double frame_ms_p50 = 0.0, frame_ms_p99 = 0.0;  // per frame, unscaled (the sequence's size)
  std::optional<double> f_measure, centroid_err_px, fp_tracks_per_move, frames_to_resume, mota,
      idf1;
  std::optional<int> id_switches;
  // MOTA's losses: ground-truth targets no confirmed track matched, confirmed tracks on no target
  // (summed over frames).
  std::optional<long> misses, false_positives;
};

// Quantile by nearest rank (0 for an empty sample).
double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

json opt(const std::optional<double>& v) { return v ? json(*v) : json(nullptr); }

Metrics run_sequence(const std::vector<StoredFrame>& frames, const core::CameraModel& camera,
                     const std::vector<std::pair<int, int>>& moves, const Config& config,
                     int warmup) {
  tracking::Detector detector(camera, frames.front().f.image.size(), tracking::PixelFormat::kMono8,
                              detector_options(config));
  tracking::Tracker tracker(tracking::TrackerOptions{});
  std::vector<tracking::HoldRegion> hold;
  const double s = detector.working_camera().scale();
  const cv::Size full = frames.front().f.image.size();

  double total_ms = 0.0;
  int timed = 0;
  std::vector<double> frame_ms;
  double tp = 0, pred_px = 0, gt_px = 0;
  double centroid_sum = 0.0;
  int centroid_n = 0;
  // MOT bookkeeping.
  long gt_total = 0, fn = 0, fp = 0;
  int idsw = 0;
  std::map<int, uint64_t> last_match;              // gt id -> track id
  std::map<std::pair<int, uint64_t>, int> co;      // (gt, track) frames within radius
  std::map<int, int> gt_frames;
  std::map<uint64_t, int> track_frames;
  std::map<uint64_t, int> track_confirm_frame;
  std::set<uint64_t> track_ever_true;
  // Detection recall per frame (for frames_to_resume): which gt ids had a matched detection.
  std::vector<std::set<int>> detected(frames.size()), visible(frames.size());

  for (size_t i = 0; i < frames.size(); ++i) {
    const sim::SequenceFrame& sf = frames[i].f;
    tracking::MasterFrame mf{sf.image, tracking::PixelFormat::kMono8, sf.time_ns,
                             sf.world_from_camera};
    const double t0 = thread_cpu_ms();
    const std::vector<tracking::Detection>& dets = detector.process(mf);
    tracking::MasterView view{&camera, sf.world_from_camera};
    const std::vector<tracking::Track>& tracks = tracker.update(sf.time_ns, dets, &view);
    if (config.hold) {
      tracker.hold_regions(&hold);
      detector.hold(hold);
    }
    const double t1 = thread_cpu_ms();
    if (static_cast<int>(i) < warmup) continue;
    total_ms += t1 - t0;
    frame_ms.push_back(t1 - t0);
    ++timed;

    // Pixel F-measure at full resolution (nearest-neighbour upsampling of the working mask).
    const cv::Mat& fg = detector.foreground();
    pred_px += cv::countNonZero(fg) / (s * s);
    for (const auto& [box, crop] : frames[i].truth_crops) {
      for (int y = 0; y < box.height; ++y) {
        const uint8_t* c = crop.ptr<uint8_t>(y);
        const int wy = std::min(fg.rows - 1, static_cast<int>((box.y + y + 0.5) * s));
        const uint8_t* p = fg.ptr<uint8_t>(wy);
        for (int x = 0; x < box.width; ++x) {
          if (!c[x]) continue;
          gt_px += 1;
          const int wx = std::min(fg.cols - 1, static_cast<int>((box.x + x + 0.5) * s));
          if (p[wx]) tp += 1;
        }
      }
    }

    // Detections against truth: nearest detection centroid within the match radius.
    for (const sim::TruthTarget& t : sf.targets) {
      if (!t.visible) continue;
      visible[i].insert(t.id);
      double best = 1e18;
      for (const tracking::Detection& d : dets) {
        best = std::min(best, (d.centroid_px - t.centre_px).norm());
      }
      if (best <= match_radius_px(t)) {
        detected[i].insert(t.id);
        centroid_sum += best;
        ++centroid_n;
      }
    }

    // Confirmed tracks projected into the image.
    std::vector<const tracking::Track*> conf;
    std::vector<Eigen::Vector2d> conf_px;
    for (const tracking::Track& tr : tracks) {
      if (!tr.confirmed()) continue;
      const core::AzEl p = tr.filter.position();
      const auto px = camera.project(sf.world_from_camera.transpose() *
                                     core::direction_from_az_el(p.azimuth_rad, p.elevation_rad));
      if (!px) continue;
      if (px->x() < 0 || px->y() < 0 || px->x() > full.width || px->y() > full.height) continue;
      conf.push_back(&tr);
      conf_px.push_back(*px);
      if (!track_confirm_frame.count(tr.id)) track_confirm_frame[tr.id] = static_cast<int>(i);
      ++track_frames[tr.id];
    }
    std::vector<const sim::TruthTarget*> gts;
    for (const sim::TruthTarget& t : sf.targets) {
      if (t.visible) gts.push_back(&t);
    }
    gt_total += static_cast<long>(gts.size());
    const int ng = static_cast<int>(gts.size()), nc = static_cast<int>(conf.size());
    std::vector<double> cost(static_cast<size_t>(ng) * nc, tracking::kForbiddenCost);
    for (int g = 0; g < ng; ++g) {
      ++gt_frames[gts[g]->id];
      for (int c = 0; c < nc; ++c) {
        const double d = (conf_px[c] - gts[g]->centre_px).norm();
        if (d <= match_radius_px(*gts[g])) {
          ++co[{gts[g]->id, conf[c]->id}];
          track_ever_true.insert(conf[c]->id);
          // CLEAR MOT: keep last frame's correspondence when still valid (cost 0 wins).
          const auto lm = last_match.find(gts[g]->id);
          cost[static_cast<size_t>(g) * nc + c] =
              (lm != last_match.end() && lm->second == conf[c]->id) ? 0.0 : 1.0 + d;
        }
      }
    }
    const tracking::Assignment a = tracking::solve_assignment(cost, ng, nc);
    for (int g = 0; g < ng; ++g) {
      const int c = a.col_of_row[g];
      if (c < 0) {
        ++fn;
        continue;
      }
      const auto lm = last_match.find(gts[g]->id);
      if (lm != last_match.end() && lm->second != conf[c]->id) ++idsw;
      last_match[gts[g]->id] = conf[c]->id;
    }
    for (int c = 0; c < nc; ++c) {
      if (a.row_of_col[c] < 0) ++fp;
    }
  }

  Metrics m;
  m.ms_per_frame = timed > 0 ? total_ms / timed * kPixelsPerMegapixel / full.area() : 0.0;
  m.frame_ms_p50 = quantile(frame_ms, 0.5);
  m.frame_ms_p99 = quantile(frame_ms, 0.99);
  m.f_measure = (pred_px + gt_px) > 0 ? 2.0 * tp / (pred_px + gt_px) : 0.0;
  m.centroid_err_px = centroid_n > 0 ? std::optional<double>(centroid_sum / centroid_n)
                                     : std::nullopt;
  m.id_switches = idsw;
  m.misses = fn;
  m.false_positives = fp;
  m.mota = gt_total > 0 ? 1.0 - static_cast<double>(fn + fp + idsw) / gt_total : 0.0;
  // IDF1: global one-to-one gt <-> track correspondence maximising co-occurring frames.
  {
    std::vector<int> gids;
    std::vector<uint64_t> tids;
    for (const auto& [g, n] : gt_frames) gids.push_back(g);
    for (const auto& [t, n] : track_frames) tids.push_back(t);
    std::vector<double> cost(gids.size() * tids.size(), tracking::kForbiddenCost);
    for (size_t g = 0; g < gids.size(); ++g) {
      for (size_t t = 0; t < tids.size(); ++t) {
        const auto it = co.find({gids[g], tids[t]});
        if (it != co.end()) cost[g * tids.size() + t] = -static_cast<double>(it->second);
      }
    }
    const tracking::Assignment a = tracking::solve_assignment(
        cost, static_cast<int>(gids.size()), static_cast<int>(tids.size()));
    double idtp = 0, n_gt = 0, n_tr = 0;
    for (size_t g = 0; g < gids.size(); ++g) {
      if (a.col_of_row[g] >= 0) idtp += co[{gids[g], tids[a.col_of_row[g]]}];
      n_gt += gt_frames[gids[g]];
    }
    for (const auto& [t, n] : track_frames) n_tr += n;
    m.idf1 = (n_gt + n_tr) > 0 ? 2.0 * idtp / (n_gt + n_tr) : 0.0;
  }
  // Moves: false tracks confirmed during a move or soon after, and frames until detections resume.
  std::vector<std::pair<int, int>> measured_moves;
  for (const auto& mv : moves) {
    if (mv.first >= warmup) measured_moves.push_back(mv);
  }
  if (!measured_moves.empty()) {
    int false_tracks = 0;
    for (const auto& [id, f] : track_confirm_frame) {
      if (track_ever_true.count(id)) continue;
      for (const auto& [s0, e0] : measured_moves) {
        if (f >= s0 && f <= e0 + kSettleFrames) {
          ++false_tracks;
          break;
        }
      }
    }
    m.fp_tracks_per_move = static_cast<double>(false_tracks) / measured_moves.size();
    double worst = 0.0;
    for (const auto& [s0, e0] : measured_moves) {
      // Targets detected on the last still frame before the move, still visible after it.
      const std::set<int>& before = detected[s0 - 1];
      int k = 0;
      for (int f = e0 + 1; f < static_cast<int>(frames.size()); ++f, ++k) {
        bool all = true;
        for (int id : before) {
          if (visible[f].count(id) && !detected[f].count(id)) all = false;
        }
        if (all) break;
      }
      worst = std::max(worst, static_cast<double>(k));
    }
    m.frames_to_resume = worst;
  }
  return m;
}

// The default detector + tracker on one sequence with the stage profile on: per-stage thread CPU
// time (ms per frame, unscaled), split into still frames and frames where the master moved
// (ego-motion maps rebuilt), after the warm-up.
json stage_profile(const std::vector<StoredFrame>& frames, const core::CameraModel& camera,
                   int warmup) {
  tracking::DetectorOptions options;
  options.measure_stage_cpu = true;
  tracking::Detector detector(camera, frames.front().f.image.size(), tracking::PixelFormat::kMono8,
                              options);
  tracking::Tracker tracker(tracking::TrackerOptions{});
  constexpr const char* kStages[] = {"input",   "maps",  "warp",    "model", "labels",
                                     "cleanup", "blobs", "tracker", "total"};
  constexpr size_t kN = std::size(kStages);
  std::vector<std::array<double, kN>> still, moving;
  for (size_t i = 0; i < frames.size(); ++i) {
    const sim::SequenceFrame& sf = frames[i].f;
    const double t0 = thread_cpu_ms();
    const auto& dets = detector.process(
        {sf.image, tracking::PixelFormat::kMono8, sf.time_ns, sf.world_from_camera});
    const double t1 = thread_cpu_ms();
    tracking::MasterView view{&camera, sf.world_from_camera};
    tracker.update(sf.time_ns, dets, &view);
    const double t2 = thread_cpu_ms();
    if (static_cast<int>(i) < warmup) continue;
    const tracking::DetectorStageCpu& st = detector.stage_cpu();
    const auto ms = [](std::int64_t ns) { return 1e-6 * static_cast<double>(ns); };
    const std::array<double, kN> row = {ms(st.input_ns), ms(st.maps_ns),   ms(st.warp_ns),
                                        ms(st.model_ns), ms(st.labels_ns), ms(st.cleanup_ns),
                                        ms(st.blobs_ns), t2 - t1,          t2 - t0};
    (st.maps_rebuilt ? moving : still).push_back(row);
  }
  const auto summarise = [&](const std::vector<std::array<double, kN>>& rows) {
    json j{{"frames", rows.size()}};
    for (size_t k = 0; k < kN; ++k) {
      std::vector<double> v;
      for (const auto& r : rows) v.push_back(r[k]);
      j[std::string(kStages[k]) + "_ms_p50"] = quantile(v, 0.5);
      if (k + 1 == kN) j["total_ms_p99"] = quantile(v, 0.99);
    }
    return j;
  };
  std::vector<std::array<double, kN>> all = still;
  all.insert(all.end(), moving.begin(), moving.end());
  return {{"still", summarise(still)}, {"moving", summarise(moving)}, {"all", summarise(all)}};
}

std::vector<StoredFrame> render_all(const sim::SyntheticSequence& seq, int n) {
  std::vector<StoredFrame> out;
  out.reserve(n);
  for (int i = 0; i < n; ++i) {
    StoredFrame s;
    s.f = seq.frame(i);
    for (const sim::TruthTarget& t : s.f.targets) {
      if (t.area_px > 0) s.truth_crops.emplace_back(t.box_px, s.f.truth_mask(t.box_px).clone());
    }
    s.f.truth_mask.release();
    out.push_back(std::move(s));
  }
  return out;
}

json config_json(const Config& c, const std::string& sequence, const Metrics& m, bool accuracy) {
  json j{{"name", c.name()},
         {"scale", c.scale},
         {"ego_motion", c.ego_motion},
         {"hold", c.hold && c.method == tracking::BackgroundMethod::kOurs},
         {"sequence", sequence},
         {"ms_per_frame", m.ms_per_frame},
         {"frame_ms_p50", m.frame_ms_p50},
         {"frame_ms_p99", m.frame_ms_p99}};
  j["f_measure"] = accuracy ? opt(m.f_measure) : json(nullptr);
  j["centroid_err_px"] = accuracy ? opt(m.centroid_err_px) : json(nullptr);
  j["fp_tracks_per_move"] = accuracy ? opt(m.fp_tracks_per_move) : json(nullptr);
  j["frames_to_resume"] = accuracy ? opt(m.frames_to_resume) : json(nullptr);
  j["id_switches"] = accuracy && m.id_switches ? json(*m.id_switches) : json(nullptr);
  j["mota"] = accuracy ? opt(m.mota) : json(nullptr);
  j["misses"] = accuracy && m.misses ? json(*m.misses) : json(nullptr);
  j["false_positives"] = accuracy && m.false_positives ? json(*m.false_positives) : json(nullptr);
  j["idf1"] = accuracy ? opt(m.idf1) : json(nullptr);
  return j;
}

// Slave locator: templates from the default master detector, slave views with pointing errors.
double slave_locator_rms(const sim::SyntheticSequence& seq, const std::vector<StoredFrame>& frames,
                         int warmup, int* n_out) {
  const core::CameraModel& master = seq.camera();
  tracking::Detector detector(master, frames.front().f.image.size(), tracking::PixelFormat::kMono8,
                              tracking::DetectorOptions{});
  tracking::SlaveLocator locator(tracking::SlaveLocatorOptions{});
  cv::RNG rng(0x51A7E);
  double sum2 = 0.0;
  int n = 0;
  cv::Mat mask_full;
  for (size_t i = 0; i < frames.size(); ++i) {
    const sim::SequenceFrame& sf = frames[i].f;
    const auto& dets = detector.process(
        {sf.image, tracking::PixelFormat::kMono8, sf.time_ns, sf.world_from_camera});
    if (static_cast<int>(i) < warmup || (i - warmup) % kSlaveViewStride != 0) continue;
    cv::resize(detector.blob_mask(), mask_full, sf.image.size(), 0, 0, cv::INTER_NEAREST);
    cv::Mat background;
    detector.background_full(&background);
    for (const sim::TruthTarget& t : sf.targets) {
      if (!t.visible) continue;
      const tracking::Detection* best = nullptr;
      for (const auto& d : dets) {
        if ((d.centroid_px - t.centre_px).norm() <= match_radius_px(t) &&
            (best == nullptr || d.area_px > best->area_px)) {
          best = &d;
        }
      }
      if (best == nullptr) continue;
      const tracking::TargetTemplate tpl = tracking::make_target_template(
          sf.image, mask_full, best->box_px, master.pinhole().fx, background);
      const double ex = rng.uniform(-kSlaveErrorMaxRad, kSlaveErrorMaxRad);
      const double ey = rng.uniform(-kSlaveErrorMaxRad, kSlaveErrorMaxRad);
      const sim::SlaveView v = seq.slave_view(static_cast<int>(i), t.id, ex, ey);
      if (!v.target_visible) continue;
      const tracking::SlaveLocation loc =
          locator.locate(v.image, seq.slave_camera(), tpl, v.boresight_px);
      // A failed location counts with its full error (the boresight's distance to the target).
      const Eigen::Vector2d est = loc.ok() ? loc.pixel : v.boresight_px;
      sum2 += (est - v.target_px).squaredNorm();
      ++n;
    }
  }
  *n_out = n;
  return n > 0 ? std::sqrt(sum2 / n) : 0.0;
}

ptz::bench::SuiteResult run_tracker(const ptz::bench::SuiteArgs& args) {
  cv::setNumThreads(1);
  ptz::bench::SuiteResult result;
  result.speed_axis = "ms per frame at 1 MP";
  result.error_axis = "1 - pixel F-measure";
  json configs = json::array();

  std::vector<Config> cfgs;
  const std::vector<double> scales = args.quick ? std::vector<double>{0.5}
                                                : std::vector<double>{1.0, 0.5, 0.25};
  for (auto m : {tracking::BackgroundMethod::kMog2, tracking::BackgroundMethod::kKnn,
                 tracking::BackgroundMethod::kCnt}) {
    for (double s : scales) cfgs.push_back({m, s, false});
  }
  for (double s : scales) {
    cfgs.push_back({tracking::BackgroundMethod::kOurs, s, true});
    cfgs.push_back({tracking::BackgroundMethod::kOurs, s, false});
  }
  // The daemon's configuration without holding the tracks' regions: what holding costs or saves.
  cfgs.push_back({tracking::BackgroundMethod::kOurs, 0.5, true, false});
  // PTZ_TRACKER_DEFAULT_ONLY=1: only the default configuration (ours, 1/2, ego-motion) on every
  // sequence, for before/after comparisons of the detector's cost.
  if (const char* only = std::getenv("PTZ_TRACKER_DEFAULT_ONLY"); only != nullptr && *only == '1') {
    cfgs = {{tracking::BackgroundMethod::kOurs, 0.5, true}};
  }
  const std::vector<std::string> names =
      args.quick ? std::vector<std::string>{"moving_master"} : sim::standard_sequence_names();

  json slave = {{"rms_offset_err_slave_px", nullptr}};
  for (const std::string& name : names) {
    sim::SequenceSpec spec = sim::standard_sequence(name);
    if (args.quick) spec.frames = kQuickFrames;
    const sim::SyntheticSequence seq(spec);
    const std::vector<StoredFrame> frames = render_all(seq, spec.frames);
    for (const Config& c : cfgs) {
      const Metrics m = run_sequence(frames, seq.camera(), seq.move_intervals(), c, kWarmupFrames);
      configs.push_back(config_json(c, name, m, true));
      result.points.push_back({c.series(), name + "@" + std::to_string(c.scale), m.ms_per_frame,
                               1.0 - m.f_measure.value_or(0.0)});
    }
    if (name == "moving_master") {
      result.json["master_vision_profile"] = stage_profile(frames, seq.camera(), kWarmupFrames);
      result.json["master_vision_profile"]["sequence"] = name;
    }
    if (name == "static_master" || (args.quick && name == "moving_master")) {
      int n = 0;
      const double rms = slave_locator_rms(seq, frames, kWarmupFrames, &n);
      slave = {{"rms_offset_err_slave_px", n > 0 ? json(rms) : json(nullptr)}};
    }
  }

  // Real footage: speed (accuracy figures null: no ground truth).
  const std::filesystem::path video =
      std::filesystem::path(args.data_dir) / "street-video" / "video.avi";
  json street_note = nullptr;
  if (std::filesystem::exists(video)) {
    cv::VideoCapture cap(video.string());
    std::vector<StoredFrame> frames;
    cv::Mat bgr;
    int i = 0;
    constexpr double kStreetFps = 30.0, kStreetHfov = core::deg_to_rad(60.0);
    while (cap.read(bgr) && (!args.quick || i < kQuickFrames)) {
      StoredFrame s;
      cv::cvtColor(bgr, s.f.image, cv::COLOR_BGR2GRAY);
      s.f.index = i;
      s.f.time_ns = static_cast<int64_t>(std::llround(i / kStreetFps * 1e9));
      frames.push_back(std::move(s));
      ++i;
    }
    if (static_cast<int>(frames.size()) > kWarmupFrames) {
      const cv::Size sz = frames.front().f.image.size();
      core::Pinhole p;
      p.fx = p.fy = 0.5 * sz.width / std::tan(0.5 * kStreetHfov);
      p.cx = 0.5 * (sz.width - 1);
      p.cy = 0.5 * (sz.height - 1);
      const core::BrownConradyCamera cam(sz.width, sz.height, p, core::BrownConrady{});
      for (const Config& c : cfgs) {
        const Metrics m = run_sequence(frames, cam, {}, c, kWarmupFrames);
        configs.push_back(config_json(c, "street_video", m, false));
      }
    }
  } else {
    street_note = "skipped: " + video.string() + " not found";
  }

  result.json["suite"] = "tracker";
  result.json["default"] = kDefaultMethod;
  result.json["configs"] = configs;
  result.json["slave_locator"] = slave;
  if (!street_note.is_null()) result.json["street_video"] = street_note;
  return result;
}

#else  // built without the sim module: no sequences to run on

ptz::bench::SuiteResult run_tracker(const ptz::bench::SuiteArgs&) {
  ptz::bench::SuiteResult result;
  result.json = {{"suite", "tracker"}, {"skipped", "built without the sim module"}};
  return result;
}

#endif

}  // namespace

PTZ_BENCH_SUITE("tracker", "master detection + tracking across master moves, slave locator",
                run_tracker);
