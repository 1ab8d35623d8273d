#include "daemon/tcp_server.hpp"

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <string>

#include "daemon/http_metrics.hpp"
#include "daemon/protocol.hpp"

namespace ptz::daemon {
namespace {

int connect_to(std::uint16_t port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(port);
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  EXPECT_EQ(::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0);
  return fd;
}

// Reads until `count` newlines or the peer closes or 2 s pass.
std::string read_lines(int fd, int count) {
  std::string got;
  while (std::count(got.begin(), got.end(), '\n') < count) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 2000) <= 0) break;
    char buf[4096];
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    if (n <= 0) break;
    got.append(buf, static_cast<size_t>(n));
  }
  return got;
}

void send_all(int fd, const std::string& data) {
  size_t sent = 0;
  while (sent < data.size()) {
    const ssize_t n = ::send(fd, data.data() + sent, data.size() - sent, MSG_NOSIGNAL);
    ASSERT_GT(n, 0);
    sent += static_cast<size_t>(n);
  }
}

// A protocol front end like the daemon's: greeting, then one reply per request line.
class ProtocolEcho {
 public:
  ProtocolEcho() {
    TcpServer::Handler h;
    h.on_open = [this](TcpServer::ConnectionId id) {
      server_->send(id, to_line(version_message("test")));
    };
    h.on_data = [this](TcpServer::ConnectionId id, std::string& input) {
      std::vector<LineSplitter::Line> lines;
      splitter_.feed(input, &lines);
      for (const auto& line : lines) {
        if (line.too_long) {
          server_->send(id, to_line(error_message("request longer than 4096 bytes")));
          continue;
        }
        const ParsedRequest r = parse_request(line.text, "0123456789abcdef");
        server_->send(id, to_line(r.request ? ack_message("ok") : error_message(r.error)));
      }
      return TcpServer::Action::kKeep;
    };
    server_ = std::make_unique<TcpServer>(TcpServerOptions{}, std::move(h));
    server_->start();
  }
  std::uint16_t port() const { return server_->port(); }

 private:
  LineSplitter splitter_;  // one client per test
  std::unique_ptr<TcpServer> server_;
};

TEST(TcpServer, GreetsAndAnswersEachLine) {
  ProtocolEcho echo;
  const int fd = connect_to(echo.port());
  EXPECT_EQ(read_lines(fd, 1),
            "{\"class\":\"VERSION\",\"proto_major\":1,\"proto_minor\":2,\"release\":\"test\"}\n");
  send_all(fd, "{\"class\":\"POLL\"}\n{\"class\":\"NOPE\"}\n");
  EXPECT_EQ(read_lines(fd, 2),
            "{\"class\":\"ACK\",\"request\":\"ok\"}\n"
            "{\"class\":\"ERROR\",\"message\":\"unknown class 'NOPE'\"}\n");
  ::close(fd);
}

TEST(TcpServer, OversizedRequestGetsAnErrorAndTheConnectionStaysUsable) {
  ProtocolEcho echo;
  const int fd = connect_to(echo.port());
  read_lines(fd, 1);
  send_all(fd, std::string(1 << 20, 'z') + "\n{\"class\":\"POLL\"}\n");
  EXPECT_EQ(read_lines(fd, 2),
            "{\"class\":\"ERROR\",\"message\":\"request longer than 4096 bytes\"}\n"
            "{\"class\":\"ACK\",\"request\":\"ok\"}\n");
  ::close(fd);
}

TEST(TcpServer, ServesMetricsOverHttp) {
  MetricsRegistry registry;
  registry.counter("ptz_test_total", "A test counter.").add(7);
  MetricsHttpServer http(TcpServerOptions{}, registry);
  http.start();
  const int fd = connect_to(http.port());
  send_all(fd, "GET /metrics HTTP/1.1\r\nHost: localhost\r\n\r\n");
  const std::string reply = read_lines(fd, 1000);  // until close
  EXPECT_EQ(reply.rfind("HTTP/1.1 200 OK", 0), 0u);
  EXPECT_NE(reply.find("ptz_test_total 7\n"), std::string::npos);
  ::close(fd);
  http.stop();
}

TEST(TcpServer, BadBindAddressIsAConfigError) {
  TcpServerOptions o;
  o.bind_address = "localhost:80";
  EXPECT_THROW(TcpServer(o, {}), std::invalid_argument);
}

}  // namespace
}  // namespace ptz::daemon
