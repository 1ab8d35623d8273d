// Shared pieces of the offline calibration sessions (ptztrack-calib): the error type every session
// throws for bad input, output-folder handling and atomic file writes. See docs/calibration.md.
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>

#include "calibration/correspondence.hpp"
#include "calibration/plot.hpp"
#include "core/pointing_map.hpp"

namespace ptz::calibration {

// Bad input or a failed measurement, with a message that names what and where
// ("intrinsics: /data/views: 2 views with a board, at least 3 needed"). ptztrack-calib prints it
// and exits with status 2. Sessions throw it before touching any output file they would replace.
class SessionError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Creates `dir` (and parents); throws SessionError naming it when that fails.
void ensure_directory(const std::string& dir);
// Writes `text` to `path` atomically: `<path>.tmp.<pid>`, fsync, rename. Throws SessionError.
void write_file_atomic(const std::string& path, const std::string& text);
void write_json_atomic(const std::string& path, const nlohmann::json& doc);
// Reads and parses a JSON file; throws SessionError naming the path.
nlohmann::json read_json_file(const std::string& path);
// {"pan_rad": .., "tilt_rad": ..}: joint angles as every calibration document writes them.
nlohmann::json joints_json(const core::JointAngles& j);
// {"master", "master_pixel", "slave", "slave_offset_px", "zoom"}: a correspondence as pairs.json
// and the calibration file's reference pairs hold it (JsonReader::correspondence reads it back).
nlohmann::json correspondence_json(const Correspondence& c);
// "2026-12-13T03:40:00Z"
std::string utc_now_iso8601();

// ---- pieces the pairs, fit and check sessions share ------------------------------------------

// A plot over the master image: axes in master pixels (fixed to the image, y down).
Plot master_image_plot(const std::string& title, const std::string& note, int master_width,
                       int master_height);

// Closest approach of a master ray (encoder angles + pixel, through the rig's master camera) and
// the slave camera's boresight at `slave_centred` (encoder angles that centre the point): the
// distances along both rays (m). ok is false when the master pixel has no ray or the rays are
// parallel; a negative distance means the rays meet behind that camera.
struct RayPairRange {
  bool ok = false;
  double master_m = 0.0, slave_m = 0.0;
};
RayPairRange ray_pair_range(const core::RigModel& rig, const core::JointAngles& master,
                            const Eigen::Vector2d& master_pixel,
                            const core::JointAngles& slave_centred);

// Pointing error of `pointed` against `wanted` (slave encoder angles) as a slave-image vector
// (px at focal length `slave_focal_px`): x along pan (right), y along tilt (tilt up = y up, i.e.
// negative image rows), for residual arrows over an image.
Eigen::Vector2d pointing_error_px(const core::JointAngles& pointed, const core::JointAngles& wanted,
                                  double slave_focal_px);

}  // namespace ptz::calibration
