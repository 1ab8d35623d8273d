// Cursor-on-Target (CoT) events for the selected target, sent as UDP datagrams (one <event> XML
// document each, CoT schema 2.0). Type "a-u-G" (unknown ground track) or "a-u-A" (air).
#pragma once

#include <cstdint>
#include <string>

namespace ptz::daemon {

struct CotTrack {
  std::string uid;              // stable per target, e.g. "ptztrack.rig1.track.7"
  bool airborne = false;
  double latitude_deg = 0.0, longitude_deg = 0.0;
  double height_above_ellipsoid_m = 0.0;
  double ce_m = 9999999.0;      // circular error (CE90), CoT "unknown" is 9999999
  double le_m = 9999999.0;      // linear (vertical) error (LE90)
  double course_deg = 0.0;      // clockwise from true north
  double speed_m_s = 0.0;
  std::int64_t time_unix_ns = 0;  // UTC of the measurement
  double stale_after_s = 5.0;
};

// The XML document for one event.
std::string cot_event_xml(const CotTrack& track);

// UTC ISO-8601 with milliseconds, "2026-12-13T00:45:57.123Z".
std::string iso8601_utc(std::int64_t unix_ns);

// True when `address` is "IPV4:PORT" with a dotted-quad host and a port 1..65535 (nothing
// else on the line): what CotSender accepts, checked when the configuration is loaded.
bool valid_cot_address(const std::string& address);

class CotSender {
 public:
  // `address` is "HOST:PORT" (IPv4, unicast or multicast). Throws std::invalid_argument naming it.
  explicit CotSender(const std::string& address);
  ~CotSender();
  CotSender(const CotSender&) = delete;
  CotSender& operator=(const CotSender&) = delete;
  // Non-blocking send; false if the datagram could not be queued.
  bool send(const CotTrack& track);

 private:
  int fd_ = -1;
  std::string address_;
  unsigned char sockaddr_[16] = {};
};

}  // namespace ptz::daemon
