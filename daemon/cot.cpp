#include "daemon/cot.hpp"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <stdexcept>
#include <string_view>

#include "daemon/net_address.hpp"

namespace ptz::daemon {
namespace {

// XML attribute escaping for the uid (the only free text).
std::string escape_attribute(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&apos;"; break;
      default: out += c;
    }
  }
  return out;
}

}  // namespace

std::string iso8601_utc(std::int64_t unix_ns) {
  const std::int64_t seconds = unix_ns >= 0 ? unix_ns / 1'000'000'000
                                            : (unix_ns - 999'999'999) / 1'000'000'000;
  const int millis = static_cast<int>((unix_ns - seconds * 1'000'000'000) / 1'000'000);
  const std::time_t t = static_cast<std::time_t>(seconds);
  std::tm utc{};
  ::gmtime_r(&t, &utc);
  char buf[64];  // room for any int fields the compiler can imagine
  std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", utc.tm_year + 1900,
                utc.tm_mon + 1, utc.tm_mday, utc.tm_hour, utc.tm_min, utc.tm_sec, millis);
  return buf;
}

std::string cot_event_xml(const CotTrack& track) {
  const std::string time = iso8601_utc(track.time_unix_ns);
  const std::string stale = iso8601_utc(
      track.time_unix_ns + static_cast<std::int64_t>(std::llround(track.stale_after_s * 1e9)));
  char point[256];
  std::snprintf(point, sizeof point,
                "<point lat=\"%.8f\" lon=\"%.8f\" hae=\"%.2f\" ce=\"%.1f\" le=\"%.1f\"/>",
                track.latitude_deg, track.longitude_deg, track.height_above_ellipsoid_m,
                track.ce_m, track.le_m);
  char motion[128];
  std::snprintf(motion, sizeof motion, "<track course=\"%.2f\" speed=\"%.2f\"/>", track.course_deg,
                track.speed_m_s);
  return std::string("<?xml version=\"1.0\" encoding=\"UTF-8\"?>") +
         "<event version=\"2.0\" uid=\"" + escape_attribute(track.uid) + "\" type=\"" +
         (track.airborne ? "a-u-A" : "a-u-G") + "\" how=\"m-r\" time=\"" + time + "\" start=\"" +
         time + "\" stale=\"" + stale + "\">" + point + "<detail>" + motion +
         "<remarks>ptztrack</remarks></detail></event>";
}

namespace {

// "IPV4:PORT" into `addr`; the port's digits only, 1..65535.
bool parse_ipv4_host_port(const std::string& address, sockaddr_in* addr) {
  const size_t colon = address.rfind(':');
  if (colon == std::string::npos || colon == 0) return false;
  std::uint16_t port = 0;
  if (!parse_port(std::string_view(address).substr(colon + 1), &port)) return false;
  *addr = sockaddr_in{};
  addr->sin_family = AF_INET;
  addr->sin_port = htons(port);
  return ::inet_pton(AF_INET, address.substr(0, colon).c_str(), &addr->sin_addr) == 1;
}

}  // namespace

bool valid_cot_address(const std::string& address) {
  sockaddr_in addr{};
  return parse_ipv4_host_port(address, &addr);
}

CotSender::CotSender(const std::string& address) : address_(address) {
  sockaddr_in addr{};
  if (!parse_ipv4_host_port(address, &addr)) {
    throw std::invalid_argument("cot_address '" + address + "': expected IPv4HOST:PORT");
  }
  static_assert(sizeof(addr) <= sizeof(sockaddr_));
  std::memcpy(sockaddr_, &addr, sizeof addr);
  fd_ = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
  if (fd_ < 0) throw std::runtime_error("cot: socket: " + std::string(std::strerror(errno)));
}

CotSender::~CotSender() {
  if (fd_ >= 0) ::close(fd_);
}

bool CotSender::send(const CotTrack& track) {
  const std::string xml = cot_event_xml(track);
  return ::sendto(fd_, xml.data(), xml.size(), 0, reinterpret_cast<const sockaddr*>(sockaddr_),
                  sizeof(sockaddr_in)) == static_cast<ssize_t>(xml.size());
}

}  // namespace ptz::daemon
