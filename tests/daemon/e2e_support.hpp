// Helpers for the daemon's end-to-end itests: child processes, the systemd notify socket, the
// private network namespace, configuration for the simulated rig (tests/daemon/*_itest.cpp).
#pragma once

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "tests/sim/sim_process.hpp"

namespace ptz::daemon::testing {

namespace fs = std::filesystem;
using json = nlohmann::json;
using Clock = std::chrono::steady_clock;

// The namespace, child-process and file helpers of the simulator's itests.
using ::ptz::sim::testing::inside_namespace;
using ::ptz::sim::testing::kSource;
using ::ptz::sim::testing::read_file;
using ::ptz::sim::testing::self_exe;
inline const std::string kBin = std::string(PTZ_BINARY_DIR) + "/bin/";

inline void replace(std::string* text, const std::string& from, const std::string& to) {
  const size_t at = text->find(from);
  ASSERT_NE(at, std::string::npos) << from;
  text->replace(at, from.size(), to);
}

// A child process with stdout/stderr to files.
struct Child {
  pid_t pid = -1;
  fs::path out, err;
  Child(const std::vector<std::string>& argv, const fs::path& dir, const std::string& name,
        const std::vector<std::string>& env = {}) {
    out = dir / (name + ".out");
    err = dir / (name + ".err");
    pid = fork();
    if (pid == 0) {
      std::freopen(out.c_str(), "w", stdout);
      std::freopen(err.c_str(), "w", stderr);
      for (const auto& e : env) putenv(strdup(e.c_str()));
      std::vector<char*> args;
      for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
      args.push_back(nullptr);
      execv(args[0], args.data());
      _exit(127);
    }
  }
  bool wait_stderr(const std::string& text, double seconds) const {
    const auto end = Clock::now() + std::chrono::milliseconds(static_cast<int>(seconds * 1e3));
    while (Clock::now() < end) {
      if (read_file(err).find(text) != std::string::npos) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    return false;
  }
  // Exit status, or -1 if it had to be killed after `seconds`.
  int wait_exit(double seconds) {
    const auto end = Clock::now() + std::chrono::milliseconds(static_cast<int>(seconds * 1e3));
    while (Clock::now() < end) {
      int status = 0;
      if (waitpid(pid, &status, WNOHANG) == pid) {
        pid = -1;
        return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    kill(pid, SIGKILL);
    waitpid(pid, nullptr, 0);
    pid = -1;
    return -1;
  }
  ~Child() {
    if (pid > 0) {
      kill(pid, SIGKILL);
      waitpid(pid, nullptr, 0);
    }
  }
};

// The systemd side of the notify protocol: a datagram socket this test owns.
class NotifyListener {
 public:
  explicit NotifyListener(const fs::path& path) : path_(path) {
    fd_ = socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::snprintf(a.sun_path, sizeof a.sun_path, "%s", path.c_str());
    fs::remove(path);
    bound_ = bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
    timeval tv{0, 100000};
    setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    thread_ = std::thread([this] {
      char buf[4096];
      while (!stop_) {
        const ssize_t n = recv(fd_, buf, sizeof buf, 0);
        if (n <= 0) continue;
        std::lock_guard lock(mutex_);
        messages_.push_back({Clock::now(), std::string(buf, static_cast<size_t>(n))});
      }
    });
  }
  ~NotifyListener() {
    stop_ = true;
    thread_.join();
    close(fd_);
    fs::remove(path_);
  }
  bool bound() const { return bound_; }
  struct Message {
    Clock::time_point at;
    std::string text;
  };
  std::vector<Message> messages() {
    std::lock_guard lock(mutex_);
    return messages_;
  }

 private:
  fs::path path_;
  int fd_ = -1;
  bool bound_ = false;
  std::atomic<bool> stop_{false};
  std::thread thread_;
  std::mutex mutex_;
  std::vector<Message> messages_;
};

inline std::vector<json> read_tracks(const fs::path& path) {
  std::vector<json> out;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    try {
      out.push_back(json::parse(line));
    } catch (const json::exception&) {
    }
  }
  return out;
}

// CLOCK_MONOTONIC of scenario time 0 in a truth file (a frame line gives both its exposure and its
// scenario time), for the faults' clock; -1 without a frame line.
// Reads only up to that line.
inline std::int64_t scenario_zero_mono_ns(const fs::path& truth) {
  std::ifstream in(truth);
  std::string text;
  while (std::getline(in, text)) {
    const json line = json::parse(text, nullptr, false);
    if (line.is_object() && line.value("type", "") == "frame") {
      return line["exposure_mid_ns"].get<std::int64_t>() -
             static_cast<std::int64_t>(std::llround(line["t_s"].get<double>() * 1e9));
    }
  }
  return -1;
}

struct Rig {
  fs::path dir;
  fs::path config;
  fs::path truth;
  Rig() {
    dir = fs::temp_directory_path() / ("ptztrack-e2e-" + std::to_string(getpid()));
    fs::create_directories(dir / "cal");
    truth = dir / "truth.jsonl";
  }
  ~Rig() {
    // Kept when the test failed, or on PTZ_KEEP_TEST_DIR=1 (to study a passing run's output).
    const char* keep = std::getenv("PTZ_KEEP_TEST_DIR");
    if (!::testing::Test::HasFailure() && !(keep && std::string(keep) == "1")) fs::remove_all(dir);
  }
  // The scenario `base` with `faults` ([[faults]] tables, docs/scenario.md) appended, as
  // dir / `name`.
  fs::path scenario_with(const std::string& name, const fs::path& base,
                         const std::string& faults) const {
    const fs::path path = dir / name;
    std::ofstream(path) << read_file(base) << "\n" << faults;
    return path;
  }
  fs::path default_scenario_with(const std::string& name, const std::string& faults) const {
    return scenario_with(name, fs::path(kSource) / "sim" / "scenarios" / "default.toml", faults);
  }
  // The simulator's true rig as calibration files (the loop's own error, apart from calibration's).
  void write_config() {
    ASSERT_EQ(std::system((kBin + "ptztrack-sim-calibration --scenario " + kSource +
                           "/sim/scenarios/default.toml --out " + (dir / "cal").string() + " >/dev/null")
                              .c_str()),
              0);
    std::string text = read_file(fs::path(kSource) / "config" / "sim.toml");
    replace(&text, "file = \"../build/sim/calibration.json\"",
            "file = \"" + (dir / "cal" / "calibration.json").string() + "\"");
    replace(&text, "slave_intrinsics = \"../build/sim/slave_intrinsics.yaml\"",
            "slave_intrinsics = \"" + (dir / "cal" / "slave_intrinsics.yaml").string() + "\"");
    config = dir / "ptztrackd.toml";
    std::ofstream(config) << text;
  }
};


}  // namespace ptz::daemon::testing
