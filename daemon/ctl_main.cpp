// ptztrack-ctl: a client of ptztrackd's JSON-lines protocol (docs/protocol.md).
//
//   ptztrack-ctl [--host H] [--port P] watch [--duration S] [--json] [--truth FILE]
//   ptztrack-ctl [--host H] [--port P] status
//   ptztrack-ctl [--host H] [--port P] --token-file F select ID | slew PAN_DEG TILT_DEG | park |
//                                                    tracking on|off
//
// watch prints TRACK lines as they arrive; with --truth (the simulator's truth file) it prints the
// true range and slave pointing error beside each, and a summary at the end (docs/demo.md).
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "daemon/protocol.hpp"
#include "daemon/truth_compare.hpp"

namespace {

using json = nlohmann::json;
using Clock = std::chrono::steady_clock;

constexpr int kExitUsage = 64;
constexpr int kExitUnavailable = 69;  // EX_UNAVAILABLE: no daemon
constexpr int kExitRefused = 65;      // the daemon answered with ERROR

void usage() {
  std::fprintf(stderr,
               "usage: ptztrack-ctl [--host H] [--port P] [--token-file F] COMMAND\n"
               "  watch [--duration S] [--json] [--truth FILE [--slave-size WxH]]\n"
               "  status\n"
               "  select ID            (-1: automatic)\n"
               "  slew PAN_DEG TILT_DEG\n"
               "  park\n"
               "  tracking on|off\n"
               "  record NAME          (into the daemon's recordings folder)\n"
               "  record --stop\n");
}

class Connection {
 public:
  bool open(const std::string& host, int port, std::string* error) {
    fd_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<std::uint16_t>(port));
    if (::inet_pton(AF_INET, host.c_str(), &a.sin_addr) != 1) {
      *error = "'" + host + "' is not an IPv4 address";
      return false;
    }
    if (::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
      *error = host + ":" + std::to_string(port) + ": " + std::strerror(errno);
      return false;
    }
    return true;
  }
  ~Connection() {
    if (fd_ >= 0) ::close(fd_);
  }
  bool send_line(const std::string& line) {
    const std::string s = line + "\n";
    return ::send(fd_, s.data(), s.size(), MSG_NOSIGNAL) == static_cast<ssize_t>(s.size());
  }
  // Next line, waiting at most timeout_ms; nullopt on timeout or close (closed() tells which).
  std::optional<std::string> read_line(int timeout_ms) {
    const auto deadline = Clock::now() + std::chrono::milliseconds(timeout_ms);
    for (;;) {
      const size_t nl = buffer_.find('\n');
      if (nl != std::string::npos) {
        std::string line = buffer_.substr(0, nl);
        buffer_.erase(0, nl + 1);
        return line;
      }
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
      if (left.count() <= 0 || closed_) return std::nullopt;
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, static_cast<int>(left.count())) <= 0) continue;
      char chunk[65536];
      const ssize_t n = ::recv(fd_, chunk, sizeof chunk, 0);
      if (n <= 0) {
        closed_ = true;
        continue;
      }
      buffer_.append(chunk, static_cast<size_t>(n));
    }
  }
  bool closed() const { return closed_; }

 private:
  int fd_ = -1;
  std::string buffer_;
  bool closed_ = false;
};

std::string format_track(const json& t, const std::optional<ptz::daemon::ScoredTrack>& truth) {
  char range[64] = "  (none)          ";
  if (t.contains("range_m")) {
    // at(): a TRACK line with a range but no sigma throws (json::out_of_range) instead of
    // reading past the object.
    std::snprintf(range, sizeof range, "%7.1f +- %5.1f m", t.at("range_m").get<double>(),
                  t.at("range_sigma_m").get<double>());
  }
  char line[256];
  std::snprintf(line, sizeof line, "TRACK %s id=%llu az=%8.3f el=%7.3f range=%s",
                t.value("time", "").c_str(), t.value("id", 0ULL), t.value("az_deg", 0.0),
                t.value("el_deg", 0.0), range);
  std::string out = line;
  if (truth && truth->matched) {
    char tail[128];
    std::snprintf(tail, sizeof tail, "  true=%7.1f m  slave_err=%5.1f px%s", truth->true_range_m,
                  truth->pointing_error_px,
                  truth->in_central_quarter ? "" : " (outside central quarter)");
    out += tail;
  } else if (truth) {
    out += "  true=  (no target within 10 mrad)";
  }
  return out;
}

// A line from the daemon as a JSON object; anything else is reported on stderr and skipped.
std::optional<json> object_line(const std::string& line) {
  try {
    json j = json::parse(line);
    if (j.is_object()) return j;
  } catch (const json::exception&) {
  }
  std::fprintf(stderr, "ptztrack-ctl: not a JSON object from the daemon, skipped: %.80s\n",
               line.c_str());
  return std::nullopt;
}

