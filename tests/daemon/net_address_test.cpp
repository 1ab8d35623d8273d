#include "daemon/net_address.hpp"

#include <gtest/gtest.h>

namespace ptz::daemon {
namespace {

TEST(NetAddress, PortIsDecimalDigitsInOneTo65535) {
  std::uint16_t port = 0;
  EXPECT_TRUE(parse_port("1", &port));
  EXPECT_EQ(port, 1);
  EXPECT_TRUE(parse_port("65535", &port));
  EXPECT_EQ(port, 65535);
  EXPECT_TRUE(parse_port("02948", &port));
  EXPECT_EQ(port, 2948);
  port = 7;
  for (const char* bad :
       {"", "0", "65536", "99999", "123456", "-1", "+80", " 80", "80 ", "8O", "1e3"}) {
    EXPECT_FALSE(parse_port(bad, &port)) << "'" << bad << "'";
    EXPECT_EQ(port, 7) << "'" << bad << "' changed the port";
  }
}

}  // namespace
}  // namespace ptz::daemon
