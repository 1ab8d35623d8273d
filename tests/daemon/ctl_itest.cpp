// ptztrack-ctl against a daemon that sends damaged lines (a stand-in server on loopback speaking the
// greeting, then whatever the test gives it): every line that is not a JSON object, or a TRACK or
// HEALTH line with fields of the wrong type, is reported and skipped; the good lines are still
// printed and the tool ends normally.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <string>
#include <thread>
#include <vector>

namespace {

// Accepts one client on 127.0.0.1 (an ephemeral port), sends the greeting, reads one request
// line, sends `lines` and closes.
class FakeDaemon {
 public:
  explicit FakeDaemon(std::vector<std::string> lines) : lines_(std::move(lines)) {
    listen_fd_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    socklen_t len = sizeof a;
    if (::bind(listen_fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 ||
        ::listen(listen_fd_, 1) != 0 ||
        ::getsockname(listen_fd_, reinterpret_cast<sockaddr*>(&a), &len) != 0) {
      throw std::runtime_error("fake daemon: cannot listen");
    }
    port_ = ntohs(a.sin_port);
    thread_ = std::thread([this] { serve(); });
  }
  ~FakeDaemon() {
    ::shutdown(listen_fd_, SHUT_RDWR);
    thread_.join();
    ::close(listen_fd_);
  }
  int port() const { return port_; }

 private:
  void serve() {
    const int fd = ::accept(listen_fd_, nullptr, nullptr);
    if (fd < 0) return;
    auto send = [&](const std::string& line) {
      const std::string l = line + "\n";
      (void)::send(fd, l.data(), l.size(), MSG_NOSIGNAL);
    };
    send(R"({"class":"VERSION","release":"test","proto_major":1,"proto_minor":2})");
    char c = 0;
    while (::recv(fd, &c, 1, 0) == 1 && c != '\n') {
    }
    for (const auto& l : lines_) send(l);
    ::close(fd);
  }

  std::vector<std::string> lines_;
  int listen_fd_ = -1;
  int port_ = 0;
  std::thread thread_;
};

struct CtlRun {
  int status = -1;
  std::string output;  // stdout and stderr
};

CtlRun ctl(int port, const std::string& args) {
  const std::string cmd = std::string(PTZ_BINARY_DIR) + "/bin/ptztrack-ctl --port " +
                          std::to_string(port) + " " + args + " 2>&1";
  CtlRun r;
  FILE* p = ::popen(cmd.c_str(), "r");
  if (p == nullptr) return r;
  char buf[4096];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) r.output.append(buf, n);
  r.status = ::pclose(p);
  return r;
}

bool has(const std::string& text, const std::string& what) {
  return text.find(what) != std::string::npos;
}

TEST(CtlAgainstADamagedDaemon, WatchSkipsBadLinesAndPrintsTheGoodOnes) {
  FakeDaemon daemon({
      "[1,2]",
      "\"a string\"",
      "{not json",
      R"({"class":"TRACK","id":"seven","az_deg":10.0,"el_deg":1.0})",
      R"({"class":"TRACK","id":3,"az_deg":10.0,"el_deg":1.0,"range_m":100.0})",
      R"({"class":"HEALTH","latency_p50_ms":"fast"})",
      R"({"class":"TRACK","time":"12:00:00","id":4,"az_deg":10.5,"el_deg":1.5,"mono_ns":5})",
  });
  const CtlRun r = ctl(daemon.port(), "watch --duration 3");
  ASSERT_TRUE(WIFEXITED(r.status)) << "ptztrack-ctl ended by a signal:\n" << r.output;
  EXPECT_EQ(WEXITSTATUS(r.status), 0) << r.output;
  EXPECT_TRUE(has(r.output, "not a JSON object from the daemon, skipped: [1,2]")) << r.output;
  EXPECT_TRUE(has(r.output, "not a JSON object from the daemon, skipped: {not json")) << r.output;
  EXPECT_TRUE(has(r.output, "TRACK line skipped")) << r.output;
  EXPECT_TRUE(has(r.output, "HEALTH line with fields of the wrong type, skipped")) << r.output;
  EXPECT_TRUE(has(r.output, "TRACK 12:00:00 id=4 az=  10.500")) << r.output;
  EXPECT_FALSE(has(r.output, "id=7")) << r.output;
}

TEST(CtlAgainstADamagedDaemon, ACommandWaitsPastBadLinesForItsReply) {
  FakeDaemon daemon({"[1]", "42", R"({"class":"TRACK","id":1})", R"({"class":"POLL","tracks":[]})"});
  const CtlRun r = ctl(daemon.port(), "status");
  ASSERT_TRUE(WIFEXITED(r.status)) << r.output;
  EXPECT_EQ(WEXITSTATUS(r.status), 0) << r.output;
  EXPECT_TRUE(has(r.output, R"({"class":"POLL","tracks":[]})")) << r.output;
  EXPECT_TRUE(has(r.output, "not a JSON object from the daemon, skipped: 42")) << r.output;
}

}  // namespace
