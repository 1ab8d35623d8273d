#include "daemon/protocol.hpp"

#include <sys/stat.h>

#include <cmath>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "core/angles.hpp"

namespace ptz::daemon {
namespace {

using nlohmann::json;

constexpr double kDegToRad = core::kPi / 180.0;

// Field readers that report the field name on failure.
bool read_bool(const json& obj, const char* key, bool fallback, bool* out, std::string* error) {
  auto it = obj.find(key);
  if (it == obj.end()) {
    *out = fallback;
    return true;
  }
  if (!it->is_boolean()) {
    *error = std::string("'") + key + "' must be true or false";
    return false;
  }
  *out = it->get<bool>();
  return true;
}

bool read_number(const json& obj, const char* key, double lo, double hi, double* out,
                 std::string* error) {
  auto it = obj.find(key);
  if (it == obj.end()) {
    *error = std::string("'") + key + "' is required";
    return false;
  }
  if (!it->is_number()) {
    *error = std::string("'") + key + "' must be a number";
    return false;
  }
  const double v = it->get<double>();
  if (!std::isfinite(v) || v < lo || v > hi) {
    std::ostringstream msg;
    msg << "'" << key << "' must be in [" << lo << ", " << hi << "]";
    *error = msg.str();
    return false;
  }
  *out = v;
  return true;
}

bool only_keys(const json& obj, std::initializer_list<const char*> allowed, std::string* error) {
  for (auto it = obj.begin(); it != obj.end(); ++it) {
    bool known = false;
    for (const char* k : allowed) known = known || it.key() == k;
    if (!known) {
      *error = "unknown field '" + it.key() + "'";
      return false;
    }
  }
  return true;
}

}  // namespace

ParsedRequest parse_request(const std::string& line, const std::string& token) {
  ParsedRequest result;
  json obj = json::parse(line, nullptr, /*allow_exceptions=*/false);
  if (obj.is_discarded()) {
    result.error = "malformed JSON";
    return result;
  }
  if (!obj.is_object()) {
    result.error = "a request must be a JSON object";
    return result;
  }
  auto cls = obj.find("class");
  if (cls == obj.end() || !cls->is_string()) {
    result.error = "missing \"class\"";
    return result;
  }
  const std::string name = cls->get<std::string>();
  std::string& error = result.error;
  auto authorised = [&]() {
    result.needs_token = true;
    auto t = obj.find("token");
    if (t == obj.end() || !t->is_string()) {
      error = name + " needs a \"token\"";
      return false;
    }
    if (token.empty() || !tokens_equal(t->get<std::string>(), token)) {
      error = "bad token";
      return false;
    }
    return true;
  };

  if (name == "WATCH") {
    WatchRequest r;
    if (only_keys(obj, {"class", "enable"}, &error) &&
        read_bool(obj, "enable", true, &r.enable, &error)) {
      result.request = r;
    }
  } else if (name == "POLL") {
    if (only_keys(obj, {"class"}, &error)) result.request = PollRequest{};
  } else if (name == "SELECT") {
    double id = 0;
    if (only_keys(obj, {"class", "token", "id"}, &error) && authorised() &&
        read_number(obj, "id", -1, 1e9, &id, &error)) {
      if (id != std::floor(id)) error = "'id' must be an integer";
      else result.request = SelectRequest{static_cast<int>(id)};
    }
  } else if (name == "SLEW") {
    double pan = 0, tilt = 0;
    if (only_keys(obj, {"class", "token", "pan_deg", "tilt_deg"}, &error) && authorised() &&
        read_number(obj, "pan_deg", -360, 360, &pan, &error) &&
        read_number(obj, "tilt_deg", -90, 90, &tilt, &error)) {
      result.request = SlewRequest{pan * kDegToRad, tilt * kDegToRad};
    }
  } else if (name == "PARK") {
    if (only_keys(obj, {"class", "token"}, &error) && authorised()) result.request = ParkRequest{};
  } else if (name == "TRACKING") {
    TrackingRequest r;
    if (only_keys(obj, {"class", "token", "enable"}, &error) && authorised() &&
        read_bool(obj, "enable", true, &r.enable, &error)) {
      result.request = r;
    }
  } else if (name == "RECORD") {
    RecordRequest r;
    if (only_keys(obj, {"class", "token", "enable", "name"}, &error) && authorised() &&
        read_bool(obj, "enable", true, &r.enable, &error)) {
      const auto n = obj.find("name");
      if (r.enable) {
        if (n == obj.end() || !n->is_string()) {
          error = "RECORD with \"enable\": true needs a \"name\" (a folder name)";
        } else if (!valid_recording_name(n->get<std::string>())) {
          error = "'name' must be 1-64 characters of A-Z a-z 0-9 . _ - and not start with '.'";
        } else {
          r.name = n->get<std::string>();
          result.request = r;
        }
      } else if (n != obj.end()) {
        error = "'name' is for starting a recording only";
      } else {
        result.request = r;
      }
    }
  } else {
    error = "unknown class '" + name.substr(0, 64) + "'";
  }
  return result;
}

bool valid_recording_name(const std::string& name) {
  if (name.empty() || name.size() > 64 || name.front() == '.') return false;
  for (const char c : name) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '.' || c == '_' || c == '-';
    if (!ok) return false;
  }
  return true;
}

