// Helpers for integration tests that run the real ptztrack-sim binary inside a private network
// namespace (tools/netns.sh: unshare -rn, 127.0.0.2.. on lo) and talk to it through the real
// protocols from the test process, which re-executes itself inside the same namespace.
#pragma once

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace ptz::sim::testing {

inline const std::string kSource = PTZ_SOURCE_DIR;
inline const std::string kSimBinary = std::string(PTZ_BINARY_DIR) + "/bin/ptztrack-sim";

inline bool inside_namespace() {
  const char* v = std::getenv("PTZ_NETNS_INSIDE");
  return v && std::string(v) == "1";
}

inline std::string self_exe() {
  std::array<char, 4096> buf{};
  const ssize_t n = readlink("/proc/self/exe", buf.data(), buf.size() - 1);
  return n > 0 ? std::string(buf.data(), static_cast<size_t>(n)) : std::string();
}

// Runs this very test again inside a fresh namespace; returns its exit status.
inline int rerun_inside(const std::string& test_name) {
  const std::string cmd =
      kSource + "/tools/netns.sh " + self_exe() + " --gtest_filter=" + test_name + " >&2";
  return std::system(cmd.c_str());
}

// Outside the namespace: skips when namespaces are not allowed, else reruns the test inside it.
// Returns true when the caller is inside and should run the test body.
#define PTZ_RUN_IN_NETNS(test_name)                                                         \
  if (!::ptz::sim::testing::inside_namespace()) {                                            \
    if (std::system("unshare -rn true 2>/dev/null") != 0) {                                 \
      GTEST_SKIP() << "user + network namespaces are not permitted here (unshare -rn failed)"; \
    }                                                                                       \
    ASSERT_EQ(::ptz::sim::testing::rerun_inside(test_name), 0)                              \
        << "the test failed inside the namespace (see its output above)";                   \
    return;                                                                                 \
  }

inline std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

inline bool wait_for(const std::function<bool()>& done, double seconds) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (!done()) {
    if (std::chrono::steady_clock::now() > end) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return true;
}

// ptztrack-sim as a child process; stderr goes to a file the test can search.
class SimProcess {
 public:
  explicit SimProcess(std::vector<std::string> args, const std::string& tag) {
    stderr_path_ = "/tmp/ptz_sim_" + tag + "_" + std::to_string(getpid()) + ".stderr";
    stdout_path_ = "/tmp/ptz_sim_" + tag + "_" + std::to_string(getpid()) + ".stdout";
    pid_ = fork();
    if (pid_ == 0) {
      if (!freopen(stderr_path_.c_str(), "w", stderr) || !freopen(stdout_path_.c_str(), "w", stdout)) {
        _exit(126);
      }
      std::vector<char*> argv;
      argv.push_back(const_cast<char*>(kSimBinary.c_str()));
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(kSimBinary.c_str(), argv.data());
      _exit(127);
    }
  }
  ~SimProcess() {
    stop();
    std::remove(stderr_path_.c_str());
    std::remove(stdout_path_.c_str());
  }
  bool started() const { return pid_ > 0; }
  std::string err() const { return read_file(stderr_path_); }
  std::string out() const { return read_file(stdout_path_); }
  // Waits until stderr contains `text` (or the process exits); false on timeout / exit.
  bool wait_stderr(const std::string& text, double seconds) {
    return wait_for([&] { return err().find(text) != std::string::npos || exited(); }, seconds) &&
           err().find(text) != std::string::npos;
  }
  bool exited() {
    if (status_ || pid_ <= 0) return true;
    int st = 0;
    if (pid_ > 0 && waitpid(pid_, &st, WNOHANG) == pid_) status_ = st;
    return status_.has_value();
  }
  // SIGTERM, wait; the exit status (-1 if not a normal exit).
  int stop() {
    if (pid_ <= 0) return code();
    if (!exited()) {
      kill(pid_, SIGTERM);
      int st = 0;
      waitpid(pid_, &st, 0);
      status_ = st;
    }
    return code();
  }
  // Waits for the process to exit by itself (its duration ran out); exit status, -1 on timeout.
  int wait_exit(double seconds) {
    if (!wait_for([&] { return exited(); }, seconds)) return -1;
    return code();
  }
  int code() const { return status_ && WIFEXITED(*status_) ? WEXITSTATUS(*status_) : -1; }

 private:
  pid_t pid_ = -1;
  std::optional<int> status_;
  std::string stderr_path_, stdout_path_;
};

}  // namespace ptz::sim::testing