std::string class_of(const json& j) {
  const auto c = j.find("class");
  return c != j.end() && c->is_string() ? c->get<std::string>() : "";
}

// The HEALTH fields the summary prints: absent or numbers.
bool health_fields_ok(const json& j) {
  for (const char* k : {"latency_p50_ms", "latency_p99_ms", "fps_master", "fps_slave"}) {
    if (j.contains(k) && !j[k].is_number()) return false;
  }
  return !j.contains("drops") || j["drops"].is_number_unsigned();
}

int watch(Connection& c, double duration_s, bool raw_json, const std::string& truth_path,
          int slave_w, int slave_h) {
  if (!c.send_line(R"({"class":"WATCH","enable":true})")) {
    std::fprintf(stderr, "ptztrack-ctl: send failed\n");
    return kExitUnavailable;
  }
  std::optional<ptz::daemon::TruthIndex> truth;
  if (!truth_path.empty()) truth.emplace(truth_path, slave_w, slave_h);
  std::vector<json> tracks;
  json last_health;
  const auto end = duration_s > 0 ? Clock::now() + std::chrono::milliseconds(static_cast<int>(duration_s * 1e3))
                                  : Clock::time_point::max();
  auto last_print = Clock::now() - std::chrono::seconds(1);
  std::vector<std::pair<Clock::time_point, json>> pending;
  while (Clock::now() < end) {
    const auto line = c.read_line(200);
    if (!line) {
      if (c.closed()) {
        std::fprintf(stderr, "ptztrack-ctl: the daemon closed the connection\n");
        break;
      }
      continue;
    }
    const std::optional<json> parsed = object_line(*line);
    if (!parsed) continue;
    const json& j = *parsed;
    const std::string cls = class_of(j);
    if (raw_json) {
      std::printf("%s\n", line->c_str());
      std::fflush(stdout);
    }
    if (cls == "HEALTH") {
      if (health_fields_ok(j)) {
        last_health = j;
      } else {
        std::fprintf(stderr, "ptztrack-ctl: HEALTH line with fields of the wrong type, skipped\n");
      }
    }
    if (cls != "TRACK") continue;
    // Formatted and scored once here: a field of the wrong type is reported and the line
    // skipped, so printing and the summary later cannot meet it.
    try {
      (void)format_track(j, std::nullopt);
      if (truth) (void)truth->score(j);
    } catch (const json::exception& e) {
      std::fprintf(stderr, "ptztrack-ctl: TRACK line skipped (%s): %.80s\n", e.what(),
                   line->c_str());
      continue;
    }
    tracks.push_back(j);
    if (raw_json) continue;
    // Two lines a second. The truth file trails the daemon (the simulator writes it in blocks):
    // a line waits until the truth of its frame has been read, at most 3 s.
    if (Clock::now() - last_print >= std::chrono::milliseconds(500)) {
      last_print = Clock::now();
      pending.push_back({Clock::now(), j});
    }
    if (truth) truth->refresh();
    while (!pending.empty()) {
      const json& p = pending.front().second;
      const bool truth_ready = !truth || truth->latest_slave_ns() >= p.value("mono_ns", 0LL);
      if (!truth_ready && Clock::now() - pending.front().first < std::chrono::seconds(3)) break;
      std::optional<ptz::daemon::ScoredTrack> scored;
      if (truth) scored = truth->score(p);
      std::printf("%s\n", format_track(p, truth ? std::optional(scored.value_or(ptz::daemon::ScoredTrack{}))
                                                : std::nullopt)
                              .c_str());
      std::fflush(stdout);
      pending.erase(pending.begin());
    }
  }
  if (truth) {
    truth->refresh();
    const ptz::daemon::TruthScore s = truth->score_run(tracks);
    std::printf("\nsummary (real time, through the real protocols, %zu TRACK lines):\n"
                "  time to acquire            %.2f s\n"
                "  target in central quarter  %.1f %% of %d slave frames after acquisition\n"
                "  pointing error (slave px)  p50 %.1f  p95 %.1f\n"
                "  range within 2 sigma       %.1f %% of %d samples\n",
                tracks.size(), s.time_to_acquire_s(), 100.0 * s.central_fraction(),
                s.slave_frames_after_acquisition, s.pointing_error_p50_px, s.pointing_error_p95_px,
                100.0 * s.range_fraction(), s.range_samples);
  }
  if (!last_health.is_null()) {
    std::printf("  latency frame->set-point   p50 %.2f ms  p99 %.2f ms\n"
                "  frame rates                master %.1f fps, slave %.1f fps; drops %llu\n",
                last_health.value("latency_p50_ms", -1.0), last_health.value("latency_p99_ms", -1.0),
                last_health.value("fps_master", 0.0), last_health.value("fps_slave", 0.0),
                last_health.value("drops", 0ULL));
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  std::string host = "127.0.0.1", token_file, truth_path;
  int port = 2948;
  int slave_w = 1280, slave_h = 800;
  double duration_s = 0.0;
  bool raw_json = false;
  std::vector<std::string> words;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) {
        usage();
        std::exit(kExitUsage);
      }
      return argv[++i];
    };
    if (a == "--host") host = value();
    else if (a == "--port") port = std::atoi(value().c_str());
    else if (a == "--token-file") token_file = value();
    else if (a == "--duration") duration_s = std::atof(value().c_str());
    else if (a == "--truth") truth_path = value();
    else if (a == "--slave-size") {
      if (std::sscanf(value().c_str(), "%dx%d", &slave_w, &slave_h) != 2) {
        usage();
        return kExitUsage;
      }
    } else if (a == "--json") raw_json = true;
    else if (a == "-h" || a == "--help") {
      usage();
      return 0;
    } else words.push_back(a);
  }
  if (words.empty() || port <= 0 || port > 65535) {
    usage();
    return kExitUsage;
  }
  std::string token;
  if (!token_file.empty()) {
    try {
      token = ptz::daemon::read_token_file(token_file);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "ptztrack-ctl: %s\n", e.what());
      return kExitUsage;
    }
  }
  json request;
  const std::string& cmd = words[0];
  if (cmd == "watch" && words.size() == 1) {
  } else if (cmd == "status" && words.size() == 1) {
    request = {{"class", "POLL"}};
  } else if (cmd == "select" && words.size() == 2) {
    request = {{"class", "SELECT"}, {"id", std::atoi(words[1].c_str())}};
  } else if (cmd == "slew" && words.size() == 3) {
    request = {{"class", "SLEW"}, {"pan_deg", std::atof(words[1].c_str())},
               {"tilt_deg", std::atof(words[2].c_str())}};
  } else if (cmd == "park" && words.size() == 1) {
    request = {{"class", "PARK"}};
  } else if (cmd == "tracking" && words.size() == 2 && (words[1] == "on" || words[1] == "off")) {
    request = {{"class", "TRACKING"}, {"enable", words[1] == "on"}};
  } else if (cmd == "record" && words.size() == 2 && words[1] == "--stop") {
    request = {{"class", "RECORD"}, {"enable", false}};
  } else if (cmd == "record" && words.size() == 2) {
    request = {{"class", "RECORD"}, {"enable", true}, {"name", words[1]}};
  } else {
    usage();
    return kExitUsage;
  }
  if (!token.empty() && request.is_object() && request["class"] != "POLL") request["token"] = token;

  Connection c;
  std::string error;
  if (!c.open(host, port, &error)) {
    std::fprintf(stderr, "ptztrack-ctl: cannot reach ptztrackd: %s\n", error.c_str());
    return kExitUnavailable;
  }
  const auto greeting = c.read_line(2000);
  if (!greeting || greeting->find("\"VERSION\"") == std::string::npos) {
    std::fprintf(stderr, "ptztrack-ctl: no VERSION greeting from %s:%d\n", host.c_str(), port);
    return kExitUnavailable;
  }
  try {
    const json v = json::parse(*greeting);
    if (v.value("proto_major", -1) != ptz::daemon::kProtocolMajor) {
      std::fprintf(stderr, "ptztrack-ctl: protocol %d.x, this client speaks %d.x\n",
                   v.value("proto_major", -1), ptz::daemon::kProtocolMajor);
      return kExitUnavailable;
    }
  } catch (const json::exception&) {
    std::fprintf(stderr, "ptztrack-ctl: malformed greeting\n");
    return kExitUnavailable;
  }
  if (cmd == "watch") {
    try {
      return watch(c, duration_s, raw_json, truth_path, slave_w, slave_h);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "ptztrack-ctl: %s\n", e.what());
      return kExitUsage;
    }
  }
  if (!c.send_line(request.dump())) {
    std::fprintf(stderr, "ptztrack-ctl: send failed\n");
    return kExitUnavailable;
  }
  for (;;) {
    const auto line = c.read_line(2000);
    if (!line) {
      std::fprintf(stderr, "ptztrack-ctl: no reply\n");
      return kExitUnavailable;
    }
    const std::optional<json> j = object_line(*line);
    if (!j) continue;
    const std::string cls = class_of(*j);
    if (cls == "TRACK" || cls == "RIG") continue;  // not ours
    std::printf("%s\n", line->c_str());
    return cls == "ERROR" ? kExitRefused : 0;
  }
}