void LineSplitter::feed(std::string& input, std::vector<Line>* out) {
  size_t start = 0;
  while (start < input.size()) {
    const size_t newline = input.find('\n', start);
    const size_t end = newline == std::string::npos ? input.size() : newline;
    if (!discarding_) partial_.append(input, start, end - start);
    if (partial_.size() + 1 > kMaxRequestBytes) {
      // Too long: report once, then drop bytes until the end of this line.
      if (!discarding_) out->push_back({"", true});
      discarding_ = true;
      partial_.clear();
    }
    if (newline == std::string::npos) break;
    if (!discarding_) {
      if (!partial_.empty() && partial_.back() == '\r') partial_.pop_back();
      if (!partial_.empty()) out->push_back({std::move(partial_), false});
    }
    partial_.clear();
    discarding_ = false;
    start = newline + 1;
  }
  input.clear();
}

nlohmann::json version_message(const std::string& release) {
  return {{"class", "VERSION"}, {"release", release}, {"proto_major", kProtocolMajor},
          {"proto_minor", kProtocolMinor}};
}

nlohmann::json error_message(const std::string& message) {
  return {{"class", "ERROR"}, {"message", message}};
}

nlohmann::json ack_message(const std::string& request_class) {
  return {{"class", "ACK"}, {"request", request_class}};
}

std::string to_line(const nlohmann::json& message) {
  // Replace invalid UTF-8 rather than throw: client text may be echoed in errors.
  return message.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
}

bool tokens_equal(const std::string& a, const std::string& b) {
  unsigned char diff = a.size() == b.size() ? 0 : 1;
  const size_t n = std::min(a.size(), b.size());
  for (size_t i = 0; i < n; ++i) diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  return diff == 0;
}

std::string read_token_file(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) {
    throw std::runtime_error("token file " + path + ": cannot stat (missing?)");
  }
  if ((st.st_mode & (S_IRWXG | S_IRWXO)) != 0) {
    throw std::runtime_error("token file " + path +
                             ": readable by group or others; chmod 600 it");
  }
  std::ifstream in(path);
  std::string token;
  if (!in || !std::getline(in, token)) throw std::runtime_error("token file " + path + ": unreadable");
  while (!token.empty() && (token.back() == '\r' || token.back() == ' ')) token.pop_back();
  if (token.size() < 16) {
    throw std::runtime_error("token file " + path + ": token shorter than 16 characters");
  }
  return token;
}

}  // namespace ptz::daemon
