// Shared pieces of the offline calibration sessions (ptztrack-calib): the error type every session
// throws for bad input, output-folder handling and atomic file writes. See docs/calibration.md.
#pragma once

#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>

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
// "2026-12-13T03:40:00Z"
std::string utc_now_iso8601();

}  // namespace ptz::calibration
