// The ptztrack client protocol (docs/protocol.md): line-delimited JSON over TCP, after gpsd.
// On connect the daemon sends a VERSION object; every object has a "class" field. Requests are one
// JSON object per line, at most kMaxRequestBytes including the newline. Requests that move the rig
// carry a "token" matching the daemon's command token. This file is the pure part: parsing and
// validating requests, building replies. It never throws on client input.
#pragma once

#include <nlohmann/json.hpp>

#include <optional>
#include <string>
#include <variant>
#include <vector>

namespace ptz::daemon {

inline constexpr int kProtocolMajor = 1;
inline constexpr int kProtocolMinor = 2;  // 1.1: TRACK mono_ns; 1.2: RECORD
inline constexpr size_t kMaxRequestBytes = 4096;

struct WatchRequest { bool enable = true; };
struct PollRequest {};
struct SelectRequest { int track_id = -1; };         // -1: back to the automatic rule
struct SlewRequest { double pan_rad = 0.0, tilt_rad = 0.0; };  // slave joint angles
struct ParkRequest {};
struct TrackingRequest { bool enable = true; };      // start/stop tracking
// Start recording into NAME under the daemon's recordings folder, or stop the recording.
struct RecordRequest {
  bool enable = true;
  std::string name;  // [A-Za-z0-9._-], 1..64 characters, not starting with '.'; start only
};

using Request = std::variant<WatchRequest, PollRequest, SelectRequest, SlewRequest, ParkRequest,
                             TrackingRequest, RecordRequest>;

struct ParsedRequest {
  std::optional<Request> request;  // empty on error
  std::string error;               // why the line was refused
  bool needs_token = false;
};

// Parses one request line (without the newline). `token` is the daemon's command token; commands
// that move the rig must carry it. Checks types and ranges; never throws.
ParsedRequest parse_request(const std::string& line, const std::string& token);
// A recording's folder name as RECORD accepts it (no path: it stays inside the recordings folder).
bool valid_recording_name(const std::string& name);

// Per-connection line splitter: feeds raw bytes, yields complete lines, and turns a line longer than
// kMaxRequestBytes into one error (the rest of that line is discarded as it arrives, without
// buffering it), so a client cannot make the daemon hold unbounded input.
class LineSplitter {
 public:
  struct Line {
    std::string text;
    bool too_long = false;
  };
  // Consumes `input` entirely; appends complete lines to `out`.
  void feed(std::string& input, std::vector<Line>* out);

 private:
  std::string partial_;
  bool discarding_ = false;
};

// Reply builders.
nlohmann::json version_message(const std::string& release);
nlohmann::json error_message(const std::string& message);
nlohmann::json ack_message(const std::string& request_class);
std::string to_line(const nlohmann::json& message);  // compact JSON + '\n'

// Constant-time comparison for tokens.
bool tokens_equal(const std::string& a, const std::string& b);

// Reads the command token from a file that only its owner may read (mode 0600 or 0400): a file
// readable by group or others is refused. Throws std::runtime_error naming the path and reason.
std::string read_token_file(const std::string& path);

}  // namespace ptz::daemon
