// ModbusLink reply handling without a server: hand-made Modbus TCP replies arrive on a socketpair
// (no network). A valid reply decodes, an exception is classified with its code and the register
// name, garbage and short replies are bad replies or a lost link, never a hang; option checks.
#include "drivers/modbus/modbus_link.hpp"

#include <gtest/gtest.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <vector>

namespace ptz::drivers::modbus {
namespace {

constexpr TimeNs kDeadlineNs = 200'000'000;

struct Reply {
  LinkStatus status;
  std::uint16_t words[4] = {0, 0, 0, 0};
  double elapsed_s = 0.0;
};

// Sends `reply` (then EOF) as the answer to one read of 2 registers at 12 from unit 1, or to one
// write when `write`.
Reply transact(const std::vector<std::uint8_t>& reply, bool write = false, bool eof = true) {
  int fds[2];
  EXPECT_EQ(::socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, fds), 0);
  if (!reply.empty()) {
    EXPECT_EQ(::write(fds[1], reply.data(), reply.size()), static_cast<ssize_t>(reply.size()));
  }
  if (eof) ::shutdown(fds[1], SHUT_WR);
  LinkOptions options;
  options.response_timeout_s = 0.05;
  auto link = ModbusLink::adopt_tcp_socket(fds[0], options);
  Reply r;
  const auto t0 = std::chrono::steady_clock::now();
  if (write) {
    const std::uint16_t value[2] = {0xABCD, 0x0102};
    r.status = link->write(1, 12, 2, value, "position_command", steady_now_ns() + kDeadlineNs);
  } else {
    r.status =
        link->read(1, false, 12, 2, r.words, "position_feedback", steady_now_ns() + kDeadlineNs);
  }
  r.elapsed_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ::close(fds[1]);
  return r;
}

// MBAP header for the first request of a fresh libmodbus context (transaction id 1), unit 1.
std::vector<std::uint8_t> mbap(std::uint16_t pdu_length) {
  const auto len = static_cast<std::uint16_t>(pdu_length + 1);
  return {0x00,
          0x01,
          0x00,
          0x00,
          static_cast<std::uint8_t>(len >> 8),
          static_cast<std::uint8_t>(len & 0xFF),
          0x01};
}

TEST(ModbusLinkReply, ValidReadReplyDecodes) {
  auto reply = mbap(6);
  reply.insert(reply.end(), {0x03, 0x04, 0x12, 0x34, 0x56, 0x78});
  const Reply r = transact(reply);
  ASSERT_TRUE(r.status.ok()) << r.status.message;
  EXPECT_EQ(r.words[0], 0x1234);
  EXPECT_EQ(r.words[1], 0x5678);
}

TEST(ModbusLinkReply, ValidWriteReplyIsOk) {
  auto reply = mbap(5);
  reply.insert(reply.end(), {0x10, 0x00, 0x0C, 0x00, 0x02});
  const Reply r = transact(reply, true);
  EXPECT_TRUE(r.status.ok()) << r.status.message;
}

TEST(ModbusLinkReply, ExceptionIsClassifiedWithCodeAndRegister) {
  auto reply = mbap(2);
  reply.insert(reply.end(), {0x83, 0x02});
  const Reply r = transact(reply);
  EXPECT_EQ(r.status.kind, ErrorKind::kException);
  EXPECT_EQ(r.status.exception_code, 2);
  EXPECT_NE(r.status.message.find("read position_feedback @0x000C x2 (unit 1, tcp"),
            std::string::npos)
      << r.status.message;
  EXPECT_NE(r.status.message.find("exception 0x02 (illegal data address)"), std::string::npos)
      << r.status.message;
}

TEST(ModbusLinkReply, WrongTransactionIdIsABadReply) {
  auto reply = mbap(6);
  reply[1] = 0x07;
  reply.insert(reply.end(), {0x03, 0x04, 0x12, 0x34, 0x56, 0x78});
  const Reply r = transact(reply);
  EXPECT_EQ(r.status.kind, ErrorKind::kBadReply) << r.status.message;
}

TEST(ModbusLinkReply, WrongByteCountOrFunctionIsABadReply) {
  auto short_count = mbap(4);
  short_count.insert(short_count.end(), {0x03, 0x02, 0x12, 0x34});
  EXPECT_EQ(transact(short_count).status.kind, ErrorKind::kBadReply);
  auto wrong_fc = mbap(6);
  wrong_fc.insert(wrong_fc.end(), {0x04, 0x04, 0x12, 0x34, 0x56, 0x78});
  EXPECT_EQ(transact(wrong_fc).status.kind, ErrorKind::kBadReply);
}

TEST(ModbusLinkReply, TruncatedReplyIsALostLinkAtOnce) {
  auto reply = mbap(6);
  reply.insert(reply.end(), {0x03, 0x04, 0x12});
  const Reply r = transact(reply);
  // EOF ends the wait (a wait for more bytes would end as kTimeout instead).
  EXPECT_EQ(r.status.kind, ErrorKind::kLinkDown) << r.status.message;
}

TEST(ModbusLinkReply, SilenceIsATimeoutAndTheAdoptedLinkStaysDown) {
  int fds[2];
  ASSERT_EQ(::socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, fds), 0);
  LinkOptions options;
  options.response_timeout_s = 0.02;
  auto link = ModbusLink::adopt_tcp_socket(fds[0], options);
  std::uint16_t w[2];
  LinkStatus s = link->read(1, false, 12, 2, w, "position_feedback", steady_now_ns() + kDeadlineNs);
  EXPECT_EQ(s.kind, ErrorKind::kTimeout) << s.message;
  s = link->read(1, false, 12, 2, w, "position_feedback", steady_now_ns() + kDeadlineNs);
  EXPECT_EQ(s.kind, ErrorKind::kLinkDown) << s.message;
  const LinkCounters c = link->counters();
  EXPECT_EQ(c.timeouts, 1u);
  EXPECT_EQ(c.failures, 2u);
  ::close(fds[1]);
}

