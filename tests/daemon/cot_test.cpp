#include "daemon/cot.hpp"

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

namespace ptz::daemon {
namespace {

TEST(Cot, Iso8601) {
  EXPECT_EQ(iso8601_utc(0), "1970-01-01T00:00:00.000Z");
  EXPECT_EQ(iso8601_utc(1'796'517'957'123'456'789), "2026-12-06T00:45:57.123Z");
  EXPECT_EQ(iso8601_utc(-1'000'000), "1969-12-31T23:59:59.999Z");
}

TEST(Cot, EventDocument) {
  CotTrack t;
  t.uid = "rig<1>.track.7";
  t.latitude_deg = 47.3769;
  t.longitude_deg = 8.5417;
  t.height_above_ellipsoid_m = 431.5;
  t.ce_m = 3.2;
  t.le_m = 1.1;
  t.course_deg = 90;
  t.speed_m_s = 12.5;
  t.time_unix_ns = 0;
  t.stale_after_s = 5;
  EXPECT_EQ(cot_event_xml(t),
            "<?xml version=\"1.0\" encoding=\"UTF-8\"?><event version=\"2.0\" "
            "uid=\"rig&lt;1&gt;.track.7\" type=\"a-u-G\" how=\"m-r\" "
            "time=\"1970-01-01T00:00:00.000Z\" start=\"1970-01-01T00:00:00.000Z\" "
            "stale=\"1970-01-01T00:00:05.000Z\"><point lat=\"47.37690000\" lon=\"8.54170000\" "
            "hae=\"431.50\" ce=\"3.2\" le=\"1.1\"/><detail><track course=\"90.00\" "
            "speed=\"12.50\"/><remarks>ptztrack</remarks></detail></event>");
}

TEST(Cot, SendsDatagramToConfiguredAddress) {
  const int rx = ::socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::bind(rx, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0);
  socklen_t len = sizeof addr;
  ::getsockname(rx, reinterpret_cast<sockaddr*>(&addr), &len);
  CotSender sender("127.0.0.1:" + std::to_string(ntohs(addr.sin_port)));
  CotTrack t;
  t.uid = "x";
  ASSERT_TRUE(sender.send(t));
  pollfd p{rx, POLLIN, 0};
  ASSERT_EQ(::poll(&p, 1, 1000), 1);
  char buf[2048];
  const ssize_t n = ::recv(rx, buf, sizeof buf, 0);
  EXPECT_EQ(std::string(buf, static_cast<size_t>(n)), cot_event_xml(t));
  ::close(rx);
}

TEST(Cot, RejectsBadAddress) {
  EXPECT_THROW(CotSender("localhost"), std::invalid_argument);
  EXPECT_THROW(CotSender("host.example:6969"), std::invalid_argument);
  EXPECT_THROW(CotSender("127.0.0.1:70000"), std::invalid_argument);
  // Damage a configuration can carry: each refused at load (valid_cot_address) and here.
  for (const char* bad : {"127.0.0.1:-1", "127.0.0.1:6969x", "127.0.0.1:", ":6969", "-inf:6969",
                          "127.0.0.1:0", "127.0.0.1:1e308"}) {
    EXPECT_FALSE(valid_cot_address(bad)) << bad;
    EXPECT_THROW(CotSender{bad}, std::invalid_argument) << bad;
  }
  EXPECT_TRUE(valid_cot_address("239.2.3.1:6969"));
}

}  // namespace
}  // namespace ptz::daemon
