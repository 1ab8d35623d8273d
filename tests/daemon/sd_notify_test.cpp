// The notify protocol, through a NOTIFY_SOCKET this test owns.
#include "daemon/sd_notify.hpp"

#include <gtest/gtest.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "daemon/loop_monitor.hpp"
#include "daemon/watchdog.hpp"

namespace ptz::daemon {
namespace {

// A datagram socket standing in for systemd's notify socket.
class NotifySocket {
 public:
  explicit NotifySocket(bool abstract) {
    fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    name_ = "ptztrack-notify-test-" + std::to_string(::getpid()) + (abstract ? "-a" : "-p");
    socklen_t len;
    if (abstract) {
      std::memcpy(addr.sun_path + 1, name_.data(), name_.size());
      len = offsetof(sockaddr_un, sun_path) + 1 + name_.size();
      env_ = "@" + name_;
    } else {
      path_ = "/tmp/" + name_;
      ::unlink(path_.c_str());
      std::memcpy(addr.sun_path, path_.c_str(), path_.size() + 1);
      len = sizeof(addr);
      env_ = path_;
    }
    EXPECT_EQ(::bind(fd_, reinterpret_cast<sockaddr*>(&addr), len), 0) << std::strerror(errno);
    ::setenv("NOTIFY_SOCKET", env_.c_str(), 1);
  }
  ~NotifySocket() {
    ::close(fd_);
    if (!path_.empty()) ::unlink(path_.c_str());
    ::unsetenv("NOTIFY_SOCKET");
  }
  // Next datagram, or "" after timeout_ms.
  std::string receive(int timeout_ms) {
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, timeout_ms) <= 0) return "";
    char buf[512];
    const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
    return n > 0 ? std::string(buf, static_cast<size_t>(n)) : "";
  }
  std::vector<std::string> drain(int timeout_ms) {
    std::vector<std::string> all;
    for (std::string m = receive(timeout_ms); !m.empty(); m = receive(timeout_ms)) all.push_back(m);
    return all;
  }

 private:
  int fd_ = -1;
  std::string name_, path_, env_;
};

LoopMonitor::TimeNs steady_now() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

TEST(SdNotify, WithoutSocketIsANoOp) {
  ::unsetenv("NOTIFY_SOCKET");
  SdNotifier notifier;
  EXPECT_FALSE(notifier.enabled());
  EXPECT_TRUE(notifier.ready());
}

TEST(SdNotify, SendsReadyStatusStoppingToPathSocket) {
  NotifySocket socket(false);
  SdNotifier notifier;
  ASSERT_TRUE(notifier.enabled());
  EXPECT_TRUE(notifier.ready());
  EXPECT_TRUE(notifier.status("tracking 2 targets"));
  EXPECT_TRUE(notifier.stopping());
  EXPECT_EQ(socket.receive(1000), "READY=1");
  EXPECT_EQ(socket.receive(1000), "STATUS=tracking 2 targets");
  EXPECT_EQ(socket.receive(1000), "STOPPING=1");
}

TEST(SdNotify, AbstractNamespaceSocket) {
  NotifySocket socket(true);
  SdNotifier notifier;
  EXPECT_TRUE(notifier.ready());
  EXPECT_EQ(socket.receive(1000), "READY=1");
}

TEST(SdNotify, ReadsWatchdogPeriodForThisProcessOnly) {
  ::setenv("WATCHDOG_USEC", "2000000", 1);
  ::setenv("WATCHDOG_PID", std::to_string(::getpid()).c_str(), 1);
  {
    SdNotifier notifier;
    ASSERT_TRUE(notifier.watchdog_period().has_value());
    EXPECT_EQ(notifier.watchdog_period()->count(), 2000000);
  }
  ::setenv("WATCHDOG_PID", "1", 1);
  {
    SdNotifier notifier;
    EXPECT_FALSE(notifier.watchdog_period().has_value());
  }
  ::unsetenv("WATCHDOG_USEC");
  ::unsetenv("WATCHDOG_PID");
}

TEST(Watchdog, PingsWhileLoopsCheckInAndStopsWhenOneStalls) {
  NotifySocket socket(false);
  SdNotifier notifier;
  LoopMonitor monitor;
  // Generous gaps: the test's own loop must not look stalled on a loaded machine.
  const auto gap_ns = 200'000'000;  // 200 ms
  const int control = monitor.add("control", gap_ns, steady_now());
  const int vision = monitor.add("master_vision", gap_ns, steady_now());
  std::mutex names_mutex;
  std::vector<std::string> stalled;
  Watchdog watchdog(notifier, monitor, std::chrono::milliseconds(100), steady_now,
                    [&](const std::string& name) {
                      std::lock_guard lock(names_mutex);
                      stalled.push_back(name);
                    });
  watchdog.start();
  // Both loops alive for 600 ms: pings arrive.
  const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(600);
  while (std::chrono::steady_clock::now() < until) {
    monitor.check_in(control, steady_now());
    monitor.check_in(vision, steady_now());
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  const auto alive = socket.drain(20);
  ASSERT_GE(alive.size(), 3u);
  for (const auto& m : alive) EXPECT_EQ(m, "WATCHDOG=1");
  // master_vision stalls; control keeps going: pings must stop.
  const auto stall_until = std::chrono::steady_clock::now() + std::chrono::milliseconds(900);
  while (std::chrono::steady_clock::now() < stall_until) {
    monitor.check_in(control, steady_now());
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  watchdog.stop();
  const auto during_stall = socket.drain(20);
  // At most the pings already due before the 200 ms gap ran out.
  EXPECT_LE(during_stall.size(), 3u);
  std::lock_guard lock(names_mutex);
  ASSERT_FALSE(stalled.empty());
  EXPECT_EQ(stalled.back(), "master_vision");
}

}  // namespace
}  // namespace ptz::daemon