TEST(ModbusLinkReply, DeadlineInThePastFailsWithoutSending) {
  int fds[2];
  ASSERT_EQ(::socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, fds), 0);
  auto link = ModbusLink::adopt_tcp_socket(fds[0], LinkOptions{});
  std::uint16_t w[2];
  const LinkStatus s = link->read(1, false, 12, 2, w, "position_feedback", steady_now_ns() - 1);
  EXPECT_EQ(s.kind, ErrorKind::kDeadline);
  EXPECT_TRUE(link->connected());  // nothing was sent, the stream is still in step
  ::close(fds[1]);
}

TEST(ModbusLinkReply, InvalidRequestsAreRejected) {
  int fds[2];
  ASSERT_EQ(::socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, fds), 0);
  auto link = ModbusLink::adopt_tcp_socket(fds[0], LinkOptions{});
  std::uint16_t w[200];
  EXPECT_EQ(link->read(1, false, 0, 126, w, "x", steady_now_ns() + kDeadlineNs).kind,
            ErrorKind::kBadReply);
  EXPECT_EQ(link->read(1, false, 0xFFFF, 2, w, "x", steady_now_ns() + kDeadlineNs).kind,
            ErrorKind::kBadReply);
  ::close(fds[1]);
}

TEST(ModbusLinkOptions, CheckNamesTheField) {
  LinkOptions o;
  o.port = 0;
  EXPECT_THROW(o.check(), std::invalid_argument);
  o = {};
  o.transport = Transport::kRtu;
  try {
    o.check();
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("device"), std::string::npos) << e.what();
  }
  o.device = "/dev/ttyUSB0";
  o.parity = 'X';
  EXPECT_THROW(o.check(), std::invalid_argument);
  o = {};
  o.byte_timeout_s = 1.0;  // above the response timeout
  EXPECT_THROW(o.check(), std::invalid_argument);
  EXPECT_EQ(LinkOptions{}.describe(), "tcp 127.0.0.1:502");
}

TEST(ModbusLinkAddress, TcpAndRtuParseAndBadOnesSayWhy) {
  LinkOptions o;
  std::string why;
  ASSERT_TRUE(parse_link_address("tcp:127.0.0.1:1502", &o, &why));
  EXPECT_EQ(o.transport, Transport::kTcp);
  EXPECT_EQ(o.host, "127.0.0.1");
  EXPECT_EQ(o.port, 1502);
  ASSERT_TRUE(parse_link_address("rtu:/dev/ttyUSB0:115200", &o, &why));
  EXPECT_EQ(o.transport, Transport::kRtu);
  EXPECT_EQ(o.device, "/dev/ttyUSB0");
  EXPECT_EQ(o.baud, 115200);
  for (const char* bad : {"tcp:127.0.0.1:http", "tcp:127.0.0.1:0", "tcp:127.0.0.1:65536", "tcp:"}) {
    EXPECT_FALSE(parse_link_address(bad, &o, &why)) << bad;
    EXPECT_EQ(why, "expected tcp:HOST:PORT") << bad;
  }
  EXPECT_FALSE(parse_link_address("rtu:/dev/ttyUSB0", &o, &why));
  EXPECT_EQ(why, "expected rtu:/dev/DEVICE:BAUD");
  EXPECT_FALSE(parse_link_address("udp:127.0.0.1:502", &o, &why));
  EXPECT_EQ(why, "expected tcp:HOST:PORT or rtu:DEVICE:BAUD");
}

}  // namespace
}  // namespace ptz::drivers::modbus
